"""The tutorial's own law (examples/laws/pd_consensus.py, docs/laws.md) flies where the document's
laws fly: the scenario runner and the batch pass, compiled into the same dispatch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autopilot.scenario import load_scenario
from sim.runners import Runner
from sim.runners.batch import BatchRunner
from sim.runners.generate import generate

pytestmark = pytest.mark.usefixtures("law_registry_restored")
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "laws" / "pd_consensus.yaml"


def test_the_tutorial_law_converges_in_the_runner_as_its_lyapunov_function_says():
    res = Runner(load_scenario(str(EXAMPLE))).run(40.0)
    fe, s = res.formation_error_m, res.summary
    assert np.all(np.isfinite(res.x))
    assert fe[0] > 2.0 and fe[-1] < 0.05, (fe[0], fe[-1])
    assert s["final_velocity_error_m_s"] < 0.01
    assert s["min_extraction_margin_m_s2"] > 0
    # within what its declared condition bounds a priori
    assert s["thrust_within_bound"] is True and s["max_thrust_n"] <= s["thrust_bound_n"]
    # and the same run through the per-period loop (the delay lines' path)
    ref = Runner(load_scenario(str(EXAMPLE)), compiled=False).run(5.0)
    assert np.abs(ref.x - Runner(load_scenario(str(EXAMPLE))).run(5.0).x).max() < 1e-7


def test_the_tutorial_law_flies_1000_vehicles_in_the_batch_pass():
    scn = generate(load_scenario(str(EXAMPLE)), 1000, "ring", "circle")
    # its V(0) bound grows with the formation's energy: at 1000 vehicles it no longer proves the
    # extraction condition, and the run is unchecked (docs/laws.md)
    assert any(not v.passed for v in scn.verdicts)
    res = BatchRunner(scn, check=False).run(20.0)
    s = res.summary
    assert s["final_formation_error_m"] < 0.01 * s["initial_formation_error_m"], s
    assert s["min_extraction_margin_m_s2"] > 0
