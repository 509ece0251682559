"""Chapter 3's simulations (Section 3.7) in the single-process runner: each built-in converges as
its theorem states, with the torques within the a-priori bounds where the chapter gives one."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from autopilot.scenario import builtin_path, load_scenario, parse_scenario
from sim.cli import main as sitl_main
from sim.runners.sync_runner import AttitudeRunner

# scenario: (final relative attitude bound deg, final tracking bound deg or None, final rate: "zero",
# "reference" (omega_d, here 0 at the end) or "common" (one non-zero rate))
EXPECT = {
    "thesis-3.1": (1e-3, 0.02, "reference"),
    "thesis-3.2": (0.05, None, "common"),
    "thesis-3.3": (1e-3, 0.02, "reference"),
    "thesis-3.4": (1e-3, None, "common"),
    "thesis-3.5": (1e-3, None, "zero"),
}


def _run(name: str, **sim) -> dict:
    d = yaml.safe_load(builtin_path(name).read_text())
    d["sim"].update(sim)
    return AttitudeRunner(parse_scenario(d)).run().summary


@pytest.mark.parametrize("name", list(EXPECT))
def test_section_3_7_converges(name):
    rel_tol, trk_tol, final_rate = EXPECT[name]
    s = AttitudeRunner(load_scenario(name)).run().summary
    cps = [s["checkpoints"][k]["relative_attitude_deg"] for k in ("10s", "20s", "30s", "50s")]
    assert all(b < a for a, b in zip(cps, cps[1:], strict=False)), cps
    assert s["initial_relative_attitude_deg"] == pytest.approx(180.0)
    assert s["final_relative_attitude_deg"] < rel_tol
    assert s["time_to_relative_1deg_s"] is not None
    if trk_tol is None:
        assert s["final_tracking_attitude_deg"] is None
    else:
        assert s["final_tracking_attitude_deg"] < trk_tol
    norms = np.array(s["final_rate_norms_rad_s"])
    if final_rate == "common":
        # Remark 3.5: a common, not necessarily zero, rate (torque-free motion (3.36) at the limit)
        assert norms.min() > 0.1 and s["final_rate_spread_rad_s"] < 1e-3
    else:
        assert norms.max() < 1e-4
    if s["torque_bound_nm"] is not None:
        assert s["torque_within_bound"]
    assert s["lyapunov_final"] < 1e-2 * s["lyapunov_initial"] or final_rate == "common"
    assert s["lyapunov_largest_rise"] <= 1e-6 * s["lyapunov_initial"]
    assert s["conditions_passed"] and not s["non_finite"]


def test_tracking_residual_is_the_zero_order_hold():
    """The last ~0.01 deg of tracking error in thesis-3.1 is the discrete loop's: it halves when the
    control rate doubles (first order in the period), the relative attitude does not depend on it."""
    a = _run("thesis-3.1", control_rate_hz=1000, physics_rate_hz=1000)
    b = _run("thesis-3.1", control_rate_hz=2000, physics_rate_hz=2000)
    ratio = a["final_tracking_attitude_deg"] / b["final_tracking_attitude_deg"]
    assert ratio == pytest.approx(2.0, rel=0.05)
    assert a["time_to_tracking_1deg_s"] == pytest.approx(b["time_to_tracking_1deg_s"], abs=0.1)


@pytest.mark.parametrize("law,name", [("full3.3", "thesis-3.1"), ("full3.8", "thesis-3.2")])
def test_full_state_baselines_converge(law, name):
    """(3.3)-(3.5) and (3.8) with the velocities measured: the references the velocity-free laws are
    measured against. With Table 3.1's k_d = 80 on the rate error (and k^d_ij = 25 on omega_ij) the
    full-state loop is heavily overdamped (1.7 deg at 50 s, where Theorem 3.1 is at 2e-5 deg);
    k_d = 20 is used here."""
    d = yaml.safe_load(builtin_path(name).read_text())
    d["formation"]["law"] = law
    d["formation"]["gains"] = {"k_p": 30, "k_d": 20} if law == "full3.3" else {}
    d["duration_s"] = 120
    s = AttitudeRunner(parse_scenario(d)).run().summary
    cps = [s["checkpoints"][k]["relative_attitude_deg"] for k in ("10s", "20s", "30s", "50s", "80s", "120s")]
    assert all(b < a for a, b in zip(cps, cps[1:], strict=False)), cps
    assert s["final_relative_attitude_deg"] < 1e-3
    if law == "full3.3":
        assert s["final_tracking_attitude_deg"] < 0.02
    else:
        # Ren (2007a): aligned with a common rate
        assert s["final_rate_spread_rad_s"] < 1e-4


def test_torque_limit_applied_by_the_plant():
    """With max_torque_nm below the peak (Theorem 3.4 has no a-priori bound) the plant limits |Gamma|
    and the run says so."""
    d = yaml.safe_load(builtin_path("thesis-3.4").read_text())
    d["vehicle"]["max_torque_nm"] = 150.0
    s = AttitudeRunner(parse_scenario(d)).run(10.0).summary
    assert s["max_torque_nm"] > 150.0
    assert s["max_applied_torque_nm"] == pytest.approx(150.0)
    assert any(s["torque_limited"])


def test_sitl_scenario_writes_the_outputs(tmp_path, capsys):
    rc = sitl_main(["scenario", "thesis-3.2", "--duration", "20", "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["vehicle_type"] == "rigid-body" and s["law"] == "thm3.2"
    assert set(s["checkpoints"]) == {"10s", "20s"}
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[8:15] == ["qw", "qx", "qy", "qz", "rate_x", "rate_y", "rate_z"]
    for png in ("attitudes.png", "rates.png", "torques.png", "attitude_errors.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    assert "relative attitude" in capsys.readouterr().out


def test_generated_rigid_formations_in_the_batch_pass(tmp_path):
    """sim.runners.generate.generate on a rigid-body base: Theorem 3.1 on a ring of 64 bodies and Theorem 3.5 on
    a 16-body tree (the binary heap) converge; a ring is refused for Theorem 3.4 (it needs a tree);
    ``sitl batch`` writes its outputs."""
    from sim.runners.generate import generate

    s = AttitudeRunner(generate(load_scenario("thesis-3.1"), 64, "ring", duration_s=20), log_rate_hz=10).run().summary
    assert s["checkpoints"]["10s"]["relative_attitude_deg"] < 10 and s["final_relative_attitude_deg"] < 0.5
    s = AttitudeRunner(generate(load_scenario("thesis-3.5"), 16, "tree", duration_s=50), log_rate_hz=10).run().summary
    cps = [s["checkpoints"][k]["relative_attitude_deg"] for k in ("20s", "30s", "50s")]
    assert cps[0] > cps[1] > cps[2] and cps[2] < 10, cps
    ring = generate(load_scenario("thesis-3.4"), 16, "ring")
    assert [v.name for v in ring.refused] == ["graph_tree"]
    rc = sitl_main(["batch", "thesis-3.4", "-n", "32", "--graph", "tree", "--duration", "5", "--out", str(tmp_path),
                    "--quiet"])
    assert rc == 0
    summ = json.loads((tmp_path / "summary.json").read_text())
    assert summ["vehicles"] == 32 and summ["links"] == 31 and summ["law"] == "thm3.4"
    assert (tmp_path / "relative_attitude.png").stat().st_size > 10_000


@pytest.mark.parametrize("name", ["thesis-3.2", "thesis-3.4"])
def test_lossy_links_through_the_delay_lines(name):
    """The latency options on a rigid-body formation: 20 % of the samples lost on every link (the
    bus's emulation, through the runner's per-period path and its delay lines): the bodies still
    align, close to the ideal run, and the emulated loss is what was asked."""
    ideal = AttitudeRunner(load_scenario(name)).run(30.0).summary
    runner = AttitudeRunner(load_scenario(name, latency="0,loss=0.2"))
    assert runner.delivery.delayed
    s = runner.run(30.0).summary
    for k in ("10s", "20s", "30s"):
        a, b = s["checkpoints"][k]["relative_attitude_deg"], ideal["checkpoints"][k]["relative_attitude_deg"]
        assert abs(a - b) <= 0.1 * b + 0.05, (k, a, b)
    emus = runner.delivery.emulators
    assert sum(e.lost for e in emus) / sum(e.lost + e.passed for e in emus) == pytest.approx(0.2, abs=0.02)
