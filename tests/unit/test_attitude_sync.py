"""Properties of Chapter 3's laws (autopilot.control.attitude_sync): each proof's dV/dt against a
numerical derivative of V along the closed-loop vector field, V along simulated runs, unit norms,
sign flips, degenerate attitudes, the exact quaternion step, and the theorem checks."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from autopilot.control import attitude_sync as sync
from autopilot.control.attitude_lyapunov import FleetState, lyapunov, lyapunov_rate
from autopilot.control.laws import SYNC_LAWS
from autopilot.control.packed import unpack_est
from autopilot.control.quaternion import t_matrix
from autopilot.control.vec import mat3
from autopilot.scenario import ScenarioError, builtin_path, parse_scenario
from sim.runners.spacecraft import exchange_rows, unpack_attitude_ref, unpack_sync_gains
from sim.runners.sync_runner import AttitudeRunner

# each law with the built-in whose set-up it shares (graph, gains, reference)
LAW_SCENARIO = {
    "full3.3": "thesis-3.1", "full3.8": "thesis-3.2", "thm3.1": "thesis-3.1", "cor3.1": "thesis-3.2",
    "thm3.2": "thesis-3.2", "thm3.3": "thesis-3.3", "thm3.4": "thesis-3.4", "thm3.5": "thesis-3.5",
}


def scenario_data(name: str) -> dict:
    return yaml.safe_load(builtin_path(name).read_text())


def runner_for(law: str, **edit) -> AttitudeRunner:
    d = scenario_data(LAW_SCENARIO[law])
    d["formation"]["law"] = law
    g = d["formation"]["gains"]
    if law == "full3.3":
        g.clear()
        g.update(k_p=30, k_d=80)
    if law == "cor3.1":
        g.update(k_d=80)
        d["formation"]["reference"] = {"type": "thesis-ch3"}
    if law == "full3.8":
        g.clear()
    for k, v in edit.items():
        d[k] = v
    return AttitudeRunner(parse_scenario(d))


def random_state(run: AttitudeRunner, rng: np.random.Generator) -> tuple[FleetState, float]:
    """A fleet at a random instant: every quaternion random unit, rates and beta random."""
    def quats(k: int) -> np.ndarray:
        q = rng.normal(size=(k, 4))
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    n, m = run.scn.n, run.nb_dst.size
    aux = np.concatenate([quats(n), rng.normal(scale=0.3, size=(n, 3)), quats(n)], axis=1)
    t = float(rng.uniform(0, 20))
    f = FleetState(quats(n), rng.normal(scale=0.5, size=(n, 3)), aux, quats(m), run.nb_dst, run.nb_src, run.nb_wp,
                   run.nb_wd, run.gain_rows, run.inertia, run.ref.array(t))
    return f, t


def law_at(run: AttitudeRunner, f: FleetState, t: float, i: int, msg: np.ndarray) -> sync.SyncOutput:
    """Body i's law output at this state, called with the types the kernels pass (so the test
    runs the compiled code the runner runs, and compiles nothing more)."""
    a0, a1 = run.nb_ptr[i], run.nb_ptr[i + 1]
    x = np.zeros(13)
    x[6:10] = f.quat[i]
    x[10:13] = f.rate[i]
    nb = sync.SyncNeighbours(f.weight_p[a0:a1], f.weight_d[a0:a1], f.link_qbar[a0:a1], msg[a0:a1])
    g = unpack_sync_gains(f.gains[i], mat3(f.inertia[i]))
    return sync.evaluate_sync(run.law_id, sync.unpack_sync_aux(f.aux[i]), unpack_est(x),
                              unpack_attitude_ref(run.ref.array(t)), nb, g)


def messages(run: AttitudeRunner, f: FleetState) -> np.ndarray:
    """Every directed link's message (undelayed) at this state."""
    x = np.zeros((f.n, 13))
    x[:, 6:10] = f.quat
    x[:, 10:13] = f.rate
    msg = np.zeros((f.dst.size, sync.SYNC_MSG_DIM))
    exchange_rows(run.law_id, f.aux, f.link_qbar, x, f.src, run.nb_rev, x[f.dst, 6:10].copy(), msg)
    return msg


