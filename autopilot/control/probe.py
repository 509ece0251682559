"""A law evaluated once before anything flies it: the checks a law from outside the package passes
when it is loaded (:func:`autopilot.scenario.user_laws.load_law`).

- its two functions take ``(aux, est, ref, nb, gains)`` and ``(aux, est, ref, gains)``;
- compiled, they are numba kernels (``autopilot.control.jit.njit``), and numba compiles them for
  the very types the compiled callers pass (:mod:`.packed`'s tuples, the engine's arrays);
- on a probe -- a vehicle hovering on its slot at rest, two neighbours on theirs, the law's
  declared default gains -- the command, the law's derived quantities, the auxiliary rates and the
  exchanged row are finite, and the row has MSG_DIM_MAX columns (the declared ones first).

A failure is a :class:`LawProbeError` naming the file, the line and what is wrong. Pure: no I/O,
no clock.
"""

from __future__ import annotations

import inspect
import math
import re
import traceback
from typing import Any

import numpy as np

from .jit import JIT_ENABLED
from .packed import pack_gains, unpack_aux, unpack_est, unpack_gains, unpack_ref
from .registry import LawDecl
from .types import AUX_NAMES, MSG_DIM_MAX, Gains, Neighbours, make_gains

EVALUATE_PARAMS = ("aux", "est", "ref", "nb", "gains")
EXCHANGE_PARAMS = ("aux", "est", "ref", "gains")
# the probe: hovering 10 m up, at rest on its slot; two neighbours 2 m north and 2 m east on theirs
PROBE_POS_NED_M = np.array([0.0, 0.0, -10.0])
PROBE_NEIGHBOUR_OFFSETS_NED_M = np.array([[-2.0, 0.0, 0.0], [0.0, -2.0, 0.0]])  # delta_ij = p_i - p_j


class LawProbeError(ValueError):
    """A law that must not fly: ``where`` is ``file:line``."""

    def __init__(self, where: str, what: str) -> None:
        super().__init__(f"{where}: {what}")
        self.where = where
        self.what = what


def _py(fn: Any) -> Any:
    return getattr(fn, "py_func", fn)


def _def_line(fn: Any) -> str:
    py = _py(fn)
    try:
        lines, first = inspect.getsourcelines(py)
        # the def line, past its decorators
        k = next((k for k, ln in enumerate(lines) if ln.lstrip().startswith(("def ", "async def "))), 0)
        return f"{inspect.getsourcefile(py)}:{first + k}"
    except (OSError, TypeError):
        return f"{getattr(py, '__module__', '?')}.{getattr(py, '__qualname__', '?')}"


