"""Everything a law's author needs, in one import: ``from autopilot.control.api import *``.

A VTOL law is two compiled functions and a declaration (see docs/laws.md):

- ``evaluate(aux, est, ref, nb, gains) -> LawOutput`` and ``exchange(aux, est, ref, gains) -> row``
  (a tuple of MSG_DIM_MAX floats, its declared columns first: :func:`msg3`, :func:`msg6`,
  :func:`msg9`), both decorated with :func:`njit`;
- a :class:`LawDecl` naming them, with the variables exchanged (:class:`Var`), the gains
  (:class:`GainDecl`) and the conditions checked before flight (functions of the scenario returning
  :class:`Verdict` lists).

The types (:class:`Estimate`, :class:`Reference`, :class:`Neighbours`, :class:`AuxState`,
:class:`Gains`, :class:`LawOutput`) say what each argument holds, with units and frames (NED
metres, FRD rad/s, quaternions x, y, z, w). The helpers: 3-vectors as tuples (:mod:`.vec`), the
saturation chi of (2.33) and its derivatives' diagonals (:mod:`.saturation`), sums over the
neighbours' rows (:func:`coupling` with the offsets delta_ij, :func:`rel_coupling` without), and
the step from a force to a command (:mod:`.command`: :func:`under_force`, Lemma 4.1's thrust and
attitude with the acceleration under them, :func:`jerk_under`, its rate, and :func:`vtol_output`,
the attitude loop and the law's output).
"""

from .command import ForceCommand, jerk_under, under_force, vtol_output
from .conditions import Verdict
from .extraction import extract, extraction_margin
from .formation import coupling, msg3, msg6, msg9, rel_coupling
from .jit import njit
from .registry import GainDecl, LawDecl, Var
from .saturation import chi, h_diag, h_dot_diag
from .types import MSG_DIM_MAX, AuxState, Estimate, Gains, LawOutput, Neighbours, Reference
from .vec import E3, ZERO3, add, axpy, cross, dot, mul, neg, norm, row3, scale, sub, v3

__all__ = [
    "E3", "MSG_DIM_MAX", "ForceCommand", "ZERO3", "AuxState", "Estimate", "GainDecl", "Gains", "LawDecl", "LawOutput",
    "Neighbours", "Reference", "Var", "Verdict", "add", "axpy", "chi", "coupling",
    "cross", "dot", "extract", "extraction_margin", "h_diag", "h_dot_diag", "jerk_under", "msg3", "msg6", "msg9",
    "mul", "neg", "njit", "norm", "rel_coupling", "row3", "scale", "sub", "under_force", "v3", "vtol_output",
]
