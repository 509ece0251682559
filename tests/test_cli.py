"""The ``sitl scenario`` command as a user runs it: a real subprocess, its files, its refusals."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim.runners import TRAJ_COLUMNS


def _sitl(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)
        raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, "")


def test_scenario_run_writes_trajectory_summary_and_plots(tmp_path: Path):
    out = tmp_path / "run"
    r = _sitl("scenario", "thesis-5.1", "--duration", "3", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stdout
    assert "final formation error" in r.stdout
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == TRAJ_COLUMNS
    data = rows[1:]
    assert {row[1] for row in data} == {"1", "2", "3", "4"}
    times = sorted({float(row[0]) for row in data})
    assert times[1] - times[0] <= 0.02 + 1e-9  # 50 Hz or faster
    assert abs(times[-1] - 3.0) < 1e-9
    first = data[0]
    assert [float(v) for v in first[2:5]] == [14.0, 0.0, 2.0]  # vehicle 1 starts at p_1(0) of Section 5.6
    assert float(first[8]) == 1.0  # qw first: level attitude
    s = json.loads((out / "summary.json").read_text())
    for key in ("final_formation_error_m", "final_velocity_error_m_s", "max_thrust_n", "thrust_bound_n",
                "time_to_formation_1cm_s", "conditions"):
        assert key in s
    assert s["conditions_passed"] and s["initial_formation_error_m"] > 7.5
    for png in ("trajectories_3d.png", "velocity_error.png", "formation_error.png"):
        assert (out / png).stat().st_size > 10_000


def test_refused_scenario_exits_2_with_the_reason(tmp_path: Path):
    d = yaml.safe_load(Path("autopilot/scenario/builtin/thesis-5.1.yaml").read_text())
    d["formation"]["links"] = [{"between": [1, 2]}, {"between": [3, 4]}]
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(d))
    r = _sitl("scenario", str(f), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "refused" in r.stdout and "2 components" in r.stdout
    assert not (tmp_path / "o").exists()
    r = _sitl("scenario", "--list")
    assert r.returncode == 0 and "thesis-6.4" in r.stdout


def _gcs_process(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_gcs_formation_check(tmp_path: Path, capsys):
    from gcs.cli import main as gcs_main

    def _gcs(*args: str) -> subprocess.CompletedProcess:  # the same command line, in this process
        capsys.readouterr()
        code = gcs_main(list(args))
        out = capsys.readouterr()
        return subprocess.CompletedProcess(args, code, out.out, out.err)

    r = _gcs_process("formation", "check", "examples/thesis-6.1.yaml", "--json")  # as a user runs it
    assert r.returncode == 0, r.stdout + r.stderr
    verdicts = json.loads(r.stdout)["conditions"]
    assert {v["name"] for v in verdicts} >= {"graph_connected", "delay_condition", "loop_rate", "extraction_6_13"}
    d = yaml.safe_load(Path("examples/thesis-6.1.yaml").read_text())
    d["formation"]["latency"]["bound_s"] = 2.5  # above what (6.14) allows for k_v = 3, sum k_ij = 1.5
    f = tmp_path / "late.yaml"
    f.write_text(yaml.safe_dump(d))
    r = _gcs("formation", "check", str(f))
    assert r.returncode == 1 and "FAIL" in r.stdout and "(6.14)" in r.stdout
    # the nearest gains that pass: k_v > tau sum k_ij = 2.5 * 1.5, and that suggestion checks clean
    assert "nearest gains that pass: k_v = 3.75" in r.stdout.replace("\n", " "), r.stdout
    r = _gcs("formation", "check", str(f), "--json")
    sug = json.loads(r.stdout)["suggested_gains"]
    assert set(sug) == {"k_v"} and 3.75 < sug["k_v"] < 3.8  # only what must change
    d["formation"]["gains"].update(sug)
    f.write_text(yaml.safe_dump(d))
    assert _gcs("formation", "check", str(f)).returncode == 0
    d["formation"]["gains"].update(k_p=5, k_d=5)  # (6.13): sqrt3 (k_p + k_d) < g
    f.write_text(yaml.safe_dump(d))
    sug = json.loads(_gcs("formation", "check", str(f), "--json").stdout)["suggested_gains"]
    g = {**d["formation"]["gains"], **sug}
    assert sug and 3 ** 0.5 * (g["k_p"] + g["k_d"]) < 9.8
    f.write_text("formation: {law: thm7}\n")
    r = _gcs("formation", "check", str(f))
    assert r.returncode == 2 and "unknown law" in r.stdout


def _autopilot(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    from sim.testing import free_udp_port

    urls = ["--gcs-url", f"udp://127.0.0.1:{free_udp_port()}", "--api-url", f"udp://127.0.0.1:{free_udp_port()}"]
    return subprocess.run([sys.executable, "-m", "sim.swarm.vehicle_process", *urls, *args], capture_output=True,
                          text=True, timeout=timeout)


def test_autopilot_refuses_idle_options_and_unflyable_overrides_and_keeps_a_corrupt_params_file(tmp_path: Path,
                                                                                               capsys):
    from sim.swarm.vehicle_process import main as autopilot_main

    state = tmp_path / "state"
    r = _autopilot("--state-dir", str(state), "--latency", "0.1")  # as a user runs it
    assert r.returncode == 2 and "need --scenario" in r.stderr, r.stderr
    for opt in (["--vehicle-id", "2"], ["--lockstep"], ["--start", "ground"]):  # the same parser, in this process
        with pytest.raises(SystemExit) as ex:
            autopilot_main(["--gcs-url", "udp://127.0.0.1:9", "--api-url", "udp://127.0.0.1:9", "--state-dir",
                            str(state), *opt])
        assert ex.value.code == 2 and "need --scenario" in capsys.readouterr().err, opt
    # an override that passes its range but not the pre-arm check (Assumption 4.1) is refused, not saved
    folder = state / "vehicle-1"
    folder.mkdir(parents=True)
    (folder / "params.json").write_text(json.dumps({"CTL_KP": 1.5}))
    r = _autopilot("--state-dir", str(state), "--param", "CTL_KP=10", "--duration", "0.5")
    assert r.returncode == 2 and "fails the pre-arm check" in r.stderr and "Assumption 4.1" in r.stderr, r.stderr
    assert json.loads((folder / "params.json").read_text()) == {"CTL_KP": 1.5}
    # a corrupt parameter file is kept aside, reported in full, and the vehicle starts on defaults
    (folder / "params.json").write_text('{"CTL_KP": 1.5,')
    r = _autopilot("--state-dir", str(state), "--duration", "0.5")
    assert r.returncode == 0, r.stderr
    aside = sorted(folder.glob("params.json.corrupt-*"))
    assert len(aside) == 1 and aside[0].read_text() == '{"CTL_KP": 1.5,'
    assert "params.json unreadable" in r.stderr and aside[0].name in r.stderr
    assert json.loads((folder / "params.json").read_text())["CTL_KP"] == 1.2  # the default, saved anew


def test_a_swarm_larger_than_the_machine_is_refused_with_the_reason(tmp_path: Path):
    r = _sitl("up", "-n", "250", "--state-dir", str(tmp_path / "s"), timeout=60)
    assert r.returncode == 2 and "need about" in r.stdout and "start fewer" in r.stdout, r.stdout
    assert not (tmp_path / "s" / "swarm.json").exists()


def test_a_bad_law_file_is_refused_before_any_vehicle_starts(tmp_path: Path):
    """sitl up --law and sitl up --formation with a law that numba cannot compile: the file, the line
    and the reason, exit 2, and no process started (no vehicle output, no swarm.json)."""
    root = Path(__file__).resolve().parents[1]
    text = (root / "examples/laws/pd_consensus.py").read_text()
    bad = text.replace("    cmd = under_force(est, force, gains)\n",
                       "    cmd = under_force(est, force, gains)\n    k_p = k_p + 'x'\n")
    assert bad != text
    (tmp_path / "pd_consensus.py").write_text(bad)
    line = bad.splitlines().index("    k_p = k_p + 'x'") + 1
    (tmp_path / "f.yaml").write_text((root / "examples/laws/pd_consensus.yaml").read_text())
    for args in (["-n", "4", "--law", f"{tmp_path / 'pd_consensus.py'}:PDConsensus"],
                 ["--formation", str(tmp_path / "f.yaml")]):
        state = tmp_path / ("state" + args[0])
        r = _sitl("up", *args, "--state-dir", str(state), "--duration", "5", timeout=120)
        assert r.returncode == 2, r.stdout
        flat = " ".join(r.stdout.split())
        assert f"pd_consensus.py:{line}: pd_consensus, the law's evaluate: numba cannot compile it" in flat, r.stdout
        assert not (state / "swarm.json").exists() and not list(state.glob("vehicle-*")), list(state.iterdir())


def test_help_lists_only_the_users_commands_and_the_swarm_table_fits_80_columns(capsys):
    r = _sitl("--help", timeout=60)
    assert r.returncode == 0 and "supervise" not in r.stdout and "SUPPRESS" not in r.stdout
    assert "{scenario,batch,up,down,demo,router,credentials,plant}" in r.stdout
    from sim.swarm.launcher import Member, print_table

    members = [Member(i, i + 1, 4_000_000 + i, 14540 + i, 14550, f"tcp/127.0.0.1:{7447 + i}",
                      companion_pid=4_100_000 + i) for i in range(16)]
    print_table(members, None, width=80)
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert max(len(ln) for ln in lines) <= 80 and "…" not in out
    for m in members:  # every pid and port whole
        assert any(ln.split()[:6] == [str(m.instance), str(m.sysid), str(m.pid), str(m.api_port), "14550", "tcp"]
                   and f"pid {m.companion_pid}" in ln for ln in lines)
