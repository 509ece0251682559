"""The reference generator keeps every derivative the tracking law needs bounded (Assumption 4.1)."""

from __future__ import annotations

import numpy as np

from autopilot.control.reference import K_JERK, REF_OVERSHOOT, generator_step


def test_bounds_hold_along_random_targets(rng):
    lim = dict(vel_xy=5.0, vel_up=2.0, vel_down=1.5, acc_max=2.5, jerk_max=6.0)
    ref = np.zeros((5, 3))
    worst = np.zeros(5)
    dt = 0.002
    for k in range(20000):
        if k % 2500 == 0:
            target = rng.uniform(-60, 60, 3)
            target[2] = rng.uniform(-40, 0)
        ref = generator_step(ref, dt, *lim.values(), target, np.zeros(3))
        worst = np.maximum(worst, np.abs(ref).max(axis=1))
        assert np.hypot(ref[1, 0], ref[1, 1]) <= 5.0 * 1.02
        assert -2.0 * 1.02 <= ref[1, 2] <= 1.5 * 1.02
    assert worst[2] <= 2.5 * REF_OVERSHOOT and worst[3] <= 6.0 * REF_OVERSHOOT and worst[4] <= 4 * 6.0 * K_JERK + 1e-9
    # it arrives: the last target is reached at rest
    for _ in range(20000):
        ref = generator_step(ref, dt, *lim.values(), target, np.zeros(3))
    np.testing.assert_allclose(ref[0], target, atol=1e-3)
    assert np.abs(ref[1:]).max() < 1e-3


def test_velocity_target_and_nan_position_axes():
    ref = np.zeros((5, 3))
    for _ in range(5000):
        ref = generator_step(ref, 0.002, 5.0, 2.0, 1.5, 2.5, 6.0, np.array([3.0, np.nan, np.nan]),
                             np.array([0.0, 1.0, 0.7]))
    assert abs(ref[0, 0] - 3.0) < 1e-3  # position held on north
    np.testing.assert_allclose(ref[1, 1:], [1.0, 0.7], atol=1e-6)  # velocity on east and down
