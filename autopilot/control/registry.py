"""The law registry: one declaration per law, and the compiled dispatch generated from it.

A law is declared once, beside its code, as a :class:`LawDecl`: its name (the id that travels in
bus packets is derived from it), the variables it exchanges, its auxiliary and position states,
the delays it tolerates, its body type, and its two compiled functions (the law and its exchanged
row). The dispatch that compiled callers use -- ``evaluate(law_id, ...)`` and
``exchange_row(law_id, ...)`` -- is generated from the registered declarations as Python source,
written under the kernel cache (:func:`autopilot.control.jit.kernel_cache_dir`, named by the hash
of its text) and compiled like any other kernel, so that its cache entry follows the laws it
dispatches to. An id no declaration has is an error, never another law.

Pure: no I/O but the generated file, no clock.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from .jit import load_generated
from .types import AUX_NAMES, GAIN_NAMES, MSG_DIM_MAX

BODIES = ("vtol", "rigid-body")
SYNC_TRAITS = ("sends_rate", "link_aux", "sends_qe", "beta_state", "phi_state")
DELAYS = ("none", "constant", "time-varying", "arbitrary-constant")
ID_BITS = 31


def stable_law_id(name: str) -> int:
    """The law's id: the first 31 bits of the SHA-256 of its name (the same in every process, every
    version and on every machine; never 0)."""
    v = int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little") & ((1 << ID_BITS) - 1)
    return v or 1


@dataclass(frozen=True)
class Var:
    """One exchanged variable: ``width`` consecutive columns of the law's message row."""

    name: str
    width: int = 3
    description: str = ""


@dataclass(frozen=True)
class GainDecl:
    """One gain a law reads: a field of :class:`.types.Gains` (the document's symbols), its default
    and range (inclusive), unit and meaning."""

    name: str
    default: float
    min: float
    max: float
    unit: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if self.name not in GAIN_NAMES:
            raise ValueError(f"gain {self.name!r} is not a field of Gains (known: {', '.join(GAIN_NAMES)})")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"gain {self.name}: default {self.default} outside [{self.min}, {self.max}]")


# The document's gain symbols: unit and role. A document law declares the gains it reads with
# document_gains(); their defaults are those of its built-in scenario, their range [0, GAIN_MAX]
# (what each theorem needs beyond that is its conditions').
GAIN_SYMBOLS: dict[str, tuple[str, str]] = {
    "k_p": ("1/s^2", "stiffness of the auxiliary theta dynamics (5.5)/(6.3)"),
    "k_d": ("1/s", "damping of the auxiliary theta dynamics (5.5)/(6.3)"),
    "k_v": ("1/s", "gain of the vehicle's own velocity term u (5.7)/(6.4)"),
    "k_q": ("N m", "attitude gain of the torque (4.19)"),
    "k_omega": ("N m s", "rate damping of the torque (4.19)"),
    "k_beta": ("1/s", "gain of beta (4.18)/(5.14)"),
    "k_psi": ("1/s", "gain of the filter psi (4.32)/(5.28)"),
    "k_r": ("1/s^2", "gain of (4.31)"),
    "l_p": ("1/s", "L_p: observer (4.39)/(5.35), second auxiliary input (5.46)/(6.23), or (6.43)"),
    "l_d": ("1/s", "L_d: second auxiliary input (5.46)/(6.23), or (6.43)"),
    "l_v": ("1/s", "L_v: observer (4.39)/(5.35)"),
    "l_psi": ("1/s", "L_psi of (6.44)"),
    "lam": ("", "lambda of (6.33)"),
}
GAIN_MAX = 1000.0


def document_gains(**defaults: float) -> tuple[GainDecl, ...]:
    """GainDecls of the document's symbols with these defaults (see GAIN_SYMBOLS)."""
    return tuple(GainDecl(name, float(v), 0.0, GAIN_MAX, *GAIN_SYMBOLS[name]) for name, v in defaults.items())


