"""Closed loop in the single-process runner: every theorem of Chapters 4-6 converges with the
document's setup (durations shortened), thrust stays within its a-priori bound, no NaN."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from autopilot.scenario import load_scenario, parse_scenario
from sim.runners import Runner

# formation error at 10/20/30 s from the GUIDE's continuous-time reference (Chapter 6)
GUIDE_CH6 = {
    "thesis-6.1": (0.78, 0.15, 0.030),
    "thesis-6.2": (0.65, 0.11, 0.019),
    "thesis-6.3": (1.14, 0.34, 0.10),
    "thesis-6.4": (0.23, 0.013, 0.0007),
}


def _run(scn, duration):
    res = Runner(scn).run(duration)
    s = res.summary
    assert not s["non_finite"] and np.all(np.isfinite(res.x))
    assert s["thrust_within_bound"], (s["max_thrust_n"], s["thrust_bound_n"])
    assert s["min_extraction_margin_m_s2"] > 0
    return res, s


def _decreasing(res, times):
    errs = [res.formation_error_m[int(np.argmin(np.abs(res.t - t)))] for t in times]
    assert all(a > b for a, b in zip(errs, errs[1:], strict=False)), errs
    return errs


@pytest.mark.parametrize("name,duration,tol_pos,tol_vel", [
    ("thesis-4.1", 40, 1e-3, 1e-3),
    ("thesis-4.2", 40, 1e-3, 1e-3),
])
def test_chapter_4_tracking_converges(name, duration, tol_pos, tol_vel):
    res, s = _run(load_scenario(name), duration)
    assert s["final_tracking_error_m"] < tol_pos and s["final_velocity_error_m_s"] < tol_vel
    _decreasing(res, [10, 20, 30, 40])


def test_theorem_5_1_below_1cm_within_30s():
    res, s = _run(load_scenario("thesis-5.1"), 30)
    assert s["time_to_formation_1cm_s"] is not None and s["time_to_formation_1cm_s"] < 30
    assert s["final_formation_error_m"] < 1e-3 and s["final_velocity_error_m_s"] < 1e-3
    # close to the GUIDE's continuous-time reference: 0.80 m at 5 s, 0.13 at 10 s, 0.02 at 15 s
    errs = _decreasing(res, [5, 10, 15, 20, 30])
    np.testing.assert_allclose(errs[:3], [0.80, 0.13, 0.02], rtol=0.1)
    assert s["thrust_bound_n"] == pytest.approx(45.29, abs=0.01)


@pytest.mark.parametrize("name", ["thesis-5.2", "thesis-5.3"])
def test_velocity_free_formations_converge(name):
    res, s = _run(load_scenario(name), 40)
    assert s["final_formation_error_m"] < 1e-2 and s["final_velocity_error_m_s"] < 1e-2
    _decreasing(res, [20, 30, 40])


@pytest.mark.parametrize("name", list(GUIDE_CH6))
def test_chapter_6_delayed_formations_converge(name):
    res, s = _run(load_scenario(name), 40)
    errs = _decreasing(res, [10, 20, 30, 40])
    np.testing.assert_allclose(errs[:3], GUIDE_CH6[name], rtol=0.1)
    assert s["final_formation_error_m"] < 0.05 and s["final_velocity_error_m_s"] < 0.01


def test_classical_law_with_admissible_gains_converges():
    d = yaml.safe_load(open("autopilot/scenario/builtin/thesis-5.1.yaml").read())
    d["formation"]["law"] = "classic"
    d["formation"]["gains"]["k_v"] = 1.5
    for lk in d["formation"]["links"]:
        lk["weight"] = 0.5
    res, s = _run(parse_scenario(d), 40)
    assert s["final_formation_error_m"] < 1e-2 and s["final_velocity_error_m_s"] < 1e-2


def test_control_slower_than_physics():
    d = yaml.safe_load(open("autopilot/scenario/builtin/thesis-5.1.yaml").read())
    d["sim"]["control_rate_hz"] = 250  # 4 RK4 steps per held command
    res, s = _run(parse_scenario(d), 30)
    assert s["time_to_formation_1cm_s"] < 30


def test_zero_order_hold_at_marginal_rate_diverges_as_the_checker_says():
    """Table 6.2's k_Omega = 80 at 1 kHz under a plain ZOH: refused by the checker, and indeed unstable."""
    d = yaml.safe_load(open("autopilot/scenario/builtin/thesis-6.2.yaml").read())
    d["sim"]["damping"] = "zoh"
    scn = parse_scenario(d)
    assert any(v.name == "loop_rate" and not v.passed for v in scn.verdicts)
    runner = Runner(scn, check=False)
    with pytest.raises(FloatingPointError):
        runner.run(5.0)


def test_theorem_6_2_converges_through_jitter_and_bursty_loss():
    # the document's time-varying delay plus 20 ms of in-order jitter and 10 % loss in 50 ms bursts
    scn = load_scenario("thesis-6.2", latency="abs_sine:0.3:0.5,jitter=0.02,loss=0.1,burst=0.05")
    runner = Runner(scn)
    res, s = _run_with(runner, 40)
    errs = _decreasing(res, [10, 20, 30, 40])
    assert errs[-1] < 0.02, errs
    emus = runner.delivery.emulators
    lost = sum(e.lost for e in emus) / sum(e.lost + e.passed for e in emus)
    assert lost == pytest.approx(0.1, abs=0.03)


def _run_with(runner, duration):
    res = runner.run(duration)
    s = res.summary
    assert not s["non_finite"] and np.all(np.isfinite(res.x))
    assert s["thrust_within_bound"], (s["max_thrust_n"], s["thrust_bound_n"])
    return res, s
