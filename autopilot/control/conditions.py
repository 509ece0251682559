"""Conditions a user can check before flying; each returns a :class:`Verdict` with its numbers.

* Assumption 4.1 (a)-(d): the extraction condition (4.8) holds for all time.
* (4.42) / (5.38): observer gains of Theorems 4.2 / 5.2. Both reduce, at the best sigma_1, sigma_2,
  to ``L_p > L_v`` and ``k_q k_beta > c^2 (1/(L_p - L_v) + L_p^2 / L_v^3)`` with c = T_b/m.
* (6.13): ``sqrt(3) sigma_b (k_p + k_d) < g``.
* (6.14) / (6.29): ``k_v - 1/2 sum_j k_ij (eps + tau^2/eps) > 0`` for some eps > 0; the best eps is
  tau, so the condition is ``k_v > tau sum_j k_ij`` (tau = the declared delay bound).
* graph connectivity; consistency of the offsets delta_ij (antisymmetry, zero sum around cycles).
* the a-priori thrust bound (4.14)/(5.26)/(6.7) against the vehicle's maximum thrust.
* the discrete attitude loop at a given control rate (see :func:`check_loop_rate`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from .reference import HarmonicReference
from .saturation import SIGMA_BOUND

SQRT3 = math.sqrt(3.0)


@dataclass
class Verdict:
    """Outcome of one check: ``passed`` and the numbers that decided it."""

    name: str
    equation: str
    passed: bool
    detail: str
    values: dict[str, float | str | list] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "name": self.name, "equation": self.equation, "passed": bool(self.passed),
            "detail": self.detail, "values": self.values,
        }


def check_assumption_4_1(
    ref: HarmonicReference, sat_sum: float, gravity: float, sigma_b: float = SIGMA_BOUND
) -> Verdict:
    """Assumption 4.1: at least one of the cases (a)-(d) holds (the derivatives of a harmonic v_d are
    bounded by construction)."""
    s = sigma_b * sat_sum
    inf_abs = ref.acc_inf_abs()
    sup3 = float(ref.acc_sup_abs()[2])
    dbar = ref.acc_sup_inf_norm()
    case_a = s < inf_abs[0]
    case_b = s < inf_abs[1]
    # (c): |a_d3| <= delta with delta > 0 and s <= g - delta; the best delta is max(sup3, 0+)
    case_c = s <= gravity - sup3 and (sup3 > 0 or s < gravity)
    case_d = dbar < gravity and SQRT3 * s <= gravity - dbar
    cases = {"a": case_a, "b": case_b, "c": case_c, "d": case_d}
    ok = [k for k, v in cases.items() if v]
    values = {
        "sigma_b_times_gain_sum": s, "sqrt3_sigma_b_times_gain_sum": SQRT3 * s, "gravity": gravity,
        "sup_abs_acc_d3": sup3, "sup_inf_norm_acc_d": dbar, "cases_met": ok,
    }
    if ok:
        return Verdict("assumption_4_1", "Assumption 4.1", True, f"case(s) {', '.join(ok)} hold", values)
    return Verdict(
        "assumption_4_1", "Assumption 4.1", False,
        f"no case holds: (c) needs sigma_b(k_p+k_d) = {s:.3f} <= g - sup|a_d3| = {gravity - sup3:.3f}; "
        f"(d) needs sqrt3 sigma_b(k_p+k_d) = {SQRT3 * s:.3f} <= g - sup|a_d|_inf = {gravity - dbar:.3f}",
        values,
    )


def thrust_bound_n(
    mass_kg: float, gravity: float, acc_sup: float, sat_sum: float, sigma_b: float = SIGMA_BOUND
) -> float:
    """T_b of (4.14)/(5.26)/(6.7): m (g + delta_d + sqrt(3) sigma_b S), newtons."""
    return mass_kg * (gravity + acc_sup + SQRT3 * sigma_b * sat_sum)


def check_thrust_bound(t_bound_n: float, max_thrust_n: float | None) -> Verdict:
    """The a-priori thrust bound against what the vehicle can produce (None: no limit declared)."""
    values = {"thrust_bound_n": t_bound_n, "max_thrust_n": max_thrust_n if max_thrust_n is not None else "none"}
    if max_thrust_n is None:
        return Verdict("thrust_bound", "(5.26)/(6.7)", True, f"T_b = {t_bound_n:.2f} N (no max thrust declared)",
                       values)
    ok = t_bound_n <= max_thrust_n
    rel = "<=" if ok else ">"
    return Verdict("thrust_bound", "(5.26)/(6.7)", ok,
                   f"T_b = {t_bound_n:.2f} N {rel} max thrust {max_thrust_n:.2f} N", values)


def check_6_13(k_p: float, k_d: float, gravity: float, sigma_b: float = SIGMA_BOUND) -> Verdict:
    """(6.13): sqrt(3) sigma_b (k_p + k_d) < g."""
    lhs = SQRT3 * sigma_b * (k_p + k_d)
    ok = lhs < gravity
    return Verdict(
        "extraction_6_13", "(6.13)", ok,
        f"sqrt3 sigma_b (k_p + k_d) = {lhs:.3f} {'<' if ok else '>='} g = {gravity:.3f}",
        {"lhs": lhs, "gravity": gravity},
    )


def check_delay_condition(k_v: float, weight_sum: float, tau_bound_s: float, equation: str = "(6.14)") -> Verdict:
    """(6.14)/(6.29) for one vehicle: k_z = k_v - 1/2 sum k_ij (eps + tau^2/eps) > 0 at eps = tau."""
    tau = float(tau_bound_s)
    eps = tau if tau > 0 else 1.0
    k_z = k_v - 0.5 * weight_sum * (eps + tau * tau / eps) if tau > 0 else k_v
    ok = k_z > 0
    max_tau = k_v / weight_sum if weight_sum > 0 else math.inf
    return Verdict(
        "delay_condition", equation, ok,
        f"k_z = k_v - tau sum k_ij = {k_v:.3f} - {tau:.3f}*{weight_sum:.3f} = {k_z:.3f} "
        f"({'> 0' if ok else '<= 0'}); largest admissible delay bound {max_tau:.3f} s",
        {"k_z": k_z, "epsilon": eps, "tau_bound_s": tau, "weight_sum": weight_sum, "max_tau_s": max_tau},
    )


def check_observer_gains(
    l_p: float, l_v: float, k_q: float, k_beta: float, c: float, equation: str
) -> Verdict:
    """(4.42) or (5.38) with c = T_b/m: exists sigma_1, sigma_2 > 0 satisfying the three inequalities."""
    values: dict = {"L_p": l_p, "L_v": l_v, "k_q_k_beta": k_q * k_beta, "c": c}
    if not (l_p > l_v and l_v > 0):
        return Verdict("observer_gains", equation, False, f"needs L_p > L_v > 0 (L_p={l_p}, L_v={l_v})", values)
    need = c * c * (1.0 / (l_p - l_v) + l_p * l_p / l_v**3)
    ok = k_q * k_beta > need
    values["required_k_q_k_beta"] = need
    if ok:
        # a witness: sigma's at 90 % of their suprema
        values["sigma_1"] = 0.9 * (l_p - l_v) / c
        values["sigma_2"] = 0.9 * l_v**3 / c
    return Verdict(
        "observer_gains", equation, ok,
        f"k_q k_beta = {k_q * k_beta:.1f} {'>' if ok else '<='} (T_b/m)^2 (1/(L_p-L_v) + L_p^2/L_v^3) = {need:.1f}",
        values,
    )


def check_connected(n: int, edges: list[tuple[int, int]]) -> Verdict:
    """The undirected communication graph on n vehicles is connected (Theorems 5.x, 6.x)."""
    if n <= 1:
        return Verdict("graph_connected", "Section 2.5", True, "one vehicle", {"components": 1})
    rows = [a for a, b in edges] + [b for a, b in edges]
    cols = [b for a, b in edges] + [a for a, b in edges]
    adj = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    ncomp, labels = connected_components(adj, directed=False)
    groups = [sorted(np.flatnonzero(labels == c).tolist()) for c in range(ncomp)]
    ok = ncomp == 1
    return Verdict(
        "graph_connected", "Section 2.5", ok,
        "connected" if ok else f"{ncomp} components: {groups}", {"components": int(ncomp), "groups": groups},
    )


def check_offsets(
    n: int, pair_offsets: dict[tuple[int, int], np.ndarray], tol_m: float = 1e-6
) -> tuple[Verdict, np.ndarray | None]:
    """delta_ij = -delta_ji and every cycle sums to zero; returns slot offsets delta_i if consistent.

    ``pair_offsets[(i, j)]`` is delta_ij (desired p_i - p_j). Slots are fixed by a BFS tree from
    vehicle 0 of each component; each remaining pair closes one cycle, checked to ``tol_m``.
    """
    for (i, j), d in pair_offsets.items():
        if (j, i) in pair_offsets and np.linalg.norm(d + pair_offsets[(j, i)]) > tol_m:
            return Verdict(
                "offsets_consistent", "(5.3)", False,
                f"delta_{i}{j} = {np.round(d, 6).tolist()} but delta_{j}{i} = "
                f"{np.round(pair_offsets[(j, i)], 6).tolist()}: delta_ij must equal -delta_ji",
                {"pair": [i, j]},
            ), None
    edges = sorted({(min(i, j), max(i, j)) for i, j in pair_offsets})

    def delta(i: int, j: int) -> np.ndarray:
        return pair_offsets[(i, j)] if (i, j) in pair_offsets else -pair_offsets[(j, i)]

    rows = [a for a, b in edges] + [b for a, b in edges]
    cols = [b for a, b in edges] + [a for a, b in edges]
    adj = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    slots = np.full((n, 3), np.nan)
    parent = np.full(n, -1)
    for root in range(n):
        if not np.isnan(slots[root, 0]):
            continue
        order, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
        slots[root] = 0.0
        for v in order[1:]:
            p = pred[v]
            parent[v] = p
            slots[v] = slots[p] + delta(v, p)  # p_v - p_p = delta_vp
    worst = 0.0
    for i, j in edges:
        mismatch = float(np.linalg.norm(delta(i, j) - (slots[i] - slots[j])))
        if mismatch > tol_m:
            # the cycle: tree path i -> lca -> j plus edge (j, i)
            def path(v: int) -> list[int]:
                out = [v]
                while parent[out[-1]] >= 0:
                    out.append(int(parent[out[-1]]))
                return out

            pi, pj = path(i), path(j)
            common = next(v for v in pi if v in pj)
            cycle = pi[: pi.index(common) + 1] + list(reversed(pj[: pj.index(common)]))
            return Verdict(
                "offsets_consistent", "(5.3)", False,
                f"offsets around the cycle {cycle + [cycle[0]]} sum to {mismatch:.4f} m, not 0 "
                f"(delta_{i}{j} = {np.round(delta(i, j), 4).tolist()})",
                {"cycle": cycle, "mismatch_m": mismatch},
            ), None
        worst = max(worst, mismatch)
    return Verdict("offsets_consistent", "(5.3)", True, "antisymmetric and zero around every cycle",
                   {"max_cycle_mismatch_m": worst}), slots


def matched_rate_gain(k_omega: float, inertia_diag: np.ndarray, dt_s: float) -> np.ndarray:
    """Per-axis damping gain whose zero-order-hold decay over dt equals the continuous one:
    ``J (1 - exp(-k dt / J)) / dt`` (GUIDE, "Discrete time"); tends to k_omega as dt -> 0."""
    j = np.asarray(inertia_diag, float)
    a = k_omega * dt_s / j
    return np.where(a < 1e-9, k_omega, j * (-np.expm1(-a)) / dt_s)


@functools.lru_cache(maxsize=4096)  # pure, of floats: a formation's vehicles share their airframe
def attitude_loop_radius(
    k_q: float, k_omega_axis: float, k_beta: float, inertia_axis: float, dt_s: float, gain_scale: float = 1.0
) -> float:
    """Spectral radius of one axis of the linearised attitude loop under a zero-order hold.

    Plant: J w' = Gamma, q' = w/2 (w = omega~, q = q~ near the equilibrium). The law (5.13) with
    beta = -k_beta q gives Gamma = -(k_Omega + J k_beta/2) w - (k_q + k_Omega k_beta) q (the
    compensating beta adds only translational terms). The loop gain is scaled by ``gain_scale`` to
    test a margin.
    """
    a = np.array([[0.0, 0.0], [0.5, 0.0]])
    b = np.array([[1.0 / inertia_axis], [0.0]])
    # exact ZOH discretisation via the block-matrix exponential
    m = np.zeros((3, 3))
    m[:2, :2] = a * dt_s
    m[:2, 2:] = b * dt_s
    e = scipy.linalg.expm(m)
    ad, bd = e[:2, :2], e[:2, 2:]
    k = gain_scale * np.array([[k_omega_axis + inertia_axis * k_beta / 2.0, k_q + k_omega_axis * k_beta]])
    return float(max(abs(np.linalg.eigvals(ad - bd @ k))))


GAIN_MARGIN = 1.5  # the discrete attitude loop must stay stable with the loop gain x 1.5


def check_loop_rate(
    k_q: float, k_omega: float, k_beta: float, inertia_diag: np.ndarray, rate_hz: float, matched: bool
) -> Verdict:
    """Is the discrete attitude loop stable, with a gain margin of :data:`GAIN_MARGIN`, at rate_hz?

    ``matched`` selects the matched damping gain (:func:`matched_rate_gain`) instead of the plain
    zero-order hold of k_Omega.
    """
    dt = 1.0 / rate_hz
    j = np.asarray(inertia_diag, float)
    k_axis = matched_rate_gain(k_omega, j, dt) if matched else np.full(3, k_omega)
    radii = [attitude_loop_radius(k_q, float(k_axis[i]), k_beta, float(j[i]), dt) for i in range(3)]
    radii_m = [attitude_loop_radius(k_q, float(k_axis[i]), k_beta, float(j[i]), dt, GAIN_MARGIN) for i in range(3)]
    worst = int(np.argmax(radii_m))
    ok = max(radii_m) < 1.0
    axis = "xyz"[worst]
    product = k_omega * dt / j[worst]
    detail = (
        f"{'matched' if matched else 'zero-order-hold'} damping at {rate_hz:g} Hz: spectral radius "
        f"{max(radii):.4f} (x{GAIN_MARGIN} gain: {max(radii_m):.4f}) on the {axis} axis, "
        f"k_Omega dt / J_{axis} = {product:.3f}"
    )
    if not ok:
        detail += (
            f"; unstable or without margin (a plain ZOH needs k_Omega dt/J < 2); "
            f"raise the rate above {GAIN_MARGIN * (k_omega + j[worst] * k_beta / 2) / j[worst] / 2:.0f} Hz"
            f" or use matched damping"
        )
    return Verdict(
        "loop_rate", "GUIDE: discrete time", ok, detail,
        {"rate_hz": rate_hz, "spectral_radius": max(radii), "spectral_radius_with_margin": max(radii_m),
         "k_omega_axis": k_axis.tolist(), "matched": matched},
    )


# ------------------------------------------------------------------------------------ Chapter 3
def check_tree(n: int, edges: list[tuple[int, int]], law: str) -> Verdict:
    """The communication graph is a tree (connected, n - 1 edges): what Corollary 3.1 and
    Theorems 3.2, 3.4, 3.5 need (Lemma 2.5). Their alternative, eta_i of one sign after some t_0,
    is a property of the run, not of the file, so a graph with a cycle is refused before flight."""
    conn = check_connected(n, edges)
    m = len({(min(a, b), max(a, b)) for a, b in edges})
    ok = conn.passed and m == n - 1
    if ok:
        detail = f"a tree ({m} links on {n} vehicles)"
    elif not conn.passed:
        detail = f"not connected: {conn.detail}"
    else:
        detail = (f"{m} links on {n} vehicles: the graph has {m - n + 1} independent cycle(s); {law} covers a tree "
                  "only (the document's alternative, every eta_i of one sign after some t0, cannot be checked "
                  "before flight): remove links until n - 1 remain")
    return Verdict("graph_tree", "Lemma 2.5", ok, detail, {"links": m, "vehicles": n})


def check_gain_2_31(k_p: float, weight_sum: float) -> Verdict:
    """(2.31) of Lemma 2.4: k_i^p > 2 sum_j k^p_ij (the tracking gain dominates the coupling)."""
    ok = k_p > 2.0 * weight_sum
    return Verdict("gain_2_31", "(2.31)", ok,
                   f"k_p = {k_p:g} {'>' if ok else '<='} 2 sum_j k^p_ij = {2.0 * weight_sum:g}",
                   {"k_p": k_p, "twice_weight_sum": 2.0 * weight_sum})


def check_torque_bound(law: str, eq: str, bound_nm: float | None, max_torque_nm: float | None) -> Verdict:
    """Law ``law``'s a-priori torque bound (equation ``eq``; None: it has none) against the
    actuators' limit (None: no limit declared)."""
    values = {"torque_bound_nm": bound_nm if bound_nm is not None else "none",
              "max_torque_nm": max_torque_nm if max_torque_nm is not None else "none"}
    if bound_nm is None:
        return Verdict("torque_bound", "Section 3.5", True,
                       f"{law} has no a-priori torque bound (its torque grows with beta_i and needs J exactly); "
                       "the plant limits |Gamma| to max_torque_nm and the run reports the peak", values)
    if max_torque_nm is None:
        return Verdict("torque_bound", eq, True, f"|Gamma| <= {bound_nm:.1f} N m (no max_torque_nm declared)", values)
    ok = bound_nm <= max_torque_nm
    return Verdict("torque_bound", eq, ok, f"|Gamma| <= {bound_nm:.1f} N m {'<=' if ok else '>'} max_torque_nm "
                   f"{max_torque_nm:.1f}", values)