@dataclass(frozen=True)
class LawDecl:
    """Everything the product needs to know about one law.

    ``evaluate(aux, est, ref, nb, gains) -> LawOutput`` and ``exchange(aux, est, ref, gains) ->
    row`` are the law's compiled functions (VTOL laws; see :mod:`.types`); ``exchanged`` names the
    columns of the row (at most MSG_DIM_MAX in all). ``aux_states``: the AuxState fields the law
    integrates; ``position_states``: those that are positions (NED m), moved with a translation of
    the formation (the law is invariant under it) and with an air start. ``delays``: what the
    theorem tolerates (one of DELAYS). A rigid-body law's ``evaluate(aux, est, ref, nb, g) ->
    SyncOutput`` is dispatched by Chapter 3's generated ``evaluate_sync`` (:meth:`Registry.sync_dispatch`),
    its exchange by its ``sync_traits``. ``gains``: the gains it reads, with defaults and ranges
    (a scenario's missing gains take the defaults; one outside its range is refused).
    ``conditions``: callables ``(scenario) -> list[Verdict]`` (:mod:`.conditions`), what
    ``gcs formation check``, the runners and a vehicle's COMMIT run besides the graph and delay
    checks every law gets; a law from outside the package that declares none flies only unchecked.
    ``sync_traits`` (rigid-body laws; Chapter 3's generated dispatch reads them): "sends_rate"
    (omega_j in the bus row: the baselines (3.3)-(3.8)), "link_aux" (one Q-bar_ij per link and
    q^e_jk entries: the first approach, Theorems 3.1-3.2), "sends_qe" (Q^e_j: Theorem 3.2),
    "beta_state" (beta_i is a state, (3.38): the second approach), "phi_state" (Phi_i of (3.57)).
    ``predict_neighbours``: a neighbour's values are predicted linearly past its newest sample
    (False: held, for a law whose exchanged states' consensus a prediction destabilises).
    ``source``: "document" for the laws of the source document (their conditions are
    :mod:`.law_conditions`'), else where the declaration was loaded from.
    """

    name: str
    equations: str
    exchanged: tuple[Var, ...] = ()
    evaluate: Callable[..., Any] | None = None
    exchange: Callable[..., Any] | None = None
    body: str = "vtol"
    aux_states: tuple[str, ...] = ()
    position_states: tuple[str, ...] = ()
    delays: str = "none"
    uses_velocity: bool = True
    formation: bool = True
    beta: str = "compensating"  # (5.14)-family or "plain" (5.51) with erratum 3; "none": Chapter 3
    attitude_reference: bool = False  # Chapter 3: tracks Q_d(t) (3.61)
    predict_neighbours: bool = True
    sync_traits: tuple[str, ...] = ()  # a rigid-body law's structure (SYNC_TRAITS)
    gains: tuple[GainDecl, ...] = ()
    conditions: tuple[Callable[..., Any], ...] = ()
    source: str = ""
    law_id: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "law_id", stable_law_id(self.name))
        where = f"law {self.name!r}"
        if self.body not in BODIES:
            raise ValueError(f"{where}: body {self.body!r} is not one of {BODIES}")
        if self.delays not in DELAYS:
            raise ValueError(f"{where}: delays {self.delays!r} is not one of {DELAYS}")
        names = [g.name for g in self.gains]
        if len(set(names)) != len(names):
            raise ValueError(f"{where}: a gain is declared twice in {names}")
        bad_traits = [t for t in self.sync_traits if t not in SYNC_TRAITS]
        if bad_traits:
            raise ValueError(f"{where}: sync traits {bad_traits} are not among {SYNC_TRAITS}")
        if self.body == "vtol" and self.msg_dim > MSG_DIM_MAX:
            raise ValueError(f"{where}: exchanges {self.msg_dim} floats, more than a packet row holds "
                             f"({MSG_DIM_MAX})")
        if self.body == "vtol":
            bad = [s for s in (*self.aux_states, *self.position_states) if s not in AUX_NAMES]
            if bad:
                raise ValueError(f"{where}: {bad} are not auxiliary states (known: {', '.join(AUX_NAMES)})")
            if not set(self.position_states) <= set(self.aux_states):
                raise ValueError(f"{where}: position states {self.position_states} must be among its "
                                 f"auxiliary states {self.aux_states}")
            if self.evaluate is None or self.exchange is None:
                raise ValueError(f"{where}: a VTOL law needs its evaluate and exchange functions")

    @property
    def msg_dim(self) -> int:
        """Columns of its message row (Neighbours.msg)."""
        return sum(v.width for v in self.exchanged)

    @property
    def msg_fields(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.exchanged)


