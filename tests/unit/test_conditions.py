"""Each condition checker on a case that passes and one that fails, with the deciding numbers."""

from __future__ import annotations

import math

import numpy as np

from autopilot.control import conditions as c
from autopilot.control.reference import HarmonicReference

G = 9.8


def test_assumption_4_1():
    ref = HarmonicReference.thesis_ch5()
    ok = c.check_assumption_4_1(ref, 1.5 + 1.5, G)
    assert ok.passed and "c" in ok.values["cases_met"] and "d" in ok.values["cases_met"]
    bad = c.check_assumption_4_1(ref, 6.0 + 5.0, G)  # the classical law with Table 5.1's Thm 5.1 gains
    assert not bad.passed and "no case holds" in bad.detail
    # vertical acceleration eats into case (c): |a_d3| = 3 leaves g - 3 = 6.8
    climb = HarmonicReference(amp=np.array([0, 0, 3.0]), omega=np.array([0, 0, 1.0]))
    assert c.check_assumption_4_1(climb, 6.5, G).passed
    assert not c.check_assumption_4_1(climb, 7.0, G).passed


def test_delta_d_is_exact_for_the_document_reference():
    # a_d = (0.1 cos 0.1t, -0.05 sin 0.1t, 0): sup |a_d| = 0.1
    assert math.isclose(HarmonicReference.thesis_ch5().acc_sup_norm(), 0.1, rel_tol=1e-12)
    # thrust bound (5.26) of Theorem 5.1: 3 (9.8 + 0.1 + sqrt3 * 3) = 45.29 N
    assert math.isclose(c.thrust_bound_n(3.0, G, 0.1, 3.0), 3 * (9.9 + 3 * math.sqrt(3)), rel_tol=1e-12)


def test_thrust_bound():
    assert c.check_thrust_bound(45.3, 60.0).passed
    v = c.check_thrust_bound(45.3, 40.0)
    assert not v.passed and "45.30 N > max thrust 40.00 N" in v.detail


def test_6_13():
    assert c.check_6_13(1.5, 1.5, G).passed
    assert not c.check_6_13(3.0, 3.0, G).passed  # sqrt3 * 6 = 10.4 > 9.8


def test_delay_condition_6_14():
    # Theorem 6.1 setup: k_v = 3, vehicle 2 has three links of 0.5, tau = 0.3
    v = c.check_delay_condition(3.0, 1.5, 0.3)
    assert v.passed and math.isclose(v.values["k_z"], 3 - 0.45) and math.isclose(v.values["max_tau_s"], 2.0)
    bad = c.check_delay_condition(3.0, 1.5, 2.5)
    assert not bad.passed and bad.values["k_z"] < 0
    # eps = tau is the best choice: no other eps gives a larger k_z
    for eps in (0.05, 0.2, 0.5, 1.0):
        assert 3 - 0.5 * 1.5 * (eps + 0.09 / eps) <= v.values["k_z"] + 1e-12


def test_observer_gains_5_38():
    c_ = 9.8 + 0.1 + math.sqrt(3) * 1.6  # T_b/m for Table 5.1's Theorem 5.2 gains
    ok = c.check_observer_gains(4.0, 2.0, 100.0, 30.0, c_, "(5.38)")
    assert ok.passed
    s1, s2 = ok.values["sigma_1"], ok.values["sigma_2"]
    assert 4 - 2 > s1 * c_ and 2**3 > s2 * c_ and 3000 > c_ * (1 / s1 + 16 / s2)  # the witness satisfies (5.38)
    assert not c.check_observer_gains(1.5, 0.8, 20.0, 20.0, c_, "(5.38)").passed
    assert not c.check_observer_gains(1.0, 2.0, 1e6, 1e6, c_, "(5.38)").passed  # needs L_p > L_v


def test_connected():
    assert c.check_connected(4, [(0, 1), (0, 2), (1, 2), (1, 3)]).passed
    v = c.check_connected(4, [(0, 1), (2, 3)])
    assert not v.passed and v.values["groups"] == [[0, 1], [2, 3]]


def test_offsets():
    slots = np.array([[2, 2, 0], [-2, 2, 0], [-2, -2, 0], [2, -2, 0.0]])
    pairs = {(i, j): slots[i] - slots[j] for i, j in [(0, 1), (0, 2), (1, 2), (1, 3)]}
    v, s = c.check_offsets(4, pairs)
    assert v.passed
    np.testing.assert_allclose(s - s[0], slots - slots[0])
    bad = dict(pairs)
    bad[(1, 2)] = bad[(1, 2)] + np.array([0.5, 0, 0])
    v, s = c.check_offsets(4, bad)
    assert not v.passed and s is None and "cycle" in v.detail and math.isclose(v.values["mismatch_m"], 0.5)
    anti = dict(pairs)
    anti[(1, 0)] = pairs[(0, 1)]  # should be -delta_01
    v, _ = c.check_offsets(4, anti)
    assert not v.passed and "-delta_ji" in v.detail


def test_loop_rate():
    j = np.array([0.13, 0.13, 0.04])
    # Table 6.2 (k_Omega = 80) at 1 kHz with a plain zero-order hold: k dt/J_z = 2, refused
    v = c.check_loop_rate(80, 80, 50, j, 1000, matched=False)
    assert not v.passed and "k_Omega dt / J_z = 2.000" in v.detail
    assert c.check_loop_rate(80, 80, 50, j, 1000, matched=True).passed
    assert c.check_loop_rate(80, 80, 50, j, 4000, matched=False).passed
    assert c.check_loop_rate(20, 20, 20, j, 1000, matched=False).passed  # Theorem 5.1: 0.5
    # the same loop sampled four times faster is stable; matched gains tend to k_Omega as dt -> 0
    assert c.attitude_loop_radius(80, 80, 50, 0.04, 0.001) > 1.0 > c.attitude_loop_radius(80, 80, 50, 0.04, 0.00025)
    np.testing.assert_allclose(c.matched_rate_gain(80, j, 1e-7), 80, rtol=2e-4)
    assert np.all(c.matched_rate_gain(80, j, 1e-3) < 80)
