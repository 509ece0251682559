"""The document's theorems' conditions as the laws declare them (``LawDecl.conditions``).

Each object here is a condition of a scenario -- ``condition(scn) -> [Verdict]`` -- configured with
what one theorem needs, so that a declaration says it once, beside the law:

- :class:`Translational` (Chapters 4-6): Assumption 4.1 (a)-(d), or (6.13) and a rest reference
  for Chapter 6; the a-priori thrust bound (4.14)/(5.26)/(6.7) with the law's saturated gain sum;
  the observer conditions (4.42)/(5.38); the delay condition (6.14)/(6.29) against the declared
  bound; the discrete attitude loop; positive attitude gains.
- :class:`RigidBody` (Chapter 3): a tree graph (Lemma 2.5), no attitude reference where the law
  has none, k^d_ij on every link, the set I of Theorem 3.5, (2.31), Corollary 3.1's k_p = 0,
  positive gains, the a-priori torque bound (3.27)/(3.37) against the actuators.

The checker (:func:`autopilot.scenario.checks.check_scenario`) adds what every law gets: a connected
graph, the links' delays against the declared ``delays``, gains within their declared ranges.
The scenario is read by its attributes only (``links``, ``vehicles``, ``reference``...): nothing
here imports the scenario's module. Pure: no I/O, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import conditions as cond


def _weight_sums(scn) -> tuple[np.ndarray, np.ndarray]:
    """(sum_j k_ij, sum_j k^d_ij) for each vehicle (N,)."""
    wp = np.zeros(scn.n)
    wd = np.zeros(scn.n)
    for lk in scn.links:
        wp[lk.i] += lk.weight
        wp[lk.j] += lk.weight
        wd[lk.i] += lk.weight_d
        wd[lk.j] += lk.weight_d
    return wp, wd


def _tagged(v: cond.Verdict, tag: str) -> cond.Verdict:
    v.detail = f"{tag}: {v.detail}"
    return v


@dataclass(frozen=True)
class Translational:
    """The conditions of a Chapter 4-6 theorem (module docstring).

    ``gain_sum``: the coefficient S of |F - a_d| <= sqrt(3) sigma_b S: "k_p+k_d" (the theorems'
    theta dynamics) or "k_v+weights" (the classical law (5.25)). ``chapter6``: (6.13) and a rest
    reference instead of Assumption 4.1. ``observer``: the equation of the observer condition
    ((4.42), (5.38)) or None. ``delay``: the equation of the delay condition ((6.14), (6.29)) or
    None."""

    gain_sum: str = "k_p+k_d"
    chapter6: bool = False
    observer: str | None = None
    delay: str | None = None

    def saturated_gain_sum(self, gains, weight_sum: float) -> float:
        if self.gain_sum == "k_v+weights":
            return gains.k_v + weight_sum
        return gains.k_p + gains.k_d

    def __call__(self, scn) -> list[cond.Verdict]:
        law = scn.law
        out: list[cond.Verdict] = []
        weight_sum, _ = _weight_sums(scn)
        acc_sup = scn.reference.acc_sup_norm()
        if self.chapter6:
            rest = acc_sup == 0 and not np.any(scn.reference.c) and not np.any(scn.reference.amp)
            out.append(cond.Verdict("reference_rest", "(6.1)", rest,
                                    "Chapter 6 stabilises the formation at rest (v_d = 0)" if rest
                                    else "Chapter 6 laws stabilise at rest: formation.reference must be type 'rest'"))
        for k, v in enumerate(scn.vehicles):
            g = v.gains
            tag = f"vehicle {v.vid}"
            sat = self.saturated_gain_sum(g, weight_sum[k])
            if self.chapter6:
                out.append(_tagged(cond.check_6_13(g.k_p, g.k_d, g.gravity_m_s2), tag))
            else:
                out.append(_tagged(cond.check_assumption_4_1(scn.reference, sat, g.gravity_m_s2), tag))
            t_b = cond.thrust_bound_n(g.mass_kg, g.gravity_m_s2, acc_sup, sat)
            out.append(_tagged(cond.check_thrust_bound(t_b, v.max_thrust_n), tag))
            if self.observer is not None:
                out.append(_tagged(cond.check_observer_gains(g.l_p, g.l_v, g.k_q, g.k_beta, t_b / g.mass_kg,
                                                             self.observer), tag))
            if self.delay is not None:
                out.append(_tagged(cond.check_delay_condition(g.k_v, weight_sum[k], scn.delay_bound_s, self.delay),
                                   tag))
            out.append(_tagged(cond.check_loop_rate(g.k_q, g.k_omega, g.k_beta, np.diag(g.inertia_kg_m2),
                                                    scn.control_rate_hz, scn.matched_damping), tag))
            for gname in ("k_q", "k_omega"):
                if getattr(g, gname) <= 0:
                    out.append(cond.Verdict("gain_positive", law.equations, False, f"{tag}: {gname} must be > 0"))
        return out


@dataclass(frozen=True)
class RigidBody:
    """The conditions of a Chapter 3 theorem (module docstring).

    ``tree``: the graph must be a tree (a law without ``attitude_reference`` in its declaration
    refuses a non-rest reference); ``weight_d``: k^d_ij > 0 on every link; ``positive``: the gains
    that must be > 0; ``gain_2_31``: (2.31) on every vehicle; ``k_p_zero``: Corollary 3.1's
    k_p = 0; ``set_i``: Theorem 3.5's set I (k_v > 0 somewhere, lam_bar > 0 there); ``torque``:
    the a-priori torque bound's equation, "(3.27)", "(3.37)", or None (none before the run)."""

    tree: bool = False
    weight_d: bool = False
    positive: tuple[str, ...] = ()
    gain_2_31: bool = False
    k_p_zero: bool = False
    set_i: bool = False
    torque: str | None = None

    def torque_bound_nm(self, inertia_norm: float, rate_sup: float, rate_dot_sup: float, k_p: float, k_d: float,
                        weight_p_sum: float, weight_d_sum: float) -> float | None:
        """(3.27): |J|(varrho + rho^2) + k_p + k_d + sum_j (k^p_ij + 2 k^d_ij); (3.37):
        sum_j (k^p_ij + 3 k^d_ij); None for a law bounded only through the run (N m)."""
        if self.torque == "(3.27)":
            return inertia_norm * (rate_dot_sup + rate_sup**2) + k_p + k_d + weight_p_sum + 2.0 * weight_d_sum
        if self.torque == "(3.37)":
            return weight_p_sum + 3.0 * weight_d_sum
        return None

    def __call__(self, scn) -> list[cond.Verdict]:
        law = scn.law
        n = scn.n
        out: list[cond.Verdict] = []
        if self.tree:
            out.append(cond.check_tree(n, [(lk.i, lk.j) for lk in scn.links], law.name))
        ref = scn.attitude_reference
        if not law.attitude_reference and ref is not None and not ref.is_rest:
            out.append(cond.Verdict("reference_none", law.equations, False,
                                    f"{law.name} synchronises without a reference: remove formation.reference"))
        if self.weight_d:
            thin = [f"{scn.vehicles[lk.i].vid}-{scn.vehicles[lk.j].vid}" for lk in scn.links if lk.weight_d <= 0]
            if thin:
                out.append(cond.Verdict("weight_d_positive", law.equations, False,
                                        f"{law.name} needs k^d_ij > 0 (links' weight_d) on every link; missing on "
                                        f"{', '.join(thin)}"))
        wp, wd = _weight_sums(scn)
        rho = ref.rate_sup_rad_s() if ref is not None else 0.0
        varrho = ref.rate_dot_sup_rad_s2() if ref is not None else 0.0
        if self.set_i:
            in_set = [v.vid for v in scn.vehicles if v.sync_gains.k_v > 0]
            out.append(cond.Verdict("set_I", "(3.53)", bool(in_set),
                                    f"the set I (k_v > 0) is {in_set}" if in_set else
                                    "Theorem 3.5 needs k_v > 0 on at least one vehicle (the set I is empty)",
                                    {"set_I": in_set}))
        for k, v in enumerate(scn.vehicles):
            g = v.sync_gains
            tag = f"vehicle {v.vid}"
            if self.gain_2_31:
                out.append(_tagged(cond.check_gain_2_31(g.k_p, wp[k]), tag))
            if self.k_p_zero and g.k_p != 0:
                out.append(cond.Verdict("corollary_k_p_zero", "Corollary 3.1", False,
                                        f"{tag}: Corollary 3.1 sets k_p = 0 (got {g.k_p:g}); with k_p > 0 use thm3.1"))
            needed = self.positive + (("lam_bar",) if self.set_i and g.k_v > 0 else ())
            for gname in needed:
                if getattr(g, gname) <= 0:
                    out.append(cond.Verdict("gain_positive", law.equations, False, f"{tag}: {gname} must be > 0"))
            j_norm = float(np.linalg.eigvalsh(np.asarray(g.inertia_kg_m2, float)).max())
            bound = self.torque_bound_nm(j_norm, rho, varrho, g.k_p, g.k_d, wp[k], wd[k])
            out.append(_tagged(cond.check_torque_bound(law.name, self.torque or "(3.27)", bound, v.max_torque_nm),
                               tag))
        return out