class Registry:
    """The registered laws by name and by id, and the dispatch generated for them."""

    def __init__(self) -> None:
        self.by_name: dict[str, LawDecl] = {}
        self.by_id: dict[int, LawDecl] = {}
        self._dispatch: ModuleType | None = None
        self._sync_dispatch: ModuleType | None = None

    def register(self, decl: LawDecl) -> LawDecl:
        """Add ``decl``; a second declaration of a name, or an id taken by another name, is refused."""
        if decl.name in self.by_name:
            if self.by_name[decl.name] is decl:
                return decl
            raise ValueError(f"law {decl.name!r} is declared twice")
        other = self.by_id.get(decl.law_id)
        if other is not None:
            raise ValueError(f"laws {other.name!r} and {decl.name!r} derive the same id {decl.law_id}: rename one")
        self.by_name[decl.name] = decl
        self.by_id[decl.law_id] = decl
        self._dispatch = None
        self._sync_dispatch = None
        return decl

    def unregister(self, name: str) -> None:
        """Take a law out (a test's, or one replaced by a new version of its file); the document's
        laws stay. Call ``laws.refresh()`` after."""
        decl = self.by_name.get(name)
        if decl is None:
            return
        if decl.source == "document":
            raise ValueError(f"law {name!r} is one of the document's: it stays registered")
        del self.by_name[name]
        del self.by_id[decl.law_id]
        self._dispatch = None
        self._sync_dispatch = None

    def get(self, name: str) -> LawDecl:
        try:
            return self.by_name[name]
        except KeyError:
            raise ValueError(f"unknown law {name!r}; known laws: {', '.join(self.by_name)}") from None

    def by_law_id(self, law_id: int) -> LawDecl:
        try:
            return self.by_id[int(law_id)]
        except KeyError:
            raise ValueError(f"unknown law id {law_id}") from None

    def vtol(self) -> list[LawDecl]:
        """The VTOL laws, by name (the generated dispatch's order: the same text in every process)."""
        return sorted((d for d in self.by_name.values() if d.body == "vtol"), key=lambda d: d.name)

    def rigid(self) -> list[LawDecl]:
        """The rigid-body laws, by name."""
        return sorted((d for d in self.by_name.values() if d.body == "rigid-body"), key=lambda d: d.name)

    def sync_dispatch(self) -> ModuleType:
        """The generated dispatch of the registered rigid-body laws (``evaluate_sync`` and the
        predicates of their ``sync_traits``), made once per set of laws."""
        if self._sync_dispatch is None:
            self._sync_dispatch = load_generated(sync_dispatch_source(self.rigid()), "sync")
        return self._sync_dispatch

    def dispatch(self) -> ModuleType:
        """The generated dispatch module of the registered VTOL laws (``evaluate``, ``exchange_row``,
        ``msg_dim``), made once per set of laws."""
        if self._dispatch is None:
            self._dispatch = load_generated(dispatch_source(self.vtol()), "dispatch")
        return self._dispatch


def _binding(alias: str, fn: Callable[..., Any], note: str) -> str:
    """A generated module's line binding ``alias`` to ``fn`` (its python function, or the kernel of
    it) as the module that defines it holds it."""
    py = getattr(fn, "py_func", fn)
    return f"{alias} = getattr(sys.modules[{py.__module__!r}], {py.__name__!r})  # {note}"