def closed_loop_field(run: AttitudeRunner, f: FleetState, t: float) -> FleetState:
    """d/dt of every state of the fleet under the law (continuous time, undelayed messages)."""
    law = run.law_id
    n = f.n
    msg = messages(run, f)
    dq, dw, daux, dlink = np.zeros((n, 4)), np.zeros((n, 3)), np.zeros_like(f.aux), np.zeros_like(f.link_qbar)
    for i in range(n):
        out = law_at(run, f, t, i, msg)
        j = f.inertia[i]
        dq[i] = np.array(t_matrix(f.quat[i])) @ f.rate[i]
        dw[i] = np.linalg.solve(j, np.asarray(out.torque_frd_nm) - np.cross(f.rate[i], j @ f.rate[i]))
        daux[i, 0:4] = np.array(t_matrix(f.aux[i, 0:4])) @ np.asarray(out.qbar_rate_frd_rad_s)
        if sync.beta_state(law):
            daux[i, 4:7] = out.beta_dot_frd_rad_s2
        daux[i, 7:11] = np.array(t_matrix(f.aux[i, 7:11])) @ np.asarray(out.psi_frd_rad_s)
        if sync.link_aux(law):
            for k in range(run.nb_ptr[i], run.nb_ptr[i + 1]):
                beta = sync.link_rate(tuple(f.link_qbar[k]), tuple(f.quat[i]), tuple(msg[k, 0:4]),
                                      float(f.gains[i, 4]))
                dlink[k] = np.array(t_matrix(f.link_qbar[k])) @ np.asarray(beta)
    return FleetState(dq, dw, daux, dlink, f.dst, f.src, f.weight_p, f.weight_d, f.gains, f.inertia, f.ref)


def moved(f: FleetState, d: FleetState, h: float, ref: np.ndarray) -> FleetState:
    return FleetState(f.quat + h * d.quat, f.rate + h * d.rate, f.aux + h * d.aux, f.link_qbar + h * d.link_qbar,
                      f.dst, f.src, f.weight_p, f.weight_d, f.gains, f.inertia, ref)


def numerical_rate(law: str, run: AttitudeRunner, f: FleetState, t: float, h: float = 1e-6) -> float:
    """dV/dt by a central difference along the vector field (the reference moves with t)."""
    d = closed_loop_field(run, f, t)
    return (lyapunov(law, moved(f, d, h, run.ref.array(t + h)))
            - lyapunov(law, moved(f, d, -h, run.ref.array(t - h)))) / (2 * h)


@pytest.mark.parametrize("law", list(SYNC_LAWS))
def test_lyapunov_rate_is_the_proofs(law):
    """(3.7), (3.10), (3.24), (3.35), (3.47), (3.52), (3.59): the stated dV/dt equals the numerical
    derivative of V along the closed loop, at random states (away from any equilibrium)."""
    run = runner_for(law)
    rng = np.random.default_rng(7)
    for _ in range(6):
        f, t = random_state(run, rng)
        num = numerical_rate(law, run, f, t)
        stated = lyapunov_rate(law, f)
        assert stated <= 0
        assert num == pytest.approx(stated, rel=1e-5, abs=1e-6), (law, num, stated)


@pytest.mark.parametrize("law", ["full3.3", "full3.8"])
def test_printed_3_6_and_3_9_double_the_relative_term(law):
    """Errata 17 and 18: with the factor 2 printed before sum_j k^p_ij (1 - eta_ij) in (3.6)/(3.9),
    dV/dt is not (3.7)/(3.10) (the law (3.5) feeds back k^p_ij q_ij once)."""
    run = runner_for(law)
    rng = np.random.default_rng(3)
    f, t = random_state(run, rng)
    d = closed_loop_field(run, f, t)
    h = 1e-6

    def printed(state):
        rel = sum(state.weight_p[r] * (1 - sync.qerr(tuple(state.quat[state.src[r]]),
                                                     tuple(state.quat[state.dst[r]]))[3])
                  for r in range(state.dst.size))
        return lyapunov(law, state) + rel  # one more copy of the relative term: the printed factor 2

    num = (printed(moved(f, d, h, run.ref.array(t + h))) - printed(moved(f, d, -h, run.ref.array(t - h)))) / (2 * h)
    stated = lyapunov_rate(law, f)
    # ten times the tolerance that the corrected V meets in test_lyapunov_rate_is_the_proofs
    assert abs(num - stated) > 10 * (1e-5 * abs(stated) + 1e-6), (num, stated)


