"""The document's laws by name, and the compiled dispatch over them.

Every law is declared once, beside its code, with :func:`autopilot.control.registry.register`
(:mod:`.tracking`, :mod:`.formation`, :mod:`.delayed`, :mod:`.attitude_sync`); this module imports
them all and takes the dispatch the registry generates: ``evaluate(law_id, ...)`` and
``exchange_row(law_id, ...)`` select a VTOL law's kernel by its id, so that a compiled caller (the
scenario engine, the vehicle loop) is compiled once for every law. An id that no law has raises.
Python callers use :data:`LAWS` by name. Chapter 3's laws (:data:`SYNC_LAWS`) are dispatched by
``attitude_sync.evaluate_sync`` on the same ids.
"""

from __future__ import annotations

import numpy as np

from . import attitude_sync, delayed, formation, jit, tracking  # noqa: F401 (the declarations register the laws)
from .jit import njit
from .registry import REGISTRY, LawDecl
from .types import AuxState, Estimate, Gains, Reference

# what a caller needs to know about one law (the declaration itself)
LawSpec = LawDecl

# by name (the order of every listing: the same whatever module was imported first); VTOL laws,
# Chapter 3's, and every law of both bodies. Filled by _fill_tables, kept in place by refresh().
LAWS: dict[str, LawDecl] = {}
SYNC_LAWS: dict[str, LawDecl] = {}
ALL_LAWS: dict[str, LawDecl] = {}


def _fill_tables() -> None:
    for table, body in ((LAWS, "vtol"), (SYNC_LAWS, "rigid-body"), (ALL_LAWS, None)):
        table.clear()  # in place: every module that imported a table sees the registry's laws
        table.update({d.name: d for d in sorted(REGISTRY.by_name.values(), key=lambda d: d.name)
                      if body is None or d.body == body})


_fill_tables()

_dispatch = REGISTRY.dispatch()
evaluate = _dispatch.evaluate  # (law_id, aux, est, ref, nb, gains) -> LawOutput
exchange_row = _dispatch.exchange_row  # (law_id, aux, est, ref, gains) -> row of MSG_DIM_MAX floats
msg_dim = _dispatch.msg_dim  # (law_id) -> columns of the law's row


def refresh() -> None:
    """Take the dispatch of the laws registered now (after a user's law was registered): the
    tables above gain it, ``evaluate``/``exchange_row``/``msg_dim`` are rebound, and every kernel
    this process compiled against the old dispatch compiles (or loads) again at its next call."""
    global _dispatch, evaluate, exchange_row, msg_dim
    new = REGISTRY.dispatch()
    if new is _dispatch:
        return
    old = {getattr(f, "py_func", f) for f in (evaluate, exchange_row, msg_dim)}
    stale = jit.reaching(old) if jit.JIT_ENABLED else []
    _fill_tables()
    _dispatch = new
    evaluate, exchange_row, msg_dim = new.evaluate, new.exchange_row, new.msg_dim
    jit.invalidate(stale)


def law_spec(name: str) -> LawDecl:
    """Look a law up by name (either body); the error lists the known names."""
    return REGISTRY.get(name)


_VERSIONS: dict[tuple, int] = {}


def law_version(decl: LawDecl) -> int:
    """The version of a law's code: the first 32 bits of :func:`.jit.source_digest` of its two
    functions (a VTOL law's ``evaluate`` and ``exchange``; Chapter 3's dispatch for a rigid-body
    law), never 0. It travels with the law id in every bus packet and in a formation upload, so
    that vehicles holding other sources of one law refuse each other (the same on every host and
    numba version that has the same sources)."""
    fns = ((decl.evaluate, decl.exchange) if decl.body == "vtol" else
           (attitude_sync.evaluate_sync, attitude_sync.bus_row_into, attitude_sync.integrate_sync_aux))
    key = (decl.name, *fns)
    v = _VERSIONS.get(key)
    if v is None:
        v = _VERSIONS[key] = int(jit.source_digest(*fns)[:8], 16) or 1
    return v


@njit
def exchange(law_id: int, aux: AuxState, est: Estimate, ref: Reference, gains: Gains) -> np.ndarray:
    """The exchanged variables as an array (msg_dim,) (see ``exchange_row``)."""
    row = exchange_row(law_id, aux, est, ref, gains)
    d = msg_dim(law_id)
    out = np.empty(d)
    for k in range(d):
        out[k] = row[k]
    return out
