"""The batch runner flies the document's scenarios as the per-vehicle runner does (same law code,
same delay semantics), generated formations of many vehicles converge, and its link emulation
loses what it is told to."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.jit import max_threads
from autopilot.scenario import load_scenario
from sim.runners import Runner
from sim.runners.batch import BatchRunner
from sim.runners.generate import generate

# the two runners do the same arithmetic; the delay lines' interpolation weights are computed a
# little differently (ring indices vs bisect), which moves a trajectory by rounding only
TOL_M = 1e-7


@pytest.mark.parametrize("name", ["thesis-5.1", "thesis-5.2", "thesis-5.3", "thesis-6.1", "thesis-6.2",
                                  "thesis-6.3", "thesis-6.4"])
def test_batch_matches_the_per_vehicle_runner(name):
    scn = load_scenario(name)
    seconds = 6.0
    ref = Runner(scn, compiled=False).run(seconds)  # the per-period loop with its DelayLine objects
    res = BatchRunner(load_scenario(name), log_vehicles=list(range(scn.n))).run(seconds)
    assert res.t.shape == ref.t.shape and np.allclose(res.t, ref.t)
    diff = np.abs(res.x_selected - ref.x).max()
    assert diff < TOL_M, f"{name}: batch and runner differ by {diff:.3e} (state units)"
    # the statistics: over links here, over all pairs there (<=); the velocity error is the same
    assert np.all(res.formation_error_m <= ref.formation_error_m + 1e-9)
    np.testing.assert_allclose(res.velocity_error_m_s, ref.velocity_error_m_s, atol=1e-7)
    assert res.summary["max_thrust_n"] == pytest.approx(ref.summary["max_thrust_n"], rel=1e-9)
    # and the runner's own run(), which flies through the batch pass
    fast = Runner(load_scenario(name)).run(seconds)
    assert fast.x.shape == ref.x.shape and np.abs(fast.x - ref.x).max() < TOL_M
    np.testing.assert_allclose(fast.applied[1:], ref.applied[1:], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fast.formation_error_m, ref.formation_error_m, atol=1e-7)
    assert fast.summary["min_extraction_margin_m_s2"] == pytest.approx(ref.summary["min_extraction_margin_m_s2"])


@pytest.mark.parametrize("graph,slots", [("ring", "circle"), ("grid", "grid"), ("rgg", "grid")])
def test_generated_formations_converge(graph, slots):
    base = load_scenario("thesis-5.1")
    scn = generate(base, 64, graph, slots, spacing_m=3.0)
    assert scn.n == 64 and not scn.refused
    res = BatchRunner(scn, trajectory_every_s=5.0).run(20.0)
    s = res.summary
    assert np.all(np.isfinite(res.traj)) and res.traj.shape == (5, 64, 13)
    assert s["final_formation_error_m"] < 0.1 * s["initial_formation_error_m"], s
    assert s["thrust_within_bound"] and s["min_extraction_margin_m_s2"] > 0


def test_delayed_lossy_formation_loses_what_it_is_told_and_converges():
    base = load_scenario("thesis-6.1", latency="0.1,loss=0.2")
    scn = generate(base, 32, "ring", "circle")
    res = BatchRunner(scn).run(20.0)
    s = res.summary
    assert abs(s["link_loss_fraction"] - 0.2) < 0.01, s
    assert s["final_formation_error_m"] < 0.2 * s["initial_formation_error_m"], s


def test_refusals_name_the_reason():
    base = load_scenario("thesis-5.1")
    with pytest.raises(ValueError, match="graph"):
        generate(base, 10, "star")
    with pytest.raises(ValueError, match="formation"):
        generate(load_scenario("thesis-4.1"), 10)
    with pytest.raises(ValueError, match="log_vehicles"):
        BatchRunner(base, log_vehicles=[7])


def test_a_file_generates_its_formation(tmp_path):
    import yaml

    from autopilot.scenario.files import read_text
    from sim.cli import main
    from sim.runners.generate import load_batch

    data = yaml.safe_load(read_text("thesis-6.2"))
    data["generate"] = {"n": 40, "graph": "rgg", "slots": "grid", "spacing_m": 3, "radius_m": 4.5}
    f = tmp_path / "big.yaml"
    f.write_text(yaml.safe_dump(data))
    scn = load_batch(str(f))
    assert scn.n == 40 and scn.law.name == "thm6.2" and not scn.refused
    assert all(lk.emu_ij.delay.kind == "abs_sine" for lk in scn.links)  # the file's delays on every link
    assert main(["batch", str(f), "--duration", "2", "--quiet", "--no-plots", "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "summary.json").is_file()
    data["generate"] = {"n": 1}
    f.write_text(yaml.safe_dump(data))
    assert main(["batch", str(f), "--quiet"]) == 2  # refused with the field named


def test_the_parallel_pass_goes_stale_with_the_serial_one():
    # one source: an edit that reaches either reaches both (the edited-law test flies the serial one)
    from autopilot.control import jit
    from sim.runners.batch import batch_periods, batch_periods_parallel

    assert jit.kernel_sources(batch_periods_parallel) == jit.kernel_sources(batch_periods)
    if jit.JIT_ENABLED:
        assert jit.kernel_stamp(batch_periods_parallel) == jit.kernel_stamp(batch_periods)
        assert batch_periods_parallel.targetoptions.get("parallel") and not batch_periods.targetoptions.get("parallel")


@pytest.mark.parametrize("latency", ["0.1,jitter=0.005,loss=0.1,burst=0.05", "abs_sine:0.1:0.5,loss=0.05"])
def test_the_parallel_pass_is_the_serial_pass_bit_for_bit(latency):
    # each vehicle's and each link's row is computed by one thread from the same inputs, and the
    # random draws are counter-based (seed, link, period): the threads change nothing
    scn = generate(load_scenario("thesis-6.2", latency=latency), 24, "ring", "circle")
    runs = []
    for threads in (1, 2):
        br = BatchRunner(scn, threads=threads, log_vehicles=[0, 5, 23], trajectory_every_s=1.0)
        runs.append((br, br.run(4.0)))
    (b1, r1), (b2, r2) = runs
    assert b1.threads == 1 and b2.threads == min(2, max_threads())
    assert r1.summary["link_samples_lost"] > 0 and r1.summary["link_samples_lost"] == r2.summary["link_samples_lost"]
    for name in ("t", "formation_error_m", "velocity_error_m_s", "thrust_max_n", "x_selected", "applied_selected",
                 "traj"):
        np.testing.assert_array_equal(getattr(r1, name), getattr(r2, name), err_msg=name)
    for name in BatchRunner._STATE:
        np.testing.assert_array_equal(getattr(b1, name), getattr(b2, name), err_msg=name)
