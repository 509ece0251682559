"""The tutorial's own law (examples/laws/pd_consensus.py) as four vehicle processes over Zenoh: every
vehicle loads the law's file from the scenario, its id travels in the bus packets, and the swarm
flies what the single-process runner flies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from autopilot.scenario import load_scenario
from sim.runners import Runner
from tests.sitl.harness import fly_lockstep
from tests.sitl.logs import formation_error, track

pytestmark = pytest.mark.usefixtures("law_registry_restored")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "laws" / "pd_consensus.yaml"


def test_the_tutorial_law_flies_as_four_processes_over_zenoh_as_in_the_runner(tmp_path):
    state = tmp_path / "swarm"
    scn, sim_done, _wall = fly_lockstep(state, str(EXAMPLE), 12.0, 0.02)
    assert scn.law.name == "pd-consensus" and sim_done == pytest.approx(12.0)
    tracks = {v.vid: track(state, v.vid) for v in scn.vehicles}
    slots = {v.vid: v.slot_ned_m for v in scn.vehicles}
    pairs = [(a, b) for a in slots for b in slots if a < b]
    ref = Runner(load_scenario(str(EXAMPLE))).run(12.0)
    for tc in (5.0, 10.0):
        k = int(np.argmin(np.abs(ref.t - tc)))
        bus = formation_error(tracks, slots, pairs, tc)
        assert abs(bus - ref.formation_error_m[k]) < 0.02 * ref.formation_error_m[k] + 1e-3, (tc, bus,
                                                                                            ref.formation_error_m[k])
    assert formation_error(tracks, slots, pairs, 11.9) < 0.5 * formation_error(tracks, slots, pairs, 1.0)
    for v in scn.vehicles:
        stats = json.loads((state / f"vehicle-{v.vid}" / "loop_stats.json").read_text())
        assert stats["bus"]["rx_bad"] == 0 and stats["bus"]["rx_foreign"] == 0
        assert all(nb["received"] > 0 for nb in stats["bus"]["neighbours"].values())
