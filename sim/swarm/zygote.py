"""Vehicle processes forked from one warmed-up parent, so that they share its memory.

A vehicle process is mostly its imports and its compiled kernels (numba, LLVM, numpy, pymavlink,
zenoh: some 190 MB resident before it flies, of which a vehicle changes little). ``python -m
sim.swarm.zygote SOCKET --state-dir DIR`` imports all of it once, loads every kernel from the disk cache
(or compiles it), moves its objects out of the garbage collector's reach (``gc.freeze``: a
collection would write to every object and unshare its page), and then forks one vehicle per
request on a Unix socket. A forked vehicle shares every page it does not write with the parent
and its siblings (copy on write), so its proportional share (PSS) falls with the swarm's size, and
it starts in milliseconds instead of an interpreter's start and a kernel load.

The parent never opens a Zenoh session or keeps a MAVLink socket (threads and sockets do not
survive a fork); its children open their own. It exits when whoever started it has gone and so
has every vehicle it forked (nobody can ask it for one again). It reaps every child and records its exit status
(``zygote-exits.txt`` in the state folder), so that the launcher and the supervisor, which are not
the children's parents, can tell how a vehicle ended. The parent's command line names the state
folder and ``sim.swarm.vehicle_process``, and a forked child keeps it: ``sitl down`` finds and stops them
all, parent included, by the same rule as vehicles started by themselves.
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from autopilot.clocks import read_json

from . import vehicle_process

EXITS_FILE = "zygote-exits.txt"
PROGRESS_FILE = "zygote-progress.json"  # the kernels loaded and compiled so far, while it prepares
PROGRESS_PERIOD_S = 0.25
HELPER_PROGRESS_FILE = "helper-progress.json"  # (in the helper's folder) what a cold zygote's helper compiled
EXPECTED_FILE = "zygote-kernels.json"  # (in the kernel cache) how many kernels the last preload took
READY = "zygote ready"
ZYGOTE_NAME = "sitl-zygote"  # /proc/PID/comm of the parent; a forked vehicle is "autopilot-SYSID"


def set_process_name(name: str) -> None:
    """This process's name in /proc/PID/comm (what ps and top show; 15 bytes), where Linux has it."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(15, ctypes.c_char_p(name.encode()[:15]), 0, 0, 0)  # PR_SET_NAME


