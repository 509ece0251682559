"""The formation laws are invariant under a translation of the whole formation (positions, the
states given as "pos", and the law's position states ``LawSpec.position_states``): the vehicles fly
the same trajectories, moved. This is what lets ``--start air`` fly the document's flights above the
vehicles' homes, and it checks each law's declaration of its position states both ways."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.types import AUX_NAMES
from autopilot.scenario import (
    AIR_START_MIN_ALT_M,
    air_start_offset,
    builtin_path,
    load_scenario,
    parse_text,
    read_text,
    translated,
)
from sim.runners import Runner

FORMATIONS = ["thesis-5.1", "thesis-5.2", "thesis-5.3", "thesis-6.1", "thesis-6.2", "thesis-6.3", "thesis-6.4"]
SHIFT = np.array([3.0, -2.0, -7.0])


def _classic():
    text = read_text(str(builtin_path("thesis-5.1"))).replace("law: thm5.1", "law: classic")
    return parse_text(text, "classic")


def _positions(scn, duration_s: float = 3.0) -> np.ndarray:
    # the classic law (5.23)-(5.24) is flown with Theorem 5.1's gains, which its conditions refuse:
    # the property holds for any gains
    return Runner(scn, check=scn.law.name != "classic").run(duration_s).x[:, :, 0:3]


@pytest.mark.parametrize("name", [*FORMATIONS, "classic"])
def test_a_translated_formation_flies_the_same_trajectories_moved(name):
    scn = _classic() if name == "classic" else load_scenario(name)
    p = _positions(scn)
    moved = _positions(translated(scn, SHIFT))
    assert np.max(np.abs(moved - SHIFT - p)) < 1e-9
    if scn.law.position_states:
        # the declaration matters: moving the vehicles without the law's position states changes the flight
        rows = {AUX_NAMES.index(n) for n in scn.law.position_states}
        wrong = translated(scn, SHIFT)
        for v in wrong.vehicles:
            for r in rows | set(v.aux_pos_rows):
                v.aux0[r] -= SHIFT
        assert np.max(np.abs(_positions(wrong) - SHIFT - p)) > 0.1


def test_the_air_start_lift_keeps_the_whole_document_flight_above_its_homes():
    for name, lift in (("thesis-5.1", 2 + 40 + AIR_START_MIN_ALT_M), ("thesis-6.1", 2 + AIR_START_MIN_ALT_M)):
        scn = load_scenario(name)
        off = air_start_offset(scn)
        assert off[0] == off[1] == 0.0 and -off[2] == pytest.approx(lift)
    scn = load_scenario("thesis-5.1")
    d = Runner(translated(scn, air_start_offset(scn))).run().x[:, :, 2]
    assert d.max() < -AIR_START_MIN_ALT_M + 0.5  # the document's 40 s, all above the ground's D = 0
    # a flight that is high enough already is not moved
    high = translated(scn, [0.0, 0.0, -100.0])
    np.testing.assert_array_equal(air_start_offset(high), [0.0, 0.0, 0.0])
