"""The code base stays ruff clean (ruff is a test dependency), the pure laws import no I/O, the
packages stack one way, and no module imports another's private names."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("autopilot", "gcs", "sim")

# The stack, bottom first: a module may import its own package's modules and those of lower layers
# only (module-level and function-level imports alike). The README's package table describes it.
LAYERS = (
    ("autopilot.control", "autopilot.dialect"),  # pure laws; the generated MAVLink dialect
    ("autopilot.scenario", "autopilot.plant"),  # the scenario file, its checks, plant parameters; the plant boundary
    ("autopilot.flight", "autopilot.swarm"),  # flight software parts; the formation bus and upload
    ("autopilot.mavlink",),  # links, PX4 mode table, protocols, streams, commands
    ("autopilot",),  # the vehicle composition (autopilot/*.py)
    ("gcs",),  # the ground station
    ("sim.physics",),  # the simulator's physics: body, motors, sensors, world, Chapter 3's body
    ("sim.plants",),  # plants: the in-process one and its compiled loops, PX4's protocol's server, RotorPy
    ("sim.runners",),  # the scenario runners, the batch pass, their kernels, outputs and plots
    ("sim.swarm",),  # the swarm's processes: the vehicle process, launcher, supervisor, zygote, router
    ("sim.testing",),  # swarms as a library and the pytest plugin
    ("sim",),  # the command line, the demo, the kernel warm-up
)


def _room(module: str) -> str:
    """The stack entry a dotted module name belongs to (the longest matching prefix)."""
    best = ""
    for layer in LAYERS:
        for room in layer:
            if (module == room or module.startswith(room + ".")) and len(room) > len(best):
                best = room
    return best


def _layer(room: str) -> int:
    return next(k for k, layer in enumerate(LAYERS) if room in layer)


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, root: Path = ROOT) -> list[tuple[int, str, list[str]]]:
    """(line, absolute module imported, names imported from it) for every import in the file."""
    tree = ast.parse(path.read_text(), str(path))
    me = _module_name(path, root)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod, [a.name for a in node.names]))
    return out


def _project_files(root: Path = ROOT) -> list[Path]:
    return [f for pkg in PACKAGES for f in (root / pkg).rglob("*.py") if "dialect" not in f.parts
            or f.name != "vtol_formation.py"]


def stack_violations(files: list[Path], root: Path = ROOT) -> list[str]:
    wrong = []
    for f in files:
        me = _room(_module_name(f, root))
        for line, mod, _names in _imports(f, root):
            target = _room(mod)
            if not target or target == me:
                continue
            if _layer(target) >= _layer(me):
                wrong.append(f"{f.relative_to(root)}:{line} ({me}) imports {mod} ({target})")
    return wrong


def private_imports(files: list[Path], root: Path = ROOT) -> list[str]:
    wrong = []
    for f in files:
        for line, mod, names in _imports(f, root):
            if any(part.startswith("_") and not part.startswith("__") for part in mod.split(".")):
                wrong.append(f"{f.relative_to(root)}:{line} imports private module {mod}")
            wrong += [f"{f.relative_to(root)}:{line} imports {mod}.{n}" for n in names
                      if n.startswith("_") and not n.startswith("__")]
    return wrong


def test_ruff_clean():
    ruff = shutil.which("ruff")
    if ruff is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]'")
    r = subprocess.run([ruff, "check", "."], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_control_laws_import_no_transport_or_clock():
    bad = re.compile(r"^\s*(import|from)\s+(zenoh|pymavlink|socket|asyncio|time|threading|sim)\b", re.M)
    for f in (ROOT / "autopilot" / "control").glob("*.py"):
        assert not bad.search(f.read_text()), f"{f.name} imports I/O, a clock or the simulator"
        for _, mod, _names in _imports(f):
            assert _room(mod) in ("", "autopilot.control"), f"{f.name} imports {mod}: the laws import only laws"


def test_packages_stack_one_way():
    wrong = stack_violations(_project_files())
    assert not wrong, "imports against the stack:\n" + "\n".join(wrong)


def test_no_cross_module_import_of_private_names():
    files = _project_files() + list((ROOT / "tests").rglob("*.py")) + list((ROOT / "bench").rglob("*.py"))
    wrong = private_imports(files)
    assert not wrong, "private names imported across modules:\n" + "\n".join(wrong)


def test_the_checks_find_a_wrong_import(tmp_path):
    # the checkers themselves, on a tree with one arrow against the stack (also a lazy one), one
    # relative import that stays in its room, and one private name
    room = tmp_path / "autopilot" / "scenario"
    room.mkdir(parents=True)
    (room / "__init__.py").write_text("")
    (room / "bad.py").write_text("from .fields import number\nfrom autopilot.mavlink import link\n\n\n"
                                 "def f():\n    import sim.runners.engine\n")
    (tmp_path / "gcs").mkdir()
    (tmp_path / "gcs" / "ok.py").write_text("from autopilot.scenario import load_scenario\n"
                                            "from autopilot.swarm.bus import _hidden\n")
    files = _project_files(tmp_path)
    wrong = stack_violations(files, tmp_path)
    assert len(wrong) == 2 and "autopilot.mavlink" in wrong[0] and "sim.runners.engine" in wrong[1], wrong
    priv = private_imports(files, tmp_path)
    assert len(priv) == 1 and "_hidden" in priv[0], priv


def test_the_pytest_plugin_loads_nothing_of_the_stack():
    """pytest loads the installed plugin in every project: it must not import the flight stack."""
    code = ("import sys, sim.testing.pytest_plugin; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('autopilot', 'numpy', 'numba', 'zenoh', "
            "'pymavlink') or m.startswith(('sim.swarm', 'sim.runners', 'sim.plants'))))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr
