"""Ahead-of-loop compilation of the pure law kernels, with a cache that never outlives an edit.

The laws are written in a restricted, array-of-floats style so that numba can compile them; the
same source runs as plain Python when numba is missing or ``SITL_NO_JIT=1`` (slower, identical
results up to floating-point reassociation).

Compiled kernels are kept on disk under ``$XDG_CACHE_HOME/vtol-sitl/kernels/`` (never beside the
sources), one folder per Python and numba version. Numba's own cache checks only the file of the
function it compiled, while a compiled caller carries the code of every kernel it calls: an edit to
``saturation.chi`` left the scenario engine running the old law. Here each kernel's entry is
addressed by a *stamp*, a hash of every source file the kernel reaches (its own, the files of the
kernels it calls, transitively, and of the types and constants it reads) and of the values of the
constants it reads. An edit changes the stamps of exactly the kernels that reach it: those
recompile, the others load. Identical sources share entries, so a second checkout of the same
commit loads what the first compiled.

:func:`kernel_sources` tells which files a kernel reaches, :func:`cache_counts` how many kernels a
process loaded and how many it compiled.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import inspect
import os
import sys
import sysconfig
import tempfile
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

_DISABLED = os.environ.get("SITL_NO_JIT", "") not in ("", "0")

try:  # numba is a declared dependency; the fallback keeps the laws importable without it
    if _DISABLED:
        raise ImportError
    import numba as _numba
    from numba.core import caching as _caching
    from numba.core.dispatcher import Dispatcher as _Dispatcher

    JIT_ENABLED = True
except ImportError:  # pragma: no cover - exercised only without numba
    _numba = None
    _caching = None
    _Dispatcher = ()
    JIT_ENABLED = False

# versions of a kernel kept per function (other checkouts, branches, the dispatch of other sets of
# laws): those loaded or written in the last KEEP_DAYS days, at most KEEP_VERSIONS of them
KEEP_VERSIONS = 12
KEEP_DAYS = 14.0
try:  # SITL_KERNEL_VERSIONS: a smaller cache (a version of a kernel is 9-850 kB on disk)
    KEEP_VERSIONS = max(1, int(os.environ.get("SITL_KERNEL_VERSIONS", KEEP_VERSIONS)))
except ValueError:
    pass  # not a number: the default
# every kernel made by njit, in definition order
KERNELS: list[Any] = []


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/vtol-sitl`` (``~/.cache/vtol-sitl`` when unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vtol-sitl"


def kernel_cache_dir() -> Path:
    """The compiled kernels of this Python and numba: ``cache_root()/kernels/py311-numba0.68.1``."""
    numba_version = _numba.__version__ if _numba is not None else "none"
    return cache_root() / "kernels" / f"py{sys.version_info[0]}{sys.version_info[1]}-numba{numba_version}"


def njit(fn: Callable[..., Any] | None = None, *, inline: bool = False,
         parallel: bool = False) -> Callable[..., Any]:
    """Compile ``fn`` in nopython mode, cached by its stamp (module docstring), or return it unchanged.

    ``inline``: numba inlines the function into each compiled caller (a step of the flight software
    that a plant's loop composes: the law's dispatch on its id is then hoisted out of the loop, as
    when the loop called the law itself). ``parallel``: its :data:`prange` loops run on
    :func:`set_threads` threads (only the batch pass: a vehicle process stays on one thread)."""
    if fn is None:
        return functools.partial(njit, inline=inline, parallel=parallel)
    if not JIT_ENABLED:
        return fn
    # nogil: zenoh callbacks (other threads) run while a kernel computes
    disp = _numba.njit(cache=False, fastmath=False, error_model="numpy", nogil=True, parallel=parallel,
                       inline="always" if inline else "never")(fn)
    # numba's per-dispatcher cache hook (what cache=True fills with its file-stamped FunctionCache)
    disp._cache = _KernelCache(disp.py_func)
    KERNELS.append(disp)
    return disp


# the loop of a parallel kernel (numba.prange): a plain range without numba, and in a serial kernel
prange = _numba.prange if JIT_ENABLED else range


def parallel_twin(fn: Any) -> Any:
    """The parallel kernel of ``fn`` (an njit kernel whose loops are :data:`prange`), beside the
    serial one: a parallel region costs a few microseconds even on one thread, which small
    fleets feel. The twin is a copy of the function named ``<name>_parallel`` (its own cache
    files, the same stamp: the same source)."""
    py = getattr(fn, "py_func", fn)
    twin = types.FunctionType(py.__code__, py.__globals__, py.__name__ + "_parallel", py.__defaults__,
                              py.__closure__)
    twin.__qualname__ = py.__qualname__ + "_parallel"
    twin.__module__ = py.__module__
    twin.__doc__ = py.__doc__
    twin.__annotations__ = py.__annotations__
    return njit(twin, parallel=True)


def max_threads() -> int:
    """Threads a parallel kernel may use: NUMBA_NUM_THREADS (default: the cores), 1 without numba."""
    return int(_numba.config.NUMBA_NUM_THREADS) if JIT_ENABLED else 1


def set_threads(n: int | None) -> int:
    """Run the parallel kernels of this process on ``n`` threads (None: :func:`max_threads`), at
    most max_threads(); returns the number set."""
    m = max_threads()
    k = m if n is None else max(1, min(int(n), m))
    if JIT_ENABLED:
        _numba.set_num_threads(k)
    return k


def cache_counts() -> tuple[int, int]:
    """(loaded, compiled): how many kernel specialisations this process took from the disk cache
    and how many it compiled."""
    loaded = sum(sum(d._cache_hits.values()) for d in KERNELS)
    compiled = sum(sum(d._cache_misses.values()) for d in KERNELS)
    return loaded, compiled


def reaching(py_funcs: set[Any]) -> list[Any]:
    """The kernels compiled in this process that call any of ``py_funcs`` (python functions of
    kernels), directly or through other kernels, as their globals are bound now."""
    return [d for d in KERNELS if d.overloads and any(f in py_funcs for f, _ in _walk(d.py_func))]


def invalidate(kernels: list[Any]) -> None:
    """Drop the compiled code of ``kernels`` (from :func:`reaching`, taken before a global they call
    was rebound): each compiles again, or loads from the disk cache, at its next call, against the
    globals bound then, under a stamp computed afresh."""
    for d in kernels:
        # numba's own steps of Dispatcher.recompile, less its flush of the disk cache and its compile
        d._make_finalizer()()
        d._reset_overloads()
        cache_file = getattr(d._cache, "_cache_file", None)
        if isinstance(cache_file, _StampedIndexFile):
            cache_file._file = None


# ---------------------------------------------------------------------------------------------
# generated kernels


def load_generated(source: str, kind: str) -> types.ModuleType:
    """Import generated ``source`` (the registry's dispatch, :mod:`.packed`'s packers: ``kind``) as
    the module ``autopilot.control._<kind>_<hash>``, from ``kernel_cache_dir()/generated/<kind>_<hash>.py``
    (numba caches kernels of real files only), written atomically, once."""
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    name = f"autopilot.control._{kind}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    folder = kernel_cache_dir() / "generated"
    path = folder / f"{kind}_{digest}.py"
    try:
        if not path.is_file() or path.read_text() != source:
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "w") as f:
                f.write(source)
            os.replace(tmp, path)
    except OSError:
        if JIT_ENABLED:
            raise
        # without numba nothing is cached: the module may live in memory only
        module = types.ModuleType(name)
        exec(compile(source, f"<{name}>", "exec"), module.__dict__)  # noqa: S102 - our own generated text
        sys.modules[name] = module
        return module
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------------------------------------
# what a kernel reaches


@functools.cache
def _foreign_roots() -> tuple[tuple[str, ...], str, tuple[str, ...]]:
    """(folders of numba, numpy and llvmlite), the standard library's folder, the site-packages
    folders (inside the standard library's, and they count)."""
    roots = []
    for name in ("numba", "numpy", "llvmlite"):
        mod = sys.modules.get(name)
        if mod is not None and getattr(mod, "__file__", None):
            roots.append(os.path.dirname(os.path.realpath(mod.__file__)))
    paths = sysconfig.get_paths()
    site = tuple(os.path.realpath(paths[k]) for k in ("purelib", "platlib"))
    return tuple(roots), os.path.realpath(paths["stdlib"]), site


def _counts(path: str | None) -> bool:
    """Whether a source file belongs in a stamp (the project's or a user's, not a library's)."""
    if not path or not path.endswith(".py"):
        return False
    real = os.path.realpath(path)
    libs, stdlib, site = _foreign_roots()
    if any(real.startswith(r + os.sep) for r in libs):
        return False
    return not (real.startswith(stdlib + os.sep) and not any(real.startswith(s + os.sep) for s in site))


_IMPORT_MAPS: dict[str, dict[str, tuple[str, str]]] = {}


def _import_map(module: types.ModuleType) -> dict[str, tuple[str, str]]:
    """Names a module took with ``from X import a as b``: ``{b: (absolute X, a)}`` (from its AST)."""
    name = module.__name__
    if name in _IMPORT_MAPS:
        return _IMPORT_MAPS[name]
    out: dict[str, tuple[str, str]] = {}
    path = getattr(module, "__file__", None)
    if path and path.endswith(".py") and os.path.exists(path):
        tree = ast.parse(Path(path).read_bytes(), path)
        package = module.__package__ or name.rpartition(".")[0]
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                try:
                    source = importlib.util.resolve_name("." * node.level + (node.module or ""), package)
                except (ImportError, ValueError):
                    continue
                for alias in node.names:
                    out[alias.asname or alias.name] = (source, alias.name)
    _IMPORT_MAPS[name] = out
    return out


def _origin_file(module: types.ModuleType, name: str, depth: int = 0) -> str | None:
    """The file that defines global ``name`` of ``module`` (following ``from X import name``)."""
    hit = _import_map(module).get(name)
    if hit is None or depth > 8:
        return getattr(module, "__file__", None)
    source = sys.modules.get(hit[0])
    if source is None:
        return None
    return _origin_file(source, hit[1], depth + 1)


def _code_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _code_names(const)
    return names


def _value_digest(value: Any) -> str | None:
    """A stable text of a constant numba freezes into the code (None: not a plain constant)."""
    if isinstance(value, bool | int | float | complex | str | bytes) or value is None:
        return repr(value)
    if isinstance(value, tuple):
        parts = [_value_digest(v) for v in value]
        return None if any(p is None for p in parts) else "(" + ",".join(parts) + ")"
    if type(value).__module__ == "numpy" and hasattr(value, "tobytes"):
        return f"{value.dtype}{getattr(value, 'shape', ())}{value.tobytes().hex()}"
    return None


def _direct(py_func: Callable[..., Any]) -> tuple[set[str], set[Any], list[str]]:
    """(source files, callee python functions, constant texts) that ``py_func`` reads directly."""
    files = {inspect.getfile(py_func)}
    callees: set[Any] = set()
    consts: list[str] = []
    g = py_func.__globals__
    module = sys.modules.get(py_func.__module__)
    names = _code_names(py_func.__code__)

    def visit(value: Any, name: str, owner: types.ModuleType | None, depth: int = 0) -> None:
        if isinstance(value, _Dispatcher):
            callees.add(value.py_func)
        elif not JIT_ENABLED and inspect.isfunction(value) and _counts(value.__code__.co_filename):
            # without numba the kernels are plain functions: follow them as the compiled ones are
            # (the same files and constants, so the same law version, compiled or not)
            callees.add(value)
        elif isinstance(value, types.ModuleType):
            files.add(getattr(value, "__file__", None) or "")
            if depth < 2 and _counts(getattr(value, "__file__", None)):
                for attr in names:  # module.attr reads: their names are in co_names too
                    if attr != name and hasattr(value, attr):
                        visit(getattr(value, attr), attr, value, depth + 1)
        elif isinstance(value, type) or callable(value):
            mod = sys.modules.get(getattr(value, "__module__", "") or "")
            files.add(getattr(mod, "__file__", None) or "")
        else:
            text = _value_digest(value)
            if text is not None:
                consts.append(f"{name}={text}")
            if owner is not None:
                files.add(_origin_file(owner, name) or "")

    for name in sorted(names):
        if name in g:
            visit(g[name], name, module)
    return {f for f in files if _counts(f)}, callees, consts


def kernel_sources(fn: Any) -> tuple[list[str], list[str]]:
    """(sorted source files, constant texts) that kernel ``fn`` (a dispatcher or its python
    function) reaches, through every kernel it calls."""
    files: set[str] = set()
    consts: list[str] = []
    for f, (f_files, _, f_consts) in _walk(getattr(fn, "py_func", fn)):
        files |= f_files
        consts += [f"{f.__module__}.{f.__qualname__}:{c}" for c in f_consts]
    return sorted(files), sorted(set(consts))


def _walk(py_func: Callable[..., Any]):
    """Every python function of a kernel that ``py_func`` reaches (itself first) with what it
    reads directly (:func:`_direct`), each once."""
    seen: set[Any] = set()
    todo = [py_func]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        direct = _direct(f)
        yield f, direct
        todo.extend(direct[1])


_FILE_DIGESTS: dict[str, str] = {}


def _file_digest(path: str) -> str:
    if path not in _FILE_DIGESTS:
        _FILE_DIGESTS[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return _FILE_DIGESTS[path]


def _update(h: Any, fn: Any) -> None:
    files, consts = kernel_sources(fn)
    for digest in sorted(_file_digest(p) for p in files):
        h.update(digest.encode())
    for c in consts:
        h.update(c.encode())


def kernel_stamp(fn: Any) -> str:
    """The hash that addresses kernel ``fn``'s cache entry: the contents of every file it reaches
    (not their paths: a copy of the same sources shares it), the constants it reads, the Python and
    numba versions."""
    h = hashlib.sha256()
    h.update(f"{sys.version}\n{_numba.__version__ if _numba else ''}\n".encode())
    _update(h, fn)
    return h.hexdigest()


def source_digest(*fns: Any) -> str:
    """A hash of what kernels ``fns`` compute: the contents of every file they reach and the
    constants they read, in order; unlike :func:`kernel_stamp` not the Python or numba version, nor
    whether they are compiled (two hosts of other versions that run the same source agree)."""
    h = hashlib.sha256()
    for fn in fns:
        _update(h, fn)
        h.update(b"\n")
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# numba's cache, addressed by the stamp

if JIT_ENABLED:

    class _KernelLocator(_caching._CacheLocator):
        """One folder per module under :func:`kernel_cache_dir`; the stamp is in the file names."""

        def __init__(self, py_func: Callable[..., Any], py_file: str) -> None:
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(kernel_cache_dir() / py_func.__module__)

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            return ""  # unused: the stamp addresses the files (_StampedIndexFile)

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func: Callable[..., Any], py_file: str) -> _KernelLocator | None:
            if not os.path.exists(py_file):
                return None
            return cls(py_func, py_file)

    class _KernelCacheImpl(_caching.CompileResultCacheImpl):
        _locator_classes = [_KernelLocator]

    class _StampedIndexFile:
        """Numba's index and data files for one kernel, named by its stamp; the stamp is computed at
        the first load or save, when every kernel the function calls exists."""

        def __init__(self, cache_path: str, filename_base: str, py_func: Callable[..., Any]) -> None:
            self._cache_path = cache_path
            self._base = filename_base
            self._py_func = py_func
            self._file: Any = None

        def _real(self) -> Any:
            if self._file is None:
                stamp = kernel_stamp(self._py_func)
                os.makedirs(self._cache_path, exist_ok=True)
                self._file = _caching.IndexDataCacheFile(
                    cache_path=self._cache_path, filename_base=f"{self._base}.{stamp[:20]}",
                    source_stamp=stamp)
            return self._file

        def load(self, key: Any) -> Any:
            data = self._real().load(key)
            if data is not None:  # in use: the pruning keeps it
                try:
                    os.utime(self._real()._index_path)
                except OSError:
                    pass
            return data

        def save(self, key: Any, data: Any) -> None:
            if sys.modules.get(self._py_func.__module__) is None:
                # a module imported outside sys.modules (importlib by hand): numba pickles the
                # kernel's globals under a name no later process can import, so keep it in memory
                return
            self._real().save(key, data)
            self._prune()

        def flush(self) -> None:
            self._real().flush()

        def _prune(self) -> None:
            """Drop this kernel's versions unused for KEEP_DAYS days, and all but the KEEP_VERSIONS
            most recently used."""
            folder = Path(self._cache_path)
            mine = self._real()._index_name
            versions = sorted(folder.glob(f"{self._base}.*.nbi"), key=_mtime, reverse=True)
            others = [v for v in versions if v.name != mine]
            # "now" is the version just written (no clock read here)
            old = _mtime(folder / mine) - KEEP_DAYS * 86400.0
            for index in [v for k, v in enumerate(others) if k >= KEEP_VERSIONS - 1 or _mtime(v) < old]:
                stem = index.name[: -len(".nbi")]
                for f in [index, *folder.glob(f"{stem}.*.nbc")]:
                    try:
                        f.unlink()
                    except OSError:
                        pass  # another process took it first

    class _KernelCache(_caching.FunctionCache):
        _impl_class = _KernelCacheImpl

        def __init__(self, py_func: Callable[..., Any]) -> None:
            # numba's Cache.__init__ less its eager stamp (the callees may not exist yet)
            self._name = repr(py_func)
            self._py_func = py_func
            self._impl = self._impl_class(py_func)
            self._cache_path = self._impl.locator.get_cache_path()
            self._cache_file = _StampedIndexFile(self._cache_path, self._impl.filename_base, py_func)
            self.enable()


def _mtime(p: Path) -> float:
    try:
        return p.stat().st_mtime
    except OSError:
        return 0.0
