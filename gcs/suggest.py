"""The nearest gains that pass: for a formation whose gains fail a condition, search (in log space,
relative change) for the closest gain set under which every condition of the theorem holds.

A greedy pattern search: from the file's gains, repeatedly take the step (x0.5, x0.8, x1.25, x2
of one gain, or of a group the conditions couple) that most reduces the number of failing
conditions, never revisiting a point; once all pass, pull every gain back
toward its original value by bisection while they still pass. Each trial is the real check
(``sim.scenario.parse_scenario``), so what is suggested is what `gcs formation check` accepts.
"""

from __future__ import annotations

import copy
import math

from autopilot.control.types import GAIN_NAMES

GAINS = GAIN_NAMES  # every gain symbol a law may declare
# gains that conditions couple (Assumption 4.1 / (6.13): k_p + k_d; the attitude loop; the observer)
GROUPS = (("k_p", "k_d"), ("k_q", "k_omega", "k_beta"), ("k_q", "k_beta"), ("l_p", "l_v"))
FACTORS = (0.5, 0.8, 1.25, 2.0)


def _failures(data: dict, gains: dict[str, float], source: str = "") -> int | None:
    from autopilot.scenario import ScenarioError, parse_scenario

    d = copy.deepcopy(data)
    d["formation"]["gains"] = dict(gains)
    try:
        scn = parse_scenario(d, source=source)  # a law file is relative to the scenario's
    except (ScenarioError, ValueError):
        return None
    return sum(1 for v in scn.verdicts if not v.passed)


def _distance(g: dict[str, float], g0: dict[str, float]) -> float:
    return math.sqrt(sum(math.log(g[k] / g0[k]) ** 2 for k in g if g0.get(k, 0) > 0 and g[k] > 0))


def suggest_gains(data: dict, max_steps: int = 40, source: str = "") -> dict[str, float] | None:
    """Gains near ``data['formation']['gains']`` that pass every condition, or None if the failures
    are not about gains (graph, offsets, law) or none was found. ``source``: the file ``data`` was
    read from (a law file it names is relative to it)."""
    g0 = {k: float(v) for k, v in (data.get("formation", {}).get("gains") or {}).items()}
    free = [k for k in GAINS if g0.get(k, 0) > 0]
    n0 = _failures(data, g0, source)
    if n0 is None or n0 == 0 or not free:
        return None
    g = dict(g0)
    n = n0
    seen = {tuple(round(math.log(g[k]), 6) for k in free)}
    for _ in range(max_steps):
        best = None
        moves = [(k,) for k in free] + [grp for grp in GROUPS if all(k in free for k in grp)]
        for grp in moves:
            for f in FACTORS:
                cand = dict(g)
                for k in grp:
                    cand[k] = g[k] * f
                key_seen = tuple(round(math.log(cand[q]), 6) for q in free)
                if key_seen in seen:  # never back to where the search has been
                    continue
                nf = _failures(data, cand, source)
                if nf is None:
                    continue
                key = (nf, _distance(cand, g0))
                if best is None or key < best[0]:
                    best = (key, cand, key_seen)
        if best is None or best[0][0] > n + 1:
            return None
        g, n = best[1], best[0][0]
        seen.add(best[2])
        if n == 0:
            break
    if n != 0:
        return None
    # back toward the file's values, one gain at a time, while everything still passes
    for k in free:
        lo, hi = g0[k], g[k]
        for _ in range(12):
            mid = math.sqrt(lo * hi)
            cand = dict(g)
            cand[k] = mid
            if _failures(data, cand, source) == 0:
                g, hi = cand, mid
            else:
                lo = mid
    return {k: float(f"{v:.4g}") for k, v in g.items()} if _failures(data, {k: float(f"{v:.4g}") for k, v in
                                                                          g.items()}, source) == 0 else g
