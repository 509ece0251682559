"""Delay lines return x_j(t - tau(t)) by interpolation, for constant and time-varying tau."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.delay_line import DelayLine, DelaySpec


def _signal(t):
    return np.array([math.sin(t), 2 * t, math.cos(3 * t)])


def test_constant_delay_interpolates_between_samples():
    line = DelayLine(3, horizon_s=1.0)
    spec = DelaySpec("constant", 0.155)
    for k in range(1000):
        t = 0.01 * k
        line.push(t, _signal(t))
        if t > 0.2:
            got = line.delayed(t, spec)
            np.testing.assert_allclose(got, _signal(t - 0.155), atol=2e-4)  # linear interp, 10 ms samples
            assert got[1] == pytest.approx(2 * (t - 0.155), abs=1e-12)  # exact on a linear signal
    assert line.starved == 0
    assert len(line) <= 1.0 / 0.01 + 3  # bounded memory


def test_time_varying_delay_of_theorem_6_2():
    spec = DelaySpec("abs_sine", 0.2, 0.5)
    assert spec.bound_s() == 0.2 and spec.rate_bound() == pytest.approx(0.1)
    line = DelayLine(3, horizon_s=0.5)
    for k in range(2000):
        t = 0.001 * k
        line.push(t, _signal(t))
        tau = 0.2 * abs(math.sin(0.5 * t))
        np.testing.assert_allclose(line.delayed(t, spec), _signal(max(0.0, t - tau)), atol=1e-5)


def test_before_first_sample_holds_the_first_and_starvation_is_counted():
    line = DelayLine(1, 1.0)
    assert line.sample(0.0) is None
    line.push(1.0, np.array([5.0]))
    assert line.sample(0.2)[0] == 5.0  # initial function: constant
    line.push(2.0, np.array([7.0]))
    assert line.sample(2.5)[0] == 7.0 and line.starved == 1


def test_out_of_order_duplicates_and_stale_samples():
    line = DelayLine(1, horizon_s=0.5)
    line.push(0.0, np.array([0.0]))
    line.push(0.2, np.array([2.0]))
    assert line.push(0.1, np.array([1.0]))  # late but inside the horizon: placed by stamp
    assert line.sample(0.15)[0] == pytest.approx(1.5)
    assert not line.push(0.1, np.array([9.0]))  # duplicate stamp
    line.push(2.0, np.array([20.0]))
    assert not line.push(0.3, np.array([3.0]))  # older than the horizon
    assert not line.push(float("nan"), np.array([3.0]))
    assert line.dropped_stale == 3


def test_periodic_spec_and_validation():
    spec = DelaySpec("periodic", offset_s=0.1, harmonics=((0.05, 2.0, 0.0),))
    assert spec(math.pi / 4) == pytest.approx(0.15)
    assert spec.bound_s() == pytest.approx(0.15)
    with pytest.raises(ValueError):
        DelaySpec("constant", -0.1)
    with pytest.raises(ValueError):
        DelaySpec("gaussian", 0.1)


def test_newest_cutoff_ignores_later_samples():
    line = DelayLine(1, 1.0, extrapolate_s=0.05)
    for k in range(10):
        line.push(0.01 * k, np.array([float(k)]))
    assert line.sample(0.045)[0] == pytest.approx(4.5)
    # as if only the samples up to 0.05 s had arrived: interpolate inside, predict past them
    assert line.sample(0.045, newest_s=0.05)[0] == pytest.approx(4.5)
    assert line.sample(0.07, newest_s=0.05)[0] == pytest.approx(7.0)  # linear prediction from 4, 5
    assert line.sample(0.2, newest_s=0.05)[0] == pytest.approx(5.0)  # beyond 50 ms: held
    assert line.sample(0.0, newest_s=-1.0)[0] == 0.0
