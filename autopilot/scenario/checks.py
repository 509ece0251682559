"""The conditions, evaluated on a parsed scenario (the one checker every program uses).

``check_scenario`` returns one :class:`~autopilot.control.conditions.Verdict` per condition: what
every law gets -- the graph connected (Section 2.5), the links' delays against what the law
declares it tolerates, the gains within their declared ranges -- then the conditions the law
declares (``LawDecl.conditions``): for the document's laws, their theorems' (Assumption 4.1 or
(6.13), the observer and delay conditions, the a-priori thrust or torque bound, the loop rate,
Chapter 3's graph and gain conditions: :mod:`autopilot.control.law_conditions`). A law that
declares none is refused (it flies only unchecked). ``gcs formation check``, the vehicle's upload
validation, the runner and the launcher all call this one function.
"""

from __future__ import annotations

from autopilot.control import conditions as cond

from .model import Scenario


def thrust_bound_n(scn: Scenario) -> float:
    """The largest a-priori thrust bound over the scenario's vehicles (N): (4.14)/(5.26)/(6.7) for
    the document's laws, the ``thrust_bound_n`` a law's declared conditions give (NaN if none)."""
    declared = [float(v.values["thrust_bound_n"]) for v in scn.verdicts
                if isinstance(v.values.get("thrust_bound_n"), int | float)]
    return max(declared) if declared else float("nan")


def torque_bounds_nm(scn: Scenario) -> list[float | None]:
    """Each vehicle's a-priori torque bound ((3.27)/(3.37); None where the law has none)."""
    return [None if vd.values["torque_bound_nm"] == "none" else float(vd.values["torque_bound_nm"])
            for vd in scn.verdicts if vd.name == "torque_bound"]


def delay_verdicts(scn: Scenario) -> list[cond.Verdict]:
    """The links' delays against what the law tolerates (its declaration's ``delays``)."""
    law = scn.law
    out = []
    emus = [e for lk in scn.links for e in (lk.emu_ij, lk.emu_ji)]
    # jitter makes a delay time-varying; loss is outside every theorem and is allowed everywhere
    delay_kinds = {e.delay.kind for e in emus} | ({"jitter"} if any(e.jitter_s > 0 for e in emus) else set())
    delayed = any(e.delay.bound_s() > 0 or e.jitter_s > 0 for e in emus)
    if law.delays == "none" and delayed:
        why = (" (Chapter 3 has no delay analysis)" if law.body == "rigid-body" else "; use a Chapter 6 law for delays")
        out.append(cond.Verdict("delay_free", law.equations, False, f"{law.name} assumes undelayed communication{why}"))
    if law.delays in ("constant", "arbitrary-constant") and delay_kinds - {"constant"}:
        out.append(cond.Verdict("constant_delays", law.equations, False,
                                f"{law.name} assumes constant delays; got {sorted(delay_kinds)} (use thm6.2)"))
    return out


def check_scenario(scn: Scenario) -> list[cond.Verdict]:
    """What every law gets (module docstring), then the conditions the law declares."""
    law = scn.law
    out: list[cond.Verdict] = []
    if law.formation and scn.n > 1:
        out.append(cond.check_connected(scn.n, [(lk.i, lk.j) for lk in scn.links]))
    out += delay_verdicts(scn)
    if not scn.rigid_body:
        for v in scn.vehicles:
            for gd in law.gains:
                value = float(getattr(v.gains, gd.name))
                if not gd.min <= value <= gd.max:
                    out.append(cond.Verdict("gain_range", law.equations, False,
                                            f"vehicle {v.vid}: {gd.name} = {value:g} outside the declared "
                                            f"[{gd.min:g}, {gd.max:g}] {gd.unit}".rstrip()))
    if not law.conditions:
        out.append(cond.Verdict("conditions_declared", law.equations, False,
                                f"law {law.name} ({law.source}) declares no conditions: nothing says it "
                                "converges; fly it with --unchecked"))
    for c in law.conditions:
        out += list(c(scn))
    return out


def failed(verdicts: list[cond.Verdict]) -> list[cond.Verdict]:
    return [v for v in verdicts if not v.passed]
