"""The document's conditions, evaluated on a parsed scenario (the one checker every program uses).

``check_scenario`` returns one :class:`~autopilot.control.conditions.Verdict` per condition the
scenario's theorem needs: graph connected (Section 2.5); Assumption 4.1 (a)-(d) for Chapters 4-5
or (6.13) for Chapter 6; the observer conditions (4.42)/(5.38); the delay conditions
(6.14)/(6.29) against the declared bound; constant delays where 6.1, 6.3, 6.4 need them and none
for Chapters 4-5; a rest reference for Chapter 6; the a-priori thrust bound (4.14)/(5.26)/(6.7)
against ``max_thrust_n``; and the loop rate's discrete stability. ``gcs formation check``, the
vehicle's upload validation, the runner and the launcher all call this one function.
"""

from __future__ import annotations

import numpy as np

from autopilot.control import conditions as cond

from .model import Scenario


def link_weight_sums(scn: Scenario) -> np.ndarray:
    """sum_j k_ij for each vehicle (N,): the weights of its links."""
    weight_sum = np.zeros(scn.n)
    for lk in scn.links:
        weight_sum[lk.i] += lk.weight
        weight_sum[lk.j] += lk.weight
    return weight_sum


def thrust_bound_n(scn: Scenario) -> float:
    """The largest a-priori thrust bound (4.14)/(5.26)/(6.7) over the scenario's vehicles (N); for a
    law from outside the package, the largest ``thrust_bound_n`` its declared conditions gave (NaN
    if they give none)."""
    if scn.law.source != "document":
        declared = [float(v.values["thrust_bound_n"]) for v in scn.verdicts
                    if isinstance(v.values.get("thrust_bound_n"), int | float)]
        return max(declared) if declared else float("nan")
    acc = scn.reference.acc_sup_norm()
    weight_sum = link_weight_sums(scn)
    return max(cond.thrust_bound_n(v.gains.mass_kg, v.gains.gravity_m_s2, acc,
                                   cond.saturated_gain_sum(scn.law.name, v.gains.k_p, v.gains.k_d, v.gains.k_v,
                                                           weight_sum[k]))
               for k, v in enumerate(scn.vehicles))


# Chapter 3's laws: what each needs of the graph, the gains and the reference
TREE_LAWS = {"cor3.1", "thm3.2", "thm3.4", "thm3.5", "full3.8"}
GAIN_2_31_LAWS = {"full3.3", "thm3.1", "thm3.3"}
POSITIVE_GAINS = {
    "full3.3": ("k_p", "k_d"), "full3.8": (), "thm3.1": ("k_p", "k_d", "lam", "lam_link"),
    "cor3.1": ("k_d", "lam", "lam_link"), "thm3.2": ("lam", "lam_link"), "thm3.3": ("k_p", "lam"),
    "thm3.4": ("lam",), "thm3.5": ("lam",),
}
WEIGHT_D_LAWS = {"full3.3", "full3.8", "thm3.1", "cor3.1", "thm3.2"}


def check_rigid_body(scn: Scenario) -> list[cond.Verdict]:
    """The conditions of Chapter 3's theorems (and the baselines' (3.3)-(3.8))."""
    out: list[cond.Verdict] = []
    law = scn.law
    n = scn.n
    edges = [(lk.i, lk.j) for lk in scn.links]
    out.append(cond.check_connected(n, edges))
    if law.name in TREE_LAWS:
        out.append(cond.check_tree(n, edges, law.name))
    ref = scn.attitude_reference
    if not law.attitude_reference and ref is not None and not ref.is_rest:
        out.append(cond.Verdict("reference_none", law.equations, False,
                                f"{law.name} synchronises without a reference: remove formation.reference"))
    if law.name in WEIGHT_D_LAWS:
        thin = [f"{scn.vehicles[lk.i].vid}-{scn.vehicles[lk.j].vid}" for lk in scn.links if lk.weight_d <= 0]
        if thin:
            out.append(cond.Verdict("weight_d_positive", law.equations, False,
                                    f"{law.name} needs k^d_ij > 0 (links' weight_d) on every link; missing on "
                                    f"{', '.join(thin)}"))
    if any(e.delay.bound_s() > 0 or e.jitter_s > 0 for lk in scn.links for e in (lk.emu_ij, lk.emu_ji)):
        out.append(cond.Verdict("delay_free", law.equations, False,
                                f"{law.name} assumes undelayed communication (Chapter 3 has no delay analysis)"))
    wp = np.zeros(n)
    wd = np.zeros(n)
    for lk in scn.links:
        wp[lk.i] += lk.weight
        wp[lk.j] += lk.weight
        wd[lk.i] += lk.weight_d
        wd[lk.j] += lk.weight_d
    rho = ref.rate_sup_rad_s() if ref is not None else 0.0
    varrho = ref.rate_dot_sup_rad_s2() if ref is not None else 0.0
    in_set = [v.vid for v in scn.vehicles if v.sync_gains.k_v > 0]
    if law.name == "thm3.5":
        out.append(cond.Verdict("set_I", "(3.53)", bool(in_set),
                                f"the set I (k_v > 0) is {in_set}" if in_set else
                                "Theorem 3.5 needs k_v > 0 on at least one vehicle (the set I is empty)",
                                {"set_I": in_set}))
    for k, v in enumerate(scn.vehicles):
        g = v.sync_gains
        tag = f"vehicle {v.vid}"
        if law.name in GAIN_2_31_LAWS:
            vg = cond.check_gain_2_31(g.k_p, wp[k])
            vg.detail = f"{tag}: {vg.detail}"
            out.append(vg)
        if law.name == "cor3.1" and g.k_p != 0:
            out.append(cond.Verdict("corollary_k_p_zero", "Corollary 3.1", False,
                                    f"{tag}: Corollary 3.1 sets k_p = 0 (got {g.k_p:g}); with k_p > 0 use thm3.1"))
        needed = POSITIVE_GAINS[law.name] + (("lam_bar",) if law.name == "thm3.5" and g.k_v > 0 else ())
        for gname in needed:
            if getattr(g, gname) <= 0:
                out.append(cond.Verdict("gain_positive", law.equations, False, f"{tag}: {gname} must be > 0"))
        j_norm = float(np.linalg.eigvalsh(np.asarray(g.inertia_kg_m2, float)).max())
        bound = cond.torque_bound_nm(law.name, j_norm, rho, varrho, g.k_p, g.k_d, wp[k], wd[k])
        vt = cond.check_torque_bound(law.name, bound, v.max_torque_nm)
        vt.detail = f"{tag}: {vt.detail}"
        out.append(vt)
    return out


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
        out.append(cond.Verdict("delay_free", law.equations, False,
                                f"{law.name} assumes undelayed communication; use a Chapter 6 law for delays"))
    if law.delays in ("constant", "arbitrary-constant") and delay_kinds - {"constant"}:
        out.append(cond.Verdict("constant_delays", law.equations, False,
                                f"{law.name} assumes constant delays; got {sorted(delay_kinds)} (use thm6.2)"))
    return out


