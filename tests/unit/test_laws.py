"""Properties of every law: the attitude closed loop J Omega_dot = -k_q q~ - k_Omega Omega holds
exactly (this checks omega_d_dot, beta_dot and the errata 3-6 numerically), the Lyapunov derivative
of Theorem 5.1 has the sign and value of (5.20), velocity-free laws never read velocity, no NaN,
and the sign of the quaternion does not matter at the equilibrium."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.laws import LAWS, evaluate, exchange
from autopilot.control.quaternion import quat_inv, quat_mul
from autopilot.control.reference import HarmonicReference
from autopilot.control.types import AuxState, Estimate, LawOutput, Neighbours, make_gains
from autopilot.scenario.physical import initial_state
from sim.physics.rigid_body import rk4_step

GAINS = make_gains(
    k_p=1.2, k_d=0.9, k_v=2.0, k_q=30.0, k_omega=25.0, k_beta=15.0, k_psi=1.0, k_r=0.4,
    l_p=4.0, l_d=0.8, l_v=2.0, l_psi=3.0, lam=0.3,
)
INV = np.linalg.inv(GAINS.inertia_kg_m2)
REF = HarmonicReference.thesis_ch5()


def _state(rng):
    q = np.array([*rng.uniform(-0.25, 0.25, 3), 1.0])
    return initial_state(rng.uniform(-5, 5, 3), rng.uniform(-1, 1, 3), q / np.linalg.norm(q), rng.uniform(-0.5, 0.5, 3))


def _aux(rng, law, x, t=1.0):
    a = [rng.uniform(-1, 1, 3) for _ in range(8)]
    aux = AuxState(*a)
    if law in ("thm4.2", "thm5.2"):
        # an exact observer: xi_hat = xi, nu = xi_dot, so the estimated w equals the true one
        p_ref = REF.array(t)
        xi = x[0:3] - aux.theta - (p_ref[0] if law == "thm4.2" else 0.0)
        xi_dot = x[3:6] - aux.theta_dot - (p_ref[1] if law == "thm4.2" else 0.0)
        aux = aux._replace(xi_hat=xi, nu=xi_dot)
    return aux


def _phantoms(rng, law):
    """Two neighbours whose messages move consistently with what the law assumes of them."""
    spec = LAWS[law]
    if not spec.formation:
        return lambda t: Neighbours(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 0)))
    w = np.array([0.7, 1.3])
    off = rng.uniform(-3, 3, (2, 3))
    base = rng.uniform(-2, 2, (2, 3))
    rate = rng.uniform(-1, 1, (2, 3))
    acc = rng.uniform(-0.3, 0.3, (2, 3))
    extra = rng.uniform(-1, 1, (2, 3))

    def nb(t):
        r = REF.array(t)
        r0 = REF.array(0.0)
        msg = np.zeros((2, spec.msg_dim))
        for k in range(2):
            if law in ("thm5.1", "thm6.1", "thm5.2"):
                xi = base[k] + rate[k] * t + (r[0] - r0[0])  # xi_dot = z + v_d with z constant
                msg[k, :3] = xi
                if law == "thm5.2":
                    msg[k, 3:6] = extra[k]
                    msg[k, 6:9] = rate[k] + r[1]  # zeta_j = exact xi_dot_j
                else:
                    msg[k, 3:6] = rate[k]
            elif law == "classic":
                msg[k, :3] = base[k] + rate[k] * t + 0.5 * acc[k] * t * t
                msg[k, 3:6] = rate[k] + acc[k] * t
                msg[k, 6:9] = acc[k]
            elif law == "thm6.4":
                msg[k, :3] = base[k] + rate[k] * t
                msg[k, 3:6] = rate[k]
            else:  # 5.3, 6.2, 6.3: u_dot does not use neighbour data
                msg[k, :3] = base[k] + rate[k] * t
                if spec.msg_dim == 6:
                    msg[k, 3:6] = extra[k]
        return Neighbours(w, off, msg)

    return nb


def _arrays(out: LawOutput) -> LawOutput:
    """A law's output (vectors as tuples) with numpy arrays, for the arithmetic below."""
    return LawOutput(out.thrust_n, *(np.asarray(v) for v in out[1:6]),
                     AuxState(*(np.asarray(v) for v in out.aux_rate)), out.extraction_margin)


def _run(law_id, aux, x, t, nb):
    est = Estimate(x[0:3], x[3:6], x[6:10], x[10:13])
    return _arrays(evaluate(law_id, aux, est, REF.at(t), nb(t), GAINS))


def _advance(aux, out, x, h):
    r = out.aux_rate
    aux2 = AuxState(*(getattr(aux, f) + h * getattr(r, f) for f in AuxState._fields[:-1]), aux.memo)
    x2 = rk4_step(x, h, out.thrust_n, out.torque_frd_nm, np.zeros(3), GAINS.mass_kg, GAINS.inertia_kg_m2, INV,
                  GAINS.gravity_m_s2)
    return aux2, x2


@pytest.mark.parametrize("law", list(LAWS))
def test_attitude_closed_loop_identity(law, rng):
    """J dOmega/dt = -k_q q~ - k_Omega Omega along the true motion (4.23)/(5.18)/(6.16)."""
    spec = LAWS[law]
    h = 1e-5
    for _ in range(5):
        x = _state(rng)
        t = float(rng.uniform(0, 20))
        aux = _aux(rng, law, x, t)
        nb = _phantoms(rng, law)
        out = _run(spec.law_id, aux, x, t, nb)
        assert out.extraction_margin > 0
        ap, xp = _advance(aux, out, x, h)
        am, xm = _advance(aux, out, x, -h)
        om_dot = (_run(spec.law_id, ap, xp, t + h, nb).omega_aux_frd_rad_s
                  - _run(spec.law_id, am, xm, t - h, nb).omega_aux_frd_rad_s) / (2 * h)
        err = np.asarray(quat_mul(quat_inv(out.quat_d_xyzw), x[6:10]))
        lhs = GAINS.inertia_kg_m2 @ om_dot
        rhs = -GAINS.k_q * err[:3] - GAINS.k_omega * out.omega_aux_frd_rad_s
        np.testing.assert_allclose(lhs, rhs, atol=2e-5 * (1 + np.abs(rhs).max()))


def test_lyapunov_derivative_theorem_5_1(rng):
    """Two linked vehicles under Theorem 5.1: dV/dt of (5.19) equals (5.20) (<= 0)."""
    law_id = LAWS["thm5.1"].law_id
    k_ij = 1.5
    off = np.array([[3.0, -1.0, 0.5]])
    g = GAINS

    def values(xs, auxs, t):
        ref = REF.at(t)
        ests = [Estimate(x[0:3], x[3:6], x[6:10], x[10:13]) for x in xs]
        msgs = [exchange(law_id, a, e, ref, g) for a, e in zip(auxs, ests, strict=True)]
        outs = [_arrays(evaluate(law_id, auxs[i], ests[i], ref,
                                 Neighbours(np.array([k_ij]), off * (1 if i == 0 else -1), msgs[1 - i][None, :]), g))
                for i in range(2)]
        v = 0.0
        vdot = 0.0
        for i in range(2):
            z = msgs[i][3:6]
            om = outs[i].omega_aux_frd_rad_s
            err = np.asarray(quat_mul(quat_inv(outs[i].quat_d_xyzw), xs[i][6:10]))
            v += 0.5 * z @ z + 0.5 * om @ g.inertia_kg_m2 @ om + 2 * g.k_q * (1 - err[3])
            vdot += -g.k_v * z @ z - g.k_omega * om @ om - g.k_q * g.k_beta * err[:3] @ err[:3]
        xi_ij = msgs[0][:3] - msgs[1][:3] - off[0]
        v += 0.5 * k_ij * xi_ij @ xi_ij
        return v, vdot, outs

    for _ in range(5):
        xs = [_state(rng), _state(rng)]
        auxs = [AuxState(*[rng.uniform(-1, 1, 3) for _ in range(8)]) for _ in range(2)]
        t = float(rng.uniform(0, 20))
        v0, vdot, outs = values(xs, auxs, t)
        h = 1e-5
        plus = [_advance(auxs[i], outs[i], xs[i], h) for i in range(2)]
        minus = [_advance(auxs[i], outs[i], xs[i], -h) for i in range(2)]
        vp = values([p[1] for p in plus], [p[0] for p in plus], t + h)[0]
        vm = values([m[1] for m in minus], [m[0] for m in minus], t - h)[0]
        assert vdot <= 0
        np.testing.assert_allclose((vp - vm) / (2 * h), vdot, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("law", [n for n, s in LAWS.items() if not s.uses_velocity])
def test_velocity_free_laws_do_not_read_velocity(law, rng):
    spec = LAWS[law]
    x = _state(rng)
    aux = _aux(rng, law, x)
    nb = _phantoms(rng, law)
    a = _run(spec.law_id, aux, x, 1.0, nb)
    x2 = x.copy()
    x2[3:6] += rng.uniform(-5, 5, 3)
    b = _run(spec.law_id, aux, x2, 1.0, nb)
    assert a.thrust_n == b.thrust_n
    np.testing.assert_array_equal(a.torque_frd_nm, b.torque_frd_nm)


@pytest.mark.parametrize("law", list(LAWS))
def test_no_nan_on_wide_random_states(law, rng):
    spec = LAWS[law]
    for _ in range(30):
        q = rng.standard_normal(4)
        x = initial_state(rng.uniform(-100, 100, 3), rng.uniform(-20, 20, 3), q / np.linalg.norm(q),
                          rng.uniform(-5, 5, 3))
        aux = AuxState(*[rng.uniform(-50, 50, 3) for _ in range(8)])
        out = _run(spec.law_id, aux, x, float(rng.uniform(0, 100)), _phantoms(rng, law))
        assert np.isfinite(out.thrust_n) and np.all(np.isfinite(out.torque_frd_nm))
        assert all(np.all(np.isfinite(v)) for v in out.aux_rate)


@pytest.mark.parametrize("law", list(LAWS))
def test_quaternion_sign(law, rng):
    """Q and -Q are one attitude: thrust, F, Q_d and omega_d never depend on the sign.

    The torque does: the document's laws feed back q~ and eta~ continuously, so eta~ = -1 is a
    second (unstable) equilibrium, the "almost global" of Section 2.4. With the plain beta (5.51)
    the torque is still the same at Q = +-Q_d when omega~ = 0; the compensating beta (5.14) holds
    S(qbar) with qbar_3 = -eta~ and differs there unless the translational error vanishes.
    """
    spec = LAWS[law]
    x = _state(rng)
    aux = _aux(rng, law, x)
    nb = _phantoms(rng, law)
    a = _run(spec.law_id, aux, x, 1.0, nb)
    x2 = x.copy()
    x2[6:10] *= -1.0
    b = _run(spec.law_id, aux, x2, 1.0, nb)
    assert a.thrust_n == pytest.approx(b.thrust_n, rel=1e-12)
    for f in ("force_ned_m_s2", "quat_d_xyzw", "rate_d_frd_rad_s"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-12)
    if spec.beta == "plain":
        torques = []
        for sign in (1.0, -1.0):
            x3 = x.copy()
            x3[6:10] = sign * a.quat_d_xyzw
            x3[10:13] = a.rate_d_frd_rad_s  # omega~ = omega - R(Q~) omega_d = 0
            o = _run(spec.law_id, aux, x3, 1.0, nb)
            err = np.asarray(quat_mul(quat_inv(o.quat_d_xyzw), x3[6:10]))
            assert np.linalg.norm(err[:3]) < 1e-12
            torques.append(o.torque_frd_nm)
        np.testing.assert_allclose(torques[0], torques[1], atol=1e-9)
