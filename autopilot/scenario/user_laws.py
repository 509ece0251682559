"""Laws from outside the package: ``formation.law: ./my_law.py:MyLaw`` (a file, relative to the
scenario file) or the name of an entry point in the group ``vtol_sitl.laws``.

The object named must be a :class:`autopilot.control.registry.LawDecl`. Loading it registers it
and regenerates the compiled dispatch (:func:`autopilot.control.laws.refresh`), so the runner, the
batch pass and the vehicle loop fly it like the document's laws. A file that fails to import, a
missing name or an object of another kind is refused with the file, the line and the reason.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import sys
import traceback
from importlib import metadata
from pathlib import Path

from autopilot.control import laws
from autopilot.control.probe import LawProbeError, probe
from autopilot.control.registry import REGISTRY, LawDecl

from .fields import ScenarioError

ENTRY_POINT_GROUP = "vtol_sitl.laws"
FIELD = "formation.law"


def is_file_reference(ref: str) -> bool:
    """``path.py:Name``."""
    path, sep, attr = ref.rpartition(":")
    return bool(sep) and path.endswith(".py") and attr.isidentifier()


def absolute_reference(ref: str, base_dir: Path | None = None) -> str:
    """``ref`` as any process can load it from any directory: a file's path made absolute (relative
    to ``base_dir``, by default the current directory); a law's name or an entry point unchanged."""
    if not is_file_reference(ref):
        return ref
    file_part, _, attr = ref.rpartition(":")
    path = Path(file_part).expanduser()
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    return f"{path.resolve()}:{attr}"


def _where(exc: BaseException, path: Path) -> str:
    """``file:line`` of the innermost frame of ``exc`` in ``path`` (or of a syntax error)."""
    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{exc.filename}:{exc.lineno}"
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if Path(f.filename) == path]
    return f"{path}:{frames[-1].lineno}" if frames else str(path)


def _module_from_file(path: Path):
    """Import ``path`` once per process as ``vtol_sitl_laws.<stem>_<hash of its path>``."""
    name = f"vtol_sitl_laws.{path.stem}_{hashlib.sha256(str(path).encode()).hexdigest()[:10]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException as e:
        del sys.modules[name]
        if isinstance(e, KeyboardInterrupt | SystemExit):
            raise
        raise ScenarioError(FIELD, f"{_where(e, path)}: {type(e).__name__}: {e}") from None
    return module


def _adopt(obj: object, what: str, source: str) -> LawDecl:
    if not isinstance(obj, LawDecl):
        raise ScenarioError(FIELD, f"{what} is a {type(obj).__name__}, not a LawDecl "
                            "(autopilot.control.registry.LawDecl)")
    if obj.body != "vtol":
        raise ScenarioError(FIELD, f"{what}: a rigid-body (Chapter 3) law from outside the package is not "
                            "supported yet; laws from files fly VTOL vehicles")
    if obj.source != source:
        obj = dataclasses.replace(obj, source=source)
    known = REGISTRY.by_name.get(obj.name)
    if known is not None:
        if known.source == source and known.evaluate is obj.evaluate and known.exchange is obj.exchange:
            return known  # the same law, loaded again
        raise ScenarioError(FIELD, f"{what} declares law {obj.name!r}, which {known.source} already declares: "
                            "rename it")
    try:
        probe(obj)  # evaluated once, compiled as the callers will: the file and line of what is wrong
    except LawProbeError as e:
        raise ScenarioError(FIELD, f"{e} (law {obj.name!r}, {what})") from None
    try:
        REGISTRY.register(obj)
    except ValueError as e:
        raise ScenarioError(FIELD, f"{what}: {e}") from None
    laws.refresh()
    return obj


def load_law(ref: str, base_dir: Path | None = None, here: bool = True) -> LawDecl:
    """The law ``ref`` names: a registered law, ``path.py:Name`` (relative to ``base_dir``), or an
    entry point of ``vtol_sitl.laws``; registered on first use. ScenarioError if none (``here``
    False: the name came from elsewhere, an upload, and the error says how to load the law)."""
    if ref in REGISTRY.by_name:
        return REGISTRY.by_name[ref]
    if is_file_reference(ref):
        file_part, _, attr = absolute_reference(ref, base_dir).rpartition(":")
        path = Path(file_part)
        if not path.is_file():
            raise ScenarioError(FIELD, f"law file {path} does not exist")
        module = _module_from_file(path)
        if not hasattr(module, attr):
            raise ScenarioError(FIELD, f"{path} has no {attr!r}")
        return _adopt(getattr(module, attr), f"{path}:{attr}", str(path))
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == ref:
            try:
                obj = ep.load()
            except Exception as e:  # noqa: BLE001 - any import failure is the law's, reported as such
                raise ScenarioError(FIELD, f"entry point {ep.value} ({ENTRY_POINT_GROUP}): {type(e).__name__}: {e}"
                                    ) from None
            return _adopt(obj, f"entry point {ep.value}", f"entry point {ep.value}")
    if not here:
        raise ScenarioError(FIELD, f"no law {ref!r} on this vehicle: start it with --law FILE.py:NAME or install "
                            f"the law (entry point {ENTRY_POINT_GROUP})")
    raise ScenarioError(FIELD, f"unknown law {ref!r}; known laws: {', '.join(REGISTRY.by_name)}, a file "
                        f"(./my_law.py:MyLaw) or an entry point of {ENTRY_POINT_GROUP}")
