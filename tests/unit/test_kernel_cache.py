"""The compiled-kernel cache (autopilot.control.jit): addressed by every source file a kernel
reaches, kept under $XDG_CACHE_HOME/vtol-sitl, never beside the sources, never stale.

The process tests run a small package of three kernels (a caller in one file, its callee and a
constant in others) in fresh interpreters: an edit of the callee's file reaches the caller, an edit
of a file the caller does not reach recompiles nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from autopilot.control import jit, laws, saturation

pytestmark = pytest.mark.skipif(not jit.JIT_ENABLED, reason="numba disabled")

ROOT = Path(__file__).resolve().parents[2]

FILES = {
    "kpkg/__init__.py": "",
    "kpkg/consts.py": "GAIN = 2.0\n",
    "kpkg/callee.py": textwrap.dedent("""\
        from autopilot.control.jit import njit


        @njit
        def inner(x):
            return x + 1.0
        """),
    "kpkg/other.py": textwrap.dedent("""\
        from autopilot.control.jit import njit


        @njit
        def unrelated(x):
            return x - 1.0
        """),
    "kpkg/caller.py": textwrap.dedent("""\
        from autopilot.control.jit import njit

        from . import callee
        from .consts import GAIN


        @njit
        def outer(x):
            return GAIN * callee.inner(x)
        """),
}

RUN = textwrap.dedent("""\
    import json
    from autopilot.control.jit import cache_counts
    from kpkg.caller import outer
    from kpkg.other import unrelated
    value = outer(1.0), unrelated(1.0)
    print(json.dumps({"value": value, "counts": cache_counts()}))
    """)


def _write(root: Path) -> None:
    for rel, text in FILES.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def _run(pkg: Path, xdg: Path, **extra_env: str) -> dict:
    # no bytecode: the edits below keep a file's size within one second, which Python's own .pyc
    # check (mtime in seconds and size) cannot tell from the old file
    env = dict(os.environ, XDG_CACHE_HOME=str(xdg), PYTHONPATH=os.pathsep.join([str(pkg), str(ROOT)]),
               PYTHONDONTWRITEBYTECODE="1", **extra_env)
    env.pop("PYTHONPYCACHEPREFIX", None)
    env.pop("SITL_NO_JIT", None)
    out = subprocess.run([sys.executable, "-c", RUN], env=env, capture_output=True, text=True, timeout=120,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_an_edit_reaches_every_kernel_that_calls_it_and_no_other(tmp_path):
    pkg, xdg = tmp_path / "src", tmp_path / "xdg"
    _write(pkg)
    first = _run(pkg, xdg)
    assert first["value"] == [4.0, 0.0] and first["counts"] == [0, 3]  # outer, inner (its callee), unrelated
    again = _run(pkg, xdg)
    assert again["value"] == [4.0, 0.0] and again["counts"] == [2, 0], again  # both loaded
    # nothing beside the sources, everything under XDG_CACHE_HOME
    assert not list(pkg.rglob("*.nbi")) and not list(pkg.rglob("*.nbc"))
    assert list((xdg / "vtol-sitl" / "kernels").rglob("*.nbi"))

    # the callee's file: the caller carries its code, so it recompiles; the unrelated one loads
    (pkg / "kpkg/callee.py").write_text(FILES["kpkg/callee.py"].replace("x + 1.0", "x + 10.0"))
    edited = _run(pkg, xdg)
    assert edited["value"] == [22.0, 0.0], edited
    assert edited["counts"][1] >= 1 and edited["counts"][0] >= 1, edited

    # a constant in a third file, read by the caller
    (pkg / "kpkg/consts.py").write_text("GAIN = 3.0\n")
    assert _run(pkg, xdg)["value"] == [33.0, 0.0]

    # an edit the kernels do not reach (a new function in other.py is in other.py's file: unrelated
    # recompiles, outer does not)
    (pkg / "kpkg/other.py").write_text(FILES["kpkg/other.py"] + "\n\ndef helper():\n    return 1\n")
    touched = _run(pkg, xdg)
    assert touched["value"] == [33.0, 0.0] and touched["counts"] == [1, 1], touched


def test_a_copy_of_the_same_sources_loads_what_the_first_compiled(tmp_path):
    xdg = tmp_path / "xdg"
    a, b = tmp_path / "a", tmp_path / "b"
    _write(a)
    _write(b)
    assert _run(a, xdg)["counts"] == [0, 3]
    assert _run(b, xdg)["counts"] == [2, 0]


def test_older_versions_are_pruned(tmp_path):
    pkg, xdg = tmp_path / "src", tmp_path / "xdg"
    _write(pkg)
    keep = 3  # SITL_KERNEL_VERSIONS (default jit.KEEP_VERSIONS, 12): the same pruning in fewer runs
    for k in range(keep + 3):
        (pkg / "kpkg/consts.py").write_text(f"GAIN = {k + 2}.0\n")
        assert _run(pkg, xdg, SITL_KERNEL_VERSIONS=str(keep))["value"][0] == 2.0 * (k + 2)
    indexes = list((xdg / "vtol-sitl" / "kernels").rglob("caller.outer-*.nbi"))
    assert 1 <= len(indexes) <= keep, [p.name for p in indexes]
    # one unused for longer than KEEP_DAYS goes at the next save, the ones in use stay
    stale = sorted(indexes, key=lambda p: p.stat().st_mtime)[0]
    month_ago = time.time() - 30 * 86400
    os.utime(stale, (month_ago, month_ago))
    (pkg / "kpkg/consts.py").write_text("GAIN = 100.0\n")
    assert _run(pkg, xdg, SITL_KERNEL_VERSIONS=str(keep))["value"][0] == 200.0
    assert not stale.exists() and not list(stale.parent.glob(stale.name[:-4] + ".*.nbc"))


def test_the_law_dispatch_reaches_the_laws_and_their_helpers():
    files, consts = jit.kernel_sources(laws.evaluate)
    names = {Path(f).name for f in files}
    assert {"formation.py", "delayed.py", "tracking.py", "saturation.py", "types.py"} <= names
    assert Path(laws.evaluate.py_func.__code__.co_filename).name in names  # the generated dispatch
    assert "attitude_sync.py" not in names  # Chapter 3 is dispatched elsewhere
    assert not any("site-packages/numba" in f or "site-packages/numpy" in f for f in files)
    assert jit.kernel_sources(saturation.chi)[0] == [str(Path(saturation.__file__))]
    assert any("ZERO3=(0.0,0.0,0.0)" in c for c in consts)
    assert jit.kernel_stamp(laws.evaluate) == jit.kernel_stamp(laws.evaluate)
    assert jit.kernel_stamp(laws.evaluate) != jit.kernel_stamp(saturation.chi)


def test_the_cache_lives_under_xdg_cache_home(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    d = jit.kernel_cache_dir()
    assert d.parent == tmp_path / "vtol-sitl" / "kernels"
    assert d.name == f"py{sys.version_info[0]}{sys.version_info[1]}-numba{jit._numba.__version__}"