def check_declared(scn: Scenario) -> list[cond.Verdict]:
    """A law from outside the package: the graph, the delays, its declared gain ranges, then the
    conditions it declares. One that declares none fails here (it flies only unchecked)."""
    law = scn.law
    out: list[cond.Verdict] = []
    if law.formation and scn.n > 1:
        out.append(cond.check_connected(scn.n, [(lk.i, lk.j) for lk in scn.links]))
    out += delay_verdicts(scn)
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


def check_scenario(scn: Scenario) -> list[cond.Verdict]:
    """Every condition the chosen theorem needs, evaluated on the scenario's numbers."""
    if scn.law.source != "document":
        return check_declared(scn)
    if scn.rigid_body:
        return check_rigid_body(scn)
    out: list[cond.Verdict] = []
    law = scn.law
    n = scn.n
    weight_sum = link_weight_sums(scn)
    if law.formation and n > 1:
        out.append(cond.check_connected(n, [(lk.i, lk.j) for lk in scn.links]))
    acc_sup = scn.reference.acc_sup_norm()
    chapter6 = law.name.startswith("thm6")
    if chapter6:
        rest = scn.reference.acc_sup_norm() == 0 and not np.any(scn.reference.c) and not np.any(scn.reference.amp)
        out.append(cond.Verdict("reference_rest", "(6.1)", rest,
                                "Chapter 6 stabilises the formation at rest (v_d = 0)" if rest
                                else "Chapter 6 laws stabilise at rest: formation.reference must be type 'rest'"))
    out += delay_verdicts(scn)
    for k, v in enumerate(scn.vehicles):
        g = v.gains
        tag = f"vehicle {v.vid}"
        sat = cond.saturated_gain_sum(law.name, g.k_p, g.k_d, g.k_v, weight_sum[k])
        if chapter6:
            vd = cond.check_6_13(g.k_p, g.k_d, g.gravity_m_s2)
        else:
            vd = cond.check_assumption_4_1(scn.reference, sat, g.gravity_m_s2)
        vd.detail = f"{tag}: {vd.detail}"
        out.append(vd)
        t_b = cond.thrust_bound_n(g.mass_kg, g.gravity_m_s2, acc_sup, sat)
        vt = cond.check_thrust_bound(t_b, v.max_thrust_n)
        vt.detail = f"{tag}: {vt.detail}"
        out.append(vt)
        if law.name in ("thm4.2", "thm5.2"):
            vo = cond.check_observer_gains(g.l_p, g.l_v, g.k_q, g.k_beta, t_b / g.mass_kg,
                                           "(4.42)" if law.name == "thm4.2" else "(5.38)")
            vo.detail = f"{tag}: {vo.detail}"
            out.append(vo)
        if law.name in ("thm6.1", "thm6.2", "thm6.4"):
            vdl = cond.check_delay_condition(g.k_v, weight_sum[k], scn.delay_bound_s,
                                             "(6.29)" if law.name == "thm6.2" else "(6.14)")
            vdl.detail = f"{tag}: {vdl.detail}"
            out.append(vdl)
        vr = cond.check_loop_rate(g.k_q, g.k_omega, g.k_beta, np.diag(g.inertia_kg_m2), scn.control_rate_hz,
                                  scn.matched_damping)
        vr.detail = f"{tag}: {vr.detail}"
        out.append(vr)
        needed = {"k_q": g.k_q, "k_omega": g.k_omega}
        for gname, gv in needed.items():
            if gv <= 0:
                out.append(cond.Verdict("gain_positive", law.equations, False, f"{tag}: {gname} must be > 0"))
    return out


def failed(verdicts: list[cond.Verdict]) -> list[cond.Verdict]:
    return [v for v in verdicts if not v.passed]