@pytest.mark.parametrize("law", list(SYNC_LAWS))
def test_lyapunov_does_not_increase_along_a_run(law):
    """V sampled every 10 ms over 8 s of the discrete loop (1 kHz, zero-order hold) never rises above
    its running minimum by more than the integration error."""
    run = runner_for(law)
    vals = []
    for k in range(800):
        if k % 10 == 0:
            vals.append(lyapunov(law, run.fleet_state()))
        run.step()
    v = np.array(vals)
    rise = float(np.max(v - np.minimum.accumulate(v)))
    assert rise <= 1e-6 * v[0], (law, rise, v[0])
    assert v[-1] < v[0]


@pytest.mark.parametrize("law", list(SYNC_LAWS))
def test_auxiliary_quaternions_keep_unit_norm(law):
    run = runner_for(law)
    run.run(20.0)
    for q in (run.aux[:, 0:4], run.aux[:, 7:11], run.link_qbar, run.x[:, 6:10]):
        assert np.all(np.abs(np.linalg.norm(q, axis=1) - 1) < 1e-12)


def test_quat_step_is_exact_for_a_held_rate():
    """Q (.) exp(omega dt / 2) against a fine RK4 of dQ/dt = T(Q) omega, and unit norm."""
    q0 = np.array([0.2, -0.4, 0.1, 0.8]) / np.linalg.norm([0.2, -0.4, 0.1, 0.8])
    w = np.array([0.7, -1.3, 2.1])
    q = q0.copy()
    h = 1e-4
    for _ in range(5000):
        def f(y):
            return np.array(t_matrix(y)) @ w
        k1 = f(q)
        k2 = f(q + h / 2 * k1)
        k3 = f(q + h / 2 * k2)
        k4 = f(q + h * k3)
        q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    stepped = np.asarray(sync.quat_step(q0, w, 0.5))
    assert np.allclose(stepped, q, atol=1e-10)
    assert abs(np.linalg.norm(stepped) - 1) < 1e-15
    assert np.allclose(sync.quat_step(q0, np.zeros(3), 0.5), q0)


def _edited(name: str, **changes) -> dict:
    d = scenario_data(name)
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        node[keys[-1]] = value
    return d


def _flip_all(d: dict) -> dict:
    """Every body's attitude, every Q-bar_i and Phi_i, and Q_d(0) negated (Q-bar_ij stays: Q_ij does)."""
    d = copy.deepcopy(d)
    for v in d["initial"]["vehicles"]:
        v["quat_xyzw"] = [-c for c in v["quat_xyzw"]]
    aux = d["initial"]["defaults"]["aux"]
    aux["qbar_xyzw"] = [-c for c in aux["qbar_xyzw"]]
    aux["phi_xyzw"] = [-c for c in aux["phi_xyzw"]]
    if d["formation"].get("reference"):
        d["formation"]["reference"] = {"type": "spin", "axis": [1, 1, 1], "amp_rad_s": 0.5 * math.sqrt(3),
                                       "omega_rad_s": 0.1 * math.pi, "quat0_xyzw": [0, 0, 0, -1]}
    return d


@pytest.mark.parametrize("name", ["thesis-3.1", "thesis-3.2", "thesis-3.3", "thesis-3.4", "thesis-3.5"])
def test_flipping_every_quaternion_together_changes_nothing_physical(name):
    """The laws feed back vector parts of error quaternions; negating every body's Q_i together with
    its auxiliary Q-bar_i, Phi_i and the reference leaves every error quaternion (Q_ij, Q~_i, Q^e_i,
    Q^e_ij, Phi~_i) as it was: the same torques, the same rotation (Q_i(t) -> -Q_i(t))."""
    a = AttitudeRunner(parse_scenario(scenario_data(name)))
    b = AttitudeRunner(parse_scenario(_flip_all(scenario_data(name))))
    ra, rb = a.run(10.0), b.run(10.0)
    assert np.allclose(ra.x[:, :, 10:13], rb.x[:, :, 10:13], atol=1e-9)
    assert np.allclose(ra.x[:, :, 6:10], -rb.x[:, :, 6:10], atol=1e-9)
    assert np.allclose(ra.applied, rb.applied, atol=1e-7)


@pytest.mark.parametrize("name,same", [("thesis-3.1", False), ("thesis-3.2", False), ("thesis-3.3", True),
                                       ("thesis-3.4", True), ("thesis-3.5", True)])
def test_flipping_one_auxiliary_quaternion(name, same):
    """The second approach uses Q-bar_i only through R(Q^e_i) (quadratic in Q-bar_i), so negating one
    body's Q-bar_i(0) changes nothing; the first approach feeds back q^e_i itself, so the run
    changes (and still converges: the theorems hold for any auxiliary initial value)."""
    d = scenario_data(name)
    d["initial"]["vehicles"][1]["aux"] = {"qbar_xyzw": [-1, 0, 0, 0]}
    a = AttitudeRunner(parse_scenario(scenario_data(name)))
    b = AttitudeRunner(parse_scenario(d))
    ra, rb = a.run(), b.run()
    diff = float(np.max(np.abs(ra.x[:, :, 10:13] - rb.x[:, :, 10:13])))
    if same:
        assert diff < 1e-9
    else:
        assert diff > 1e-3
    assert rb.summary["final_relative_attitude_deg"] < 0.5


def test_flipping_one_body_changes_the_run_and_it_still_aligns():
    """Negating Q_2(0) alone is the same physical attitude but flips q_2j on its links: a different
    run (the law is not invariant to it), which still aligns the bodies (Theorem 3.4 at any start)."""
    d = scenario_data("thesis-3.4")
    d["initial"]["vehicles"][1]["quat_xyzw"] = [-c for c in d["initial"]["vehicles"][1]["quat_xyzw"]]
    ra = AttitudeRunner(parse_scenario(scenario_data("thesis-3.4"))).run()
    rb = AttitudeRunner(parse_scenario(d)).run()
    assert float(np.max(np.abs(ra.x[:, :, 10:13] - rb.x[:, :, 10:13]))) > 1e-2
    assert rb.summary["final_relative_attitude_deg"] < 0.05


@pytest.mark.parametrize("law", list(SYNC_LAWS))
@pytest.mark.parametrize("case", ["identical", "opposite", "half_turn"])
def test_no_nan_at_zero_rates_and_degenerate_attitudes(law, case):
    """Zero rates with identical attitudes (q_ij = 0, eta_ij = 1), opposite quaternions of one
    attitude (eta_ij = -1) and attitudes half a turn apart (eta_ij = 0): finite outputs; at the
    identical-attitude equilibrium with every auxiliary at the body's attitude the torque is zero."""
    run = runner_for(law)
    n = run.scn.n
    q = np.tile([0.1, -0.3, 0.2, 0.927], (n, 1))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    if case == "opposite":
        q[1] = -q[1]
    if case == "half_turn":
        q[1] = np.asarray(sync.quat_mul(q[1], (1.0, 0.0, 0.0, 0.0)))
    run.x[:, 6:10] = q
    run.x[:, 10:13] = 0.0
    run.aux[:, 0:4] = q
    run.aux[:, 4:7] = 0.0
    run.aux[:, 7:11] = q
    run.link_qbar[:] = (0.0, 0.0, 0.0, 1.0)
    if law in ("full3.3", "thm3.1", "cor3.1", "thm3.3"):
        run.ref = type(run.ref)(quat0_xyzw=q[0])  # at rest at the bodies' attitude
    run.step()
    assert np.all(np.isfinite(run.cmd)) and np.all(np.isfinite(run.x)) and np.all(np.isfinite(run.aux))
    if case == "identical":
        assert np.allclose(run.cmd, 0.0, atol=1e-9)


# ------------------------------------------------------------------------------------ checks
def _refusal(d: dict) -> list[str]:
    return [f"{v.equation}: {v.detail}" for v in parse_scenario(d).refused]


def test_checks_pass_on_the_builtins():
    for name in ("thesis-3.1", "thesis-3.2", "thesis-3.3", "thesis-3.4", "thesis-3.5"):
        assert _refusal(scenario_data(name)) == [], name


def test_a_cycle_is_refused_where_a_tree_is_needed():
    d = scenario_data("thesis-3.2")
    d["formation"]["links"].append({"between": [2, 4], "weight": 10, "weight_d": 20})
    (msg,) = _refusal(d)
    assert "Lemma 2.5" in msg and "1 independent cycle" in msg


def test_gain_condition_2_31_is_refused():
    d = scenario_data("thesis-3.3")
    d["formation"]["gains"]["k_p"] = 8.0  # vehicle 2: 2 * (3 * 1.5) = 9
    (msg,) = _refusal(d)
    assert msg.startswith("(2.31): vehicle 2: k_p = 8 <= 2 sum_j k^p_ij = 9")


def test_torque_bound_3_27_against_max_torque():
    d = scenario_data("thesis-3.1")
    d["vehicle"]["max_torque_nm"] = 250.0
    msgs = _refusal(d)
    assert msgs == ["(3.27): vehicle 2: |Gamma| <= 295.2 N m > max_torque_nm 250.0"]
    d = scenario_data("thesis-3.2")
    d["vehicle"]["max_torque_nm"] = 100.0
    assert _refusal(d) == ["(3.37): vehicle 1: |Gamma| <= 140.0 N m > max_torque_nm 100.0",
                           "(3.37): vehicle 2: |Gamma| <= 140.0 N m > max_torque_nm 100.0"]


def test_other_refusals():
    d = scenario_data("thesis-3.5")
    d["formation"]["vehicles"][0] = {"id": 1}
    assert any("set I" in m for m in _refusal(d))
    d = scenario_data("thesis-3.4")
    d["formation"]["reference"] = {"type": "thesis-ch3"}
    assert any("without a reference" in m for m in _refusal(d))
    d = scenario_data("thesis-3.2")
    d["formation"]["law"] = "cor3.1"
    d["formation"]["gains"].update(k_d=80, k_p=3)
    assert any("Corollary 3.1 sets k_p = 0" in m for m in _refusal(d))
    d = scenario_data("thesis-3.2")
    del d["formation"]["links"][0]["weight_d"]
    assert any("weight_d" in m for m in _refusal(d))


@pytest.mark.parametrize("edit,field", [
    ({"vehicle": {"type": "vtol"}}, "vehicle.type"),
    ({"vehicle": {"type": "rigid-body", "mass_kg": 3}}, "vehicle.mass_kg"),
    ({"vehicle": {"type": "boat"}}, "vehicle.type"),
])
def test_vehicle_type_errors_name_the_field(edit, field):
    d = scenario_data("thesis-3.4")
    d.update(edit)
    with pytest.raises(ScenarioError) as e:
        parse_scenario(d)
    assert e.value.field == field


def test_a_vtol_law_on_a_rigid_body_and_back_are_refused():
    d = scenario_data("thesis-5.1")
    d["vehicle"]["type"] = "rigid-body"
    with pytest.raises(ScenarioError, match="law thm5.1 flies a vtol vehicle"):
        parse_scenario(d)


def test_spin_reference_is_the_kinematics_of_3_61():
    """(3.61): dQ_d/dt = T(Q_d) omega_d and d omega_d/dt, against central differences, with
    omega_d = 0.5 sin(0.1 pi t) (1, 1, 1) and Q_d(0) the identity."""
    from autopilot.control.reference import SpinReference

    ref = SpinReference.thesis_ch3()
    np.testing.assert_allclose(ref.array(0.0)[0:4], [0, 0, 0, 1])
    h = 1e-5
    for t in (0.7, 3.0, 11.3, 27.9):
        a, b, c = ref.array(t - h), ref.array(t), ref.array(t + h)
        np.testing.assert_allclose(b[4:7], 0.5 * math.sin(0.1 * math.pi * t) * np.ones(3), atol=1e-12)
        np.testing.assert_allclose((c[0:4] - a[0:4]) / (2 * h), np.array(t_matrix(b[0:4])) @ b[4:7], atol=1e-8)
        np.testing.assert_allclose((c[4:7] - a[4:7]) / (2 * h), b[7:10], atol=1e-8)
        assert abs(np.linalg.norm(b[0:4]) - 1) < 1e-12
    assert ref.rate_sup_rad_s() == pytest.approx(0.5 * math.sqrt(3))
    assert ref.rate_dot_sup_rad_s2() == pytest.approx(0.05 * math.pi * math.sqrt(3))


@pytest.mark.parametrize("law", ["thm3.1", "thm3.2"])
def test_torque_bounds_3_27_and_3_37_hold_at_any_state(law):
    """|Gamma_i| under the a-priori bound at random states, whatever the rates (the velocity-free
    torque is pure unit-quaternion feedback), and the bound is nearly reached."""
    from autopilot.scenario.checks import torque_bounds_nm

    run = runner_for(law)
    bounds = np.array(torque_bounds_nm(run.scn))
    rng = np.random.default_rng(11)
    worst = np.zeros(run.scn.n)
    for _ in range(300):
        f, t = random_state(run, rng)
        f.rate[:] *= 50.0  # rates do not enter the torque
        msg = messages(run, f)
        for i in range(f.n):
            worst[i] = max(worst[i], float(np.linalg.norm(law_at(run, f, t, i, msg).torque_frd_nm)))
    assert np.all(worst <= bounds), (worst, bounds)
    assert np.all(worst > 0.4 * bounds), (worst, bounds)