def is_zygote(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip() == ZYGOTE_NAME
    except OSError:
        return False


def start_time(pid: int) -> int | None:
    """The kernel's start time of ``pid`` (clock ticks since boot), None if it is gone or a zombie."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    if fields[0] in ("Z", "X"):
        return None
    return int(fields[19])


class ForkedProcess:
    """A vehicle forked by the zygote, with the part of subprocess.Popen the launcher uses (it is
    not this process's child: liveness from /proc, the exit status from the zygote's record)."""

    def __init__(self, pid: int, state_dir: Path) -> None:
        self.pid = pid
        self.state_dir = Path(state_dir)
        self._start = start_time(pid)
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is not None:
            return self.returncode
        if self._start is not None and start_time(self.pid) == self._start:
            return None
        code = None
        f = self.state_dir / EXITS_FILE
        # the zygote writes the status when it reaps the child: give it a moment
        for _ in range(20):
            for line in f.read_text().splitlines() if f.is_file() else []:
                pid, _, status = line.partition(" ")
                if pid == str(self.pid):
                    code = int(status)
            if code is not None:
                break
            time.sleep(0.01)
        self.returncode = -1 if code is None else code  # -1: gone without a record (its zygote died first)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                import subprocess

                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout)
            time.sleep(0.02)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def spawn(sock_path: Path, argv: list[str], out_path: Path, timeout_s: float = 10.0) -> int:
    """Ask the zygote at ``sock_path`` for a vehicle running ``autopilot ARGV`` with its output in
    ``out_path``; returns its pid."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout_s)
        s.connect(str(sock_path))
        s.sendall(json.dumps({"argv": argv, "out": str(out_path)}).encode() + b"\n")
        data = b""
        while not data.endswith(b"\n"):
            chunk = s.recv(4096)
            if not chunk:
                break
            data += chunk
    reply = json.loads(data or b"{}")
    if "pid" not in reply:
        raise OSError(f"zygote refused: {reply.get('error', 'no answer')}")
    return int(reply["pid"])


def wait_ready(sock_path: Path, proc, timeout_s: float = 120.0, progress=None, state_dir: Path | None = None) -> bool:
    """Until the zygote listens. A warm zygote first loads every kernel; a cold one (its kernels'
    sources changed since its last preload, or the cache is new) listens at once and compiles
    when asked (:func:`compile_kernels`). Returns whether it is cold. ``progress`` (with
    ``state_dir``, the zygote's) is called with each of its progress reports (:func:`read_progress`),
    the last one once it is ready."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise OSError(f"the zygote exited ({proc.returncode}) before it was ready")
        if progress is not None and state_dir is not None:
            report = read_progress(state_dir)
            if report is not None:
                progress(report)
        if sock_path.exists():
            with contextlib.suppress(OSError), socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.connect(str(sock_path))
                s.sendall(b'{"ping": 1}\n')
                answer = s.recv(64)
                if answer.startswith(b'{"ready"'):
                    cold = bool(json.loads(answer).get("cold"))
                    if not cold and progress is not None and state_dir is not None and (
                            report := read_progress(state_dir)):
                        progress(report)  # its final report: written before it listens
                    return cold
        time.sleep(0.05)
    raise TimeoutError(f"the zygote did not become ready within {timeout_s:g} s")


def compile_kernels(sock_path: Path, proc, state_dir: Path, timeout_s: float = 300.0, progress=None) -> None:
    """Ask a cold zygote to load and compile its kernels now (its vehicles forked first, serving
    MAVLink while they wait), and wait until it has: ``progress`` as in :func:`wait_ready`."""
    (Path(state_dir) / PROGRESS_FILE).unlink(missing_ok=True)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(10.0)
        s.connect(str(sock_path))
        s.sendall(b'{"compile": 1}\n')
        s.recv(64)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        report = read_progress(state_dir)
        if report is not None and progress is not None:
            progress(report)
        if report is not None and report.get("done"):
            return
        if proc.poll() is not None:
            raise OSError(f"the zygote exited ({proc.returncode}) while it compiled")
        time.sleep(0.1)
    raise TimeoutError(f"the zygote did not compile its kernels within {timeout_s:g} s")


def _child(conn: socket.socket, srv: socket.socket, req: dict) -> None:
    """In the forked child: a vehicle process of its own (never returns)."""
    code = 1
    try:
        srv.close()
        conn.close()
        os.setsid()
        for sig in (signal.SIGCHLD, signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, signal.SIG_DFL)
        fd = os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        argv = [str(a) for a in req["argv"]]
        sysid = argv[argv.index("--sysid") + 1] if "--sysid" in argv[:-1] else "?"
        set_process_name(f"autopilot-{sysid}")
        sys.argv = ["autopilot", *argv]
        code = vehicle_process.main(argv) or 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except BaseException:  # noqa: BLE001 - the child must report and exit, whatever happened
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def _write_json(path: Path, data: dict) -> None:
    """Replace ``path`` by ``data`` at once (a reader never sees half of it)."""
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def _last_preload() -> dict:
    """What the last preload recorded: {"kernels": N, "digest": D} ({} if none)."""
    from autopilot.control.jit import kernel_cache_dir

    return read_json(kernel_cache_dir() / EXPECTED_FILE) or {}


def _expected_kernels() -> int | None:
    try:
        return int(_last_preload()["kernels"])
    except (KeyError, ValueError, TypeError):
        return None


def kernels_digest() -> str:
    """A digest of the sources of every kernel this process has defined (the stamps of the cache:
    an edit to a law changes it): a zygote whose digest is the last preload's loads its kernels
    from the disk cache; any other compiles some."""
    from autopilot.control.jit import KERNELS, source_digest

    return source_digest(*KERNELS)


# a cold zygote compiles the tracking loop, which holds every law's dispatch (two thirds of the
# compile); its second process meanwhile the rigid body's kernels (few shared), then, once the
# dispatch is in the disk cache, the formation member's (which call it)
OWN_PARTS = ("tracking",)
HELPER_PARTS = ("rigid", "formation")


def _dispatch_ready() -> bool:
    """Every law's dispatch (autopilot.control.laws.evaluate) is compiled, hence in the disk cache."""
    from autopilot.control import laws

    return bool(getattr(laws.evaluate, "signatures", None))


def preload_reporting(state_dir: Path, digest: str | None = None, helper: bool = False) -> dict:
    """:func:`vehicle_process.preload`, writing its progress to ``state_dir/PROGRESS_FILE`` every
    PROGRESS_PERIOD_S: kernels loaded from the disk cache and compiled so far, seconds, and how many
    the last preload took ("expected", None the first time); the last report says "done". A cold
    cache takes a minute of compiling here, and ``sitl up`` shows it (:func:`read_progress`).

    ``helper`` (a cold cache): a second process (``--compile-part``) compiles HELPER_PARTS into the
    disk cache on the other core meanwhile, and this one loads them after it; its count is in the
    reports (a cold start of 4 vehicles: the compile over after 42 s instead of 54-59)."""
    import shutil
    import subprocess
    import tempfile

    from autopilot.control.jit import cache_counts, kernel_cache_dir

    path = state_dir / PROGRESS_FILE
    expected = _expected_kernels()
    t0 = time.monotonic()
    done = threading.Event()
    tmp_root = Path(tempfile.mkdtemp(prefix="sitl-zygote-"))  # the warm-up vehicles' folders (two zygotes
    helper_file = tmp_root / HELPER_PROGRESS_FILE  # may share a state folder)
    proc = None
    if helper:
        proc = subprocess.Popen([sys.executable, "-P", "-m", "sim.swarm.zygote", "--compile-part",
                                 ",".join(HELPER_PARTS), "--state-dir", str(tmp_root), "--after-dispatch", str(path)],
                                stdin=subprocess.DEVNULL)

    own_done = False

    def report(final: bool = False) -> dict:
        loaded, compiled = cache_counts()
        compiled += (read_json(helper_file) or {}).get("compiled", 0)
        # dispatch_ready: compiled here (loaded with the tracking loop, it is in the cache already)
        data = {"loaded": loaded, "compiled": compiled, "expected": expected, "elapsed_s": time.monotonic() - t0,
                "done": final, "dispatch_ready": own_done or _dispatch_ready()}
        with contextlib.suppress(OSError):
            _write_json(path, data)
        return data

    def reporter() -> None:
        while not done.wait(PROGRESS_PERIOD_S):
            report()

    thread = threading.Thread(target=reporter, name="zygote-progress", daemon=True)
    thread.start()
    try:
        try:
            if proc is None:
                vehicle_process.preload(tmp_root / "all")
            else:
                vehicle_process.preload(tmp_root / "own", OWN_PARTS)
                own_done = True
                report()  # the dispatch is in the cache: the helper may go on
                try:
                    proc.wait(600)
                except subprocess.TimeoutExpired:
                    proc.kill()  # whatever it did not compile, the preload below compiles
                vehicle_process.preload(tmp_root / "helped", HELPER_PARTS)  # from the disk cache, now
        finally:
            done.set()
            thread.join()
            if proc is not None and proc.poll() is None:
                proc.kill()
        final = report(final=True)  # (with the helper's count, from its folder)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    with contextlib.suppress(OSError):
        kernel_cache_dir().mkdir(parents=True, exist_ok=True)
        _write_json(kernel_cache_dir() / EXPECTED_FILE, {"kernels": final["loaded"] + final["compiled"],
                                                         "digest": digest})
    return final


def compile_part(parts: tuple[str, ...], state_dir: Path, after_dispatch: Path | None = None) -> int:
    """``python -m sim.swarm.zygote --compile-part PART,... --state-dir DIR [--after-dispatch FILE]``:
    a cold zygote's helper compiles those parts of the preload into the disk cache, reporting its
    count to ``DIR/HELPER_PROGRESS_FILE`` every PROGRESS_PERIOD_S; the formation part only once the
    zygote's reports in FILE say the laws' dispatch is compiled (it calls it: compiling it twice at
    once would cost what the helper saves)."""
    from autopilot.control.jit import cache_counts

    with contextlib.suppress(OSError, AttributeError):  # it dies with the zygote (Linux)
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    done = threading.Event()

    def report() -> None:
        with contextlib.suppress(OSError):
            _write_json(state_dir / HELPER_PROGRESS_FILE, {"compiled": cache_counts()[1]})

    def reporter() -> None:
        while not done.wait(PROGRESS_PERIOD_S):
            report()

    thread = threading.Thread(target=reporter, daemon=True)
    thread.start()
    try:
        for part in parts:
            if part == "formation" and after_dispatch is not None:
                end = time.monotonic() + 120.0
                while time.monotonic() < end:
                    zygote_report = read_json(after_dispatch) or {}
                    if zygote_report.get("dispatch_ready") or zygote_report.get("done") or os.getppid() == 1:
                        break
                    time.sleep(0.1)
            vehicle_process.preload(state_dir / f"helper-{part}", (part,))
    finally:
        done.set()
        thread.join()
        report()
    return 0


def read_progress(state_dir: Path) -> dict | None:
    """The zygote's last progress report (:func:`preload_reporting`), None before the first."""
    return read_json(Path(state_dir) / PROGRESS_FILE)


def serve(sock_path: Path, state_dir: Path) -> int:
    """Load everything a vehicle needs, then fork vehicles on request until SIGTERM.

    Cold (:func:`kernels_digest` is not the last preload's: there is something to compile, a
    minute on a new cache), it listens at once instead: the vehicles it forks then serve MAVLink
    while they wait ("initialising", as PX4 does while it boots), it compiles on a "compile"
    request (:func:`compile_kernels`), and each of them loads the kernels from the disk cache
    (a copy of its own: the price of a cold start). The vehicles forked after that share its."""
    state_dir = Path(state_dir)
    set_process_name(ZYGOTE_NAME)
    digest = kernels_digest()
    cold = _last_preload().get("digest") != digest

    def prepare(helper: bool = False) -> None:
        preload_reporting(state_dir, digest, helper)
        gc.collect()
        gc.freeze()

    if not cold:
        prepare()
    exits = state_dir / EXITS_FILE
    parent = os.getppid()
    children: set[int] = set()

    def reap(*_: object) -> None:
        while True:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            code = os.waitstatus_to_exitcode(status)
            children.discard(pid)
            with exits.open("a") as f:
                f.write(f"{pid} {code}\n")

    stop = {"flag": False}

    def on_term(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGCHLD, reap)
    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    sock_path = Path(sock_path)
    sock_path.unlink(missing_ok=True)
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    srv.bind(str(sock_path))
    os.chmod(sock_path, 0o600)  # only this user may fork vehicles
    srv.listen(64)
    srv.settimeout(0.2)
    print(READY, flush=True)
    try:
        while not stop["flag"]:
            try:
                conn, _ = srv.accept()
            except (TimeoutError, InterruptedError):
                # whoever started it is gone and so is every vehicle: nobody will ask for one again
                # (a supervisor that does starts an interpreter instead)
                if os.getppid() != parent and not children:
                    break
                continue
            with conn:
                conn.settimeout(5.0)
                try:
                    data = b""
                    while not data.endswith(b"\n") and len(data) < 65536:
                        chunk = conn.recv(65536)
                        if not chunk:
                            break
                        data += chunk
                    req = json.loads(data)
                    if "ping" in req:
                        conn.sendall(json.dumps({"ready": 1, "cold": cold}).encode() + b"\n")
                        continue
                    if "compile" in req:
                        conn.sendall(b'{"compiling": 1}\n')
                        conn.close()
                        if cold:
                            prepare(helper=True)
                            cold = False
                        else:  # nothing to do: say so the way compile_kernels reads it
                            with contextlib.suppress(OSError):
                                _write_json(state_dir / PROGRESS_FILE, {**(read_progress(state_dir) or {}),
                                                                        "done": True})
                        continue
                    if not isinstance(req.get("argv"), list) or not isinstance(req.get("out"), str):
                        raise ValueError("a request holds argv (list) and out (path)")
                except (OSError, ValueError) as e:
                    with contextlib.suppress(OSError):
                        conn.sendall(json.dumps({"error": str(e)}).encode() + b"\n")
                    continue
                # a SIGTERM for the new vehicle before it has its own handlers waits (blocked, then
                # pending) instead of reaching the zygote's handler or the default action; the
                # vehicle unblocks it once its set-up handlers are in place (sim.swarm.vehicle_process.main)
                held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
                pid = os.fork()
                if pid == 0:
                    _child(conn, srv, req)
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
                children.add(pid)
                conn.sendall(json.dumps({"pid": pid}).encode() + b"\n")
    finally:
        srv.close()
        sock_path.unlink(missing_ok=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m sim.swarm.zygote SOCKET --state-dir DIR`` (what the launcher starts)."""
    import argparse

    ap = argparse.ArgumentParser(prog="sim.swarm.zygote",
                                 description="fork vehicle processes from one warmed-up parent")
    ap.add_argument("socket", type=Path, nargs="?", help="the Unix socket the launcher asks for vehicles on")
    ap.add_argument("--state-dir", type=Path, default=Path("sitl_state"))
    ap.add_argument("--compile-part", help=argparse.SUPPRESS)  # a cold zygote's helper: PART,...
    ap.add_argument("--after-dispatch", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.compile_part:
        parts = tuple(p for p in args.compile_part.split(",") if p)
        if set(parts) - set(vehicle_process.PRELOAD_PARTS):
            ap.error(f"--compile-part: of {', '.join(vehicle_process.PRELOAD_PARTS)}")
        return compile_part(parts, args.state_dir, args.after_dispatch)
    if args.socket is None:
        ap.error("the socket is required")
    return serve(args.socket, args.state_dir)


if __name__ == "__main__":
    sys.exit(main())
