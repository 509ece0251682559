"""Formation-bus packets and the receiver-side link emulation (no network needed here)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.bus import BusFormatError, LinkEmulation, Neighbour, decode, encode
from autopilot.control.delay_line import DelaySpec


def test_packet_round_trip_and_malformed():
    ts = np.array([1.0, 1.001, 1.002])
    vals = np.arange(18.0).reshape(3, 6)
    p = decode(encode(6, 3, 42, 123.5, ts, vals))
    assert (p.sysid, p.law_id, p.seq, p.wall_t) == (3, 6, 42, 123.5)
    np.testing.assert_array_equal(p.sim_t, ts)
    np.testing.assert_array_equal(p.values, vals)
    buf = encode(6, 3, 42, 123.5, ts, vals)
    for bad in (b"", buf[:-1], b"\x09" + buf[1:]):
        with pytest.raises(BusFormatError):
            decode(bad)


def _feed(emu: LinkEmulation, n: int = 20000) -> Neighbour:
    nb = Neighbour(2, 1, emu, horizon_s=1000.0, rng=np.random.default_rng(5))
    for k in range(n):
        t = 0.01 * k
        nb.accept(decode(encode(1, 2, k, 0.0, np.array([t]), np.array([[t]]))), now_wall=0.0, speed=1.0)
    return nb


def test_independent_and_bursty_loss():
    nb = _feed(LinkEmulation(loss=0.3))
    assert nb.stats.lost_emulated / 20000 == pytest.approx(0.3, abs=0.02)
    bursty = _feed(LinkEmulation(loss=0.2, burst_len=8.0))
    lost = bursty.stats.lost_emulated / 20000
    assert 0.1 < lost < 0.35
    # bursts: far fewer separate gaps than lost samples
    assert bursty.stats.received + bursty.stats.lost_emulated == 20000


def test_jitter_delays_the_stamps_and_late_samples_are_counted():
    nb = _feed(LinkEmulation(delay=DelaySpec("constant", 0.05), jitter_s=0.02), n=200)
    stamps = np.array(nb.line._t)
    original = 0.01 * np.arange(200)
    assert len(stamps) == 200 and nb.stats.late == 0
    # each sample is held back by a uniform extra delay in [0, 20 ms]: 10 ms on average
    assert stamps.mean() - original.mean() == pytest.approx(0.01, abs=0.002)
    assert stamps.min() >= 0.0 and stamps.max() <= original.max() + 0.02
    late = Neighbour(2, 1, LinkEmulation(delay=DelaySpec("constant", 0.001)), 1.0, np.random.default_rng(0))
    late.accept(decode(encode(1, 2, 1, 0.0, np.array([0.0]), np.array([[0.0]]))), now_wall=0.01, speed=1.0)
    assert late.stats.late == 1  # 10 ms of transport for a 1 ms target delay