def sync_dispatch_source(decls: list[LawDecl]) -> str:
    """The Python source of Chapter 3's dispatch over rigid-body ``decls``: ``evaluate_sync(law_id,
    aux, est, ref, nb, g)`` (an id no law has gets NaN) and one predicate ``<trait>(law_id)`` per
    entry of SYNC_TRAITS, true for the laws that declare it."""
    lines = [
        '"""Generated by autopilot.control.registry from the registered rigid-body laws: do not edit."""',
        "import math",
        "import sys",
        "",
        "from autopilot.control.jit import njit",
        "",
    ]
    names: dict[int, str] = {}
    for k, d in enumerate(decls):
        lines.append(_binding(f"_law{k}", d.evaluate, d.name))
        names[d.law_id] = f"_law{k}"
    mod = getattr(decls[0].evaluate, "__module__", "") if decls else ""
    lines += ["", f"SyncOutput = sys.modules[{mod!r}].SyncOutput" if decls else "", "", "",
              "@njit", "def evaluate_sync(law_id, aux, est, ref, nb, g):",
              '    """Run the rigid-body law with id ``law_id`` (registry.stable_law_id of its name)."""']
    for law_id, fn in names.items():
        lines.append(f"    if law_id == {law_id}:\n        return {fn}(aux, est, ref, nb, g)")
    lines += ["    n = math.nan", "    v = (n, n, n)", "    return SyncOutput(v, v, v, v, n)"]
    for trait in SYNC_TRAITS:
        ids = [d.law_id for d in decls if trait in d.sync_traits]
        cond = " or ".join(f"law_id == {i}" for i in ids) or "False"
        lines += ["", "", "@njit", f"def {trait}(law_id):", f"    return {cond}"]
    return "\n".join(lines) + "\n"


def dispatch_source(decls: list[LawDecl]) -> str:
    """The Python source of the dispatch over ``decls`` (each law's functions taken from the module
    that defines them). An id no law has gets NaN (a command no vehicle flies, and no other law's):
    raising there instead would cost the compiled callers a few per cent; the ids are checked where
    they enter (:meth:`Registry.by_law_id`)."""
    lines = [
        '"""Generated by autopilot.control.registry from the registered laws: do not edit."""',
        "import math",
        "import sys",
        "",
        "from autopilot.control.jit import njit",
        "from autopilot.control.types import AuxState, LawOutput",
        "",
    ]
    names: dict[int, tuple[str, str]] = {}
    for k, d in enumerate(decls):
        for role, fn in (("law", d.evaluate), ("exchange", d.exchange)):
            lines.append(_binding(f"_{role}{k}", fn, d.name))
        names[d.law_id] = (f"_law{k}", f"_exchange{k}")
    nan_row = ", ".join(["n"] * MSG_DIM_MAX)
    lines += ["", "", "@njit", "def _unknown_law():",
              "    n = math.nan",
              "    v = (n, n, n)",
              "    return LawOutput(n, v, v, (n, n, n, n), v, v, AuxState(v, v, v, v, v, v, v, v), n)",
              "", "", "@njit", "def _unknown_row():",
              "    n = math.nan",
              f"    return ({nan_row})",
              "", "", "@njit", "def evaluate(law_id, aux, est, ref, nb, gains):",
              '    """Run the law with id ``law_id`` (registry.stable_law_id of its name)."""']
    for law_id, (law, _) in names.items():
        lines.append(f"    if law_id == {law_id}:\n        return {law}(aux, est, ref, nb, gains)")
    lines.append("    return _unknown_law()")
    lines += ["", "", "@njit", "def exchange_row(law_id, aux, est, ref, gains):",
              f'    """The law\'s exchanged row, padded to {MSG_DIM_MAX} floats."""']
    for law_id, (_, exch) in names.items():
        lines.append(f"    if law_id == {law_id}:\n        return {exch}(aux, est, ref, gains)")
    lines.append("    return _unknown_row()")
    lines += ["", "", "@njit", "def msg_dim(law_id):", '    """Columns of the law\'s message row."""']
    for d in decls:
        lines.append(f"    if law_id == {d.law_id}:\n        return {d.msg_dim}")
    lines.append('    raise ValueError("unknown law id")')
    return "\n".join(lines) + "\n"


REGISTRY = Registry()


def register(decl: LawDecl) -> LawDecl:
    """Add a law to the process's registry (see :meth:`Registry.register`)."""
    return REGISTRY.register(decl)


def document_law(decl: LawDecl) -> LawDecl:
    """Register one of the source document's laws (``source`` "document")."""
    return REGISTRY.register(dataclasses.replace(decl, source="document"))