def _check_signature(fn: Any, params: tuple[str, ...], role: str) -> None:
    try:
        sig = inspect.signature(_py(fn))
    except (TypeError, ValueError):
        raise LawProbeError(_def_line(fn), f"the law's {role} is not a function") from None
    ps = list(sig.parameters.values())
    positional = [p for p in ps if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if len(positional) != len(params) or len(ps) != len(params):
        got = ", ".join(p.name for p in ps)
        raise LawProbeError(_def_line(fn), f"{_py(fn).__name__}({got}): the law's {role} takes "
                            f"({', '.join(params)})")


def _check_compiled(fn: Any, role: str) -> None:
    if JIT_ENABLED and not hasattr(fn, "py_func"):
        raise LawProbeError(_def_line(fn), f"{_py(fn).__name__}, the law's {role}, is not compiled: decorate it "
                            "with @njit (from autopilot.control.jit import njit)")


# numba's "During: typing of call at /abs/path.py (53)" (its "File" lines are relative paths)
_NUMBA_LOCATION = re.compile(r" at (\S+\.py) \((\d+)\)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _where_failed(exc: BaseException, fn: Any) -> str:
    """The innermost line of the law's own file in a numba error or a traceback, else its def line."""
    file = inspect.getsourcefile(_py(fn)) or ""
    hits = [f"{f}:{n}" for f, n in _NUMBA_LOCATION.findall(_ANSI.sub("", str(exc))) if f == file]
    if hits:
        return hits[-1]
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == file]
    return f"{file}:{frames[-1].lineno}" if frames else _def_line(fn)


def _first_line(exc: BaseException) -> str:
    """The exception's type and the first line that says what is wrong (numba's first lines name
    its pipeline; a signature it found no implementation for follows on a ">>>" line)."""
    lines = [ln.strip() for ln in _ANSI.sub("", str(exc)).splitlines()]
    for k, line in enumerate(lines):
        if line and not line.startswith(("Failed in nopython mode pipeline", "File ", "During:", "^")):
            nxt = next((x for x in lines[k + 1:] if x), "")
            return f"{type(exc).__name__}: {line}" + (f" {nxt}" if nxt.startswith(">>>") else "")
    return type(exc).__name__


def _call(fn: Any, role: str, *args: Any) -> Any:
    try:
        return fn(*args)
    except Exception as e:  # noqa: BLE001 - numba's typing errors and the law's own, reported as such
        compiling = type(e).__module__.startswith("numba")
        what = "numba cannot compile it" if compiling else "it raises"
        raise LawProbeError(_where_failed(e, fn), f"{_py(fn).__name__}, the law's {role}: {what}: "
                            f"{_first_line(e)}") from None


def _flat(x: Any) -> list[float]:
    if isinstance(x, tuple):
        return [v for item in x for v in _flat(item)]
    return [float(v) for v in np.atleast_1d(np.asarray(x, dtype=float)).ravel()]


def probe_inputs(decl: LawDecl, gains: Gains | None = None) -> tuple:
    """((aux, est) of the probe vehicle, its neighbours' [(aux, est)], ref, gains), in the compiled
    callers' types: AuxState/Estimate/Reference of tuples (:mod:`.packed`), Gains of scalars and
    arrays (``gains``, by default the declared defaults with mass 3 kg, gravity 9.8 m/s^2)."""
    if gains is None:
        gains = make_gains(**{g.name: g.default for g in decl.gains})
    g = unpack_gains(pack_gains(gains), np.ascontiguousarray(gains.inertia_kg_m2),
                     np.ascontiguousarray(gains.k_omega_axis))

    def vehicle(pos: np.ndarray) -> tuple:
        x = np.zeros(13)
        x[0:3] = pos
        x[9] = 1.0  # identity, scalar last (x, y, z, w)
        aux = np.zeros((8, 3))
        for name in decl.position_states:
            aux[AUX_NAMES.index(name)] = pos
        return unpack_aux(aux), unpack_est(x)

    ref = np.zeros((5, 3))
    ref[0] = PROBE_POS_NED_M
    me = vehicle(PROBE_POS_NED_M)
    others = [vehicle(PROBE_POS_NED_M - d) for d in PROBE_NEIGHBOUR_OFFSETS_NED_M]
    return me, others, unpack_ref(ref), g


def probe(decl: LawDecl, gains: Gains | None = None) -> None:
    """Evaluate a VTOL law once on the probe (module docstring), with ``gains`` (by default its
    declared defaults); LawProbeError if anything is wrong."""
    _check_signature(decl.evaluate, EVALUATE_PARAMS, "evaluate")
    _check_signature(decl.exchange, EXCHANGE_PARAMS, "exchange")
    _check_compiled(decl.evaluate, "evaluate")
    _check_compiled(decl.exchange, "exchange")
    (aux, est), others, ref, gains = probe_inputs(decl, gains)
    rows = []
    for role_aux, role_est in [(aux, est), *others]:
        row = _flat(_call(decl.exchange, "exchange", role_aux, role_est, ref, gains))
        if len(row) != MSG_DIM_MAX:
            raise LawProbeError(_def_line(decl.exchange), f"{_py(decl.exchange).__name__} returns {len(row)} "
                                f"values: a law's exchange returns a row of {MSG_DIM_MAX}, its declared "
                                f"{decl.msg_dim} ({', '.join(decl.msg_fields) or 'none'}) first, zeros after "
                                "(autopilot.control.formation.msg6, msg9)")
        bad = [k for k, v in enumerate(row) if not math.isfinite(v)]
        if bad:
            raise LawProbeError(_def_line(decl.exchange), f"{_py(decl.exchange).__name__} returns a non-finite "
                                f"row on the probe (columns {bad}: a vehicle hovering at rest on its slot)")
        rows.append(row)
    msg = np.array(rows[1:])
    nb = Neighbours(np.ones(2), np.ascontiguousarray(PROBE_NEIGHBOUR_OFFSETS_NED_M), msg)
    out = _call(decl.evaluate, "evaluate", aux, est, ref, nb, gains)
    fields = getattr(out, "_fields", ())
    if "thrust_n" not in fields:
        raise LawProbeError(_def_line(decl.evaluate), f"{_py(decl.evaluate).__name__} returns a "
                            f"{type(out).__name__}, not a LawOutput (autopilot.control.types)")
    # the attitude loop (command.vtol_output, the document's (4.19)) divides by these
    unset = [g for g in ("k_q", "k_omega", "k_beta") if getattr(gains, g) == 0.0]
    for name in ("thrust_n", "torque_frd_nm", "force_ned_m_s2", "quat_d_xyzw", "rate_d_frd_rad_s",
                 "omega_aux_frd_rad_s", "aux_rate"):
        values = _flat(getattr(out, name))
        if not all(math.isfinite(v) for v in values):
            hint = (f"; {', '.join(unset)} are 0 there (not declared): the attitude loop needs them, declare "
                    "them with GainDecl" if unset else "")
            raise LawProbeError(_def_line(decl.evaluate), f"{_py(decl.evaluate).__name__} returns a non-finite "
                                f"{name} ({', '.join(f'{v:g}' for v in values)}) on the probe (a vehicle hovering "
                                f"at rest on its slot, its two neighbours on theirs, the declared default "
                                f"gains){hint}")
