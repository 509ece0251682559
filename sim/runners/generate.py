"""Formations of any size from a base scenario (its law, gains, reference, latency and the pattern
of its initial errors): ring, grid, tree or random geometric graphs on slots on a grid or a
circle (:func:`generate`), and the batch pass's scenario files with their ``generate:`` mapping
(:func:`load_batch`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from autopilot.scenario import Scenario
from autopilot.scenario.checks import check_scenario
from autopilot.scenario.model import Link, moved

GRAPHS = ("ring", "grid", "rgg", "tree")
SLOTS = ("circle", "grid")


def _slots(n: int, layout: str, spacing_m: float) -> np.ndarray:
    """(n, 3) slots NED m, centred on the origin, neighbours about ``spacing_m`` apart."""
    if layout == "circle":
        radius = max(spacing_m, n * spacing_m / (2 * math.pi))
        a = 2 * math.pi * np.arange(n) / n
        return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], axis=1)
    cols = math.ceil(math.sqrt(n))
    k = np.arange(n)
    s = np.stack([(k // cols) * spacing_m, (k % cols) * spacing_m, np.zeros(n)], axis=1)
    return s - s.mean(axis=0)


def _edges(n: int, graph: str, slots: np.ndarray, spacing_m: float, radius_m: float | None) -> list[tuple[int, int]]:
    if graph == "tree":  # the binary heap: vehicle i's parent is (i - 1) // 2 (n - 1 links, degree <= 3)
        return [((i - 1) // 2, i) for i in range(1, n)]
    if graph == "ring":
        return [(i, (i + 1) % n) for i in range(n)] if n > 2 else [(0, 1)][: n - 1]
    if graph == "grid":  # the index lattice, row-major with ceil(sqrt n) columns
        cols = math.ceil(math.sqrt(n))
        out = []
        for i in range(n):
            if (i % cols) + 1 < cols and i + 1 < n:
                out.append((i, i + 1))
            if i + cols < n:
                out.append((i, i + cols))
        return out
    from scipy.spatial import cKDTree

    r = radius_m if radius_m is not None else 1.6 * spacing_m
    pairs = cKDTree(slots[:, :2]).query_pairs(r, output_type="ndarray")
    return [(int(a), int(b)) for a, b in pairs]


def generate(base: Scenario, n: int, graph: str = "ring", slots: str = "circle", spacing_m: float = 3.0,
             radius_m: float | None = None, duration_s: float | None = None) -> Scenario:
    """A formation of ``n`` vehicles flying ``base``'s law, gains, reference and latency.

    Vehicle i (index) copies base vehicle i mod n_base: its gains and body, its initial state
    moved with its slot (the same initial error about the slot), its auxiliary states likewise;
    every link copies the weight of the base's first link and, per direction, the latency of a
    base link into base vehicle (receiver mod n_base). ``graph``: "ring", "grid" (the index
    lattice), "rgg" (slots closer than ``radius_m``, default 1.6 x spacing) or "tree" (the binary
    heap: what Theorems 3.2, 3.4, 3.5 need); ``slots``: "circle" or "grid", ``spacing_m`` apart.
    A rigid-body base (Chapter 3) has no slots: vehicle i takes base vehicle i mod n_base's initial
    attitude, rates and auxiliary states as they are, and the links its second weight k^d_ij too.
    Ids run 1..n (the batch runner is not bound to MAVLink's 250). Every condition of the theorem
    is checked again (:func:`autopilot.scenario.checks`)."""
    if graph not in GRAPHS or slots not in SLOTS:
        raise ValueError(f"graph: one of {GRAPHS}; slots: one of {SLOTS}")
    if n < 2 or not base.law.formation:
        raise ValueError("a formation needs n >= 2 and a formation law (Chapters 5-6)")
    if not base.links:
        raise ValueError(f"{base.name} has no links to copy")
    pos = _slots(n, slots, spacing_m)
    nb = base.n
    incoming = {}
    for lk in base.links:  # a latency into each base vehicle
        incoming.setdefault(lk.i, lk.emu_ij)
        incoming.setdefault(lk.j, lk.emu_ji)
    default_emu = base.links[0].emu_ij
    vehicles = []
    for i in range(n):
        b = base.vehicles[i % nb]
        if base.rigid_body:
            vehicles.append(dataclasses.replace(b, vid=i + 1))
        else:
            vehicles.append(dataclasses.replace(moved(b, base.law, pos[i] - b.slot_ned_m), vid=i + 1,
                                                slot_ned_m=pos[i].copy()))
    w, w_d = base.links[0].weight, base.links[0].weight_d
    links = [Link(i, j, w, incoming.get(i % nb, default_emu), incoming.get(j % nb, default_emu), w_d)
             for i, j in _edges(n, graph, pos, spacing_m, radius_m)]
    scn = dataclasses.replace(
        base, name=f"{base.name}-{graph}{n}", vehicles=vehicles, links=links,
        description=f"{n} vehicles, {graph} graph on {slots} slots {spacing_m:g} m apart, from {base.name}",
        duration_s=base.duration_s if duration_s is None else duration_s, verdicts=[])
    scn.verdicts = check_scenario(scn)
    return scn


def load_batch(name_or_file: str, latency: str | None = None, apply_generate: bool = True) -> Scenario:
    """A scenario for the batch runner: a built-in name or a YAML file, which may add a top-level
    ``generate: {n, graph, slots, spacing_m, radius_m}`` mapping (the formation of :func:`generate`
    built from the rest of the file; ``apply_generate=False`` leaves it out)."""
    from autopilot.scenario import ScenarioError
    from autopilot.scenario.files import parse_scenario, parse_yaml, read_text, resolve
    from autopilot.scenario.latency import parse_latency_spec, with_latency

    path = resolve(name_or_file)
    data = parse_yaml(read_text(str(path)), str(path))
    gen = data.pop("generate", None) if isinstance(data, dict) else None
    if latency is not None:
        data = with_latency(data, parse_latency_spec(latency))
    base = parse_scenario(data, source=str(path))
    if gen is None or not apply_generate:
        return base
    if not isinstance(gen, dict):
        raise ScenarioError("generate", "must be a mapping: n, graph, slots, spacing_m, radius_m")
    unknown = set(gen) - {"n", "graph", "slots", "spacing_m", "radius_m"}
    if unknown:
        raise ScenarioError("generate", f"unknown key(s) {sorted(unknown)}: n, graph, slots, spacing_m, radius_m")
    n = gen.get("n")
    if not isinstance(n, int) or isinstance(n, bool) or not 2 <= n <= 100_000:
        raise ScenarioError("generate.n", f"an integer 2..100000, got {n!r}")
    for key, ok in (("graph", GRAPHS), ("slots", SLOTS)):
        if key in gen and gen[key] not in ok:
            raise ScenarioError(f"generate.{key}", f"one of {', '.join(ok)}, got {gen[key]!r}")
    for key in ("spacing_m", "radius_m"):
        v = gen.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0):
            raise ScenarioError(f"generate.{key}", f"a length > 0 m, got {v!r}")
    return generate(base, n, gen.get("graph", "ring"), gen.get("slots", "circle"), float(gen.get("spacing_m", 3.0)),
                    None if gen.get("radius_m") is None else float(gen["radius_m"]))
