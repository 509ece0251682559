"""Formation-bus packets and the receiver-side link emulation (no network needed here)."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.delay_line import DelaySpec
from autopilot.scenario import LinkEmulation
from autopilot.swarm.bus import Neighbour
from autopilot.swarm.emulation import LinkEmulator
from autopilot.swarm.packet import MAX_ABS_VALUE, BusFormatError, decode, encode, parse, plausible


def test_packet_round_trip_and_malformed():
    ts = np.array([1.0, 1.001, 1.002])
    vals = np.arange(18.0).reshape(3, 6)
    p = decode(encode(6, 0xDEADBEEF, 3, 42, 123.5, ts, vals))
    assert (p.sysid, p.law_id, p.law_version, p.seq, p.wall_t) == (3, 6, 0xDEADBEEF, 42, 123.5)
    np.testing.assert_array_equal(p.sim_t, ts)
    np.testing.assert_array_equal(p.values, vals)
    buf = encode(6, 1, 3, 42, 123.5, ts, vals)
    for bad in (b"", buf[:-1], b"\x09" + buf[1:]):
        with pytest.raises(BusFormatError):
            decode(bad)


def test_plausibility_of_parsed_samples():
    law, version, sysid, seq, wall, k, d, f = parse(encode(6, 9, 3, 7, 1.5, np.array([0.0, 0.01]), np.ones((2, 3))))
    assert (law, version, sysid, seq, wall, k, d) == (6, 9, 3, 7, 1.5, 2, 3) and f == (0.0, 1, 1, 1, 0.01, 1, 1, 1)
    assert plausible(f[0::4], (f[1:4], f[5:8]))
    for bad in (float("nan"), float("inf"), -float("inf"), 2 * MAX_ABS_VALUE, -2 * MAX_ABS_VALUE):
        assert not plausible((0.0,), ((1.0, bad, 2.0),)), bad
    assert not plausible((float("nan"),), ((1.0,),)) and not plausible((float("inf"),), ((1.0,),))
    assert plausible((1e7,), ((MAX_ABS_VALUE, -MAX_ABS_VALUE),))  # a long run's stamps are not values


def _feed(emu: LinkEmulation, n: int = 20000) -> Neighbour:
    nb = Neighbour(2, 1, emu, horizon_s=1000.0, rng=np.random.default_rng(5))
    for k in range(n):
        t = 0.01 * k
        nb.accept(decode(encode(1, 1, 2, k, 0.0, np.array([t]), np.array([[t]]))), now_wall=0.0, speed=1.0)
    return nb


def test_independent_and_bursty_loss():
    nb = _feed(LinkEmulation(loss=0.3))
    assert nb.stats.lost_emulated / 20000 == pytest.approx(0.3, abs=0.02)
    # bursty: the same long-run fraction, lost in runs of 80 ms on average (8 packets at 100 Hz)
    bursty = _feed(LinkEmulation(loss=0.2, burst_s=0.08))
    assert bursty.stats.lost_emulated / 20000 == pytest.approx(0.2, abs=0.04)
    assert bursty.stats.received + bursty.stats.lost_emulated == 20000
    assert bursty.newest_raw == pytest.approx(0.01 * 19999)  # lost packets still count as delivered
    stamps = bursty.line.stamps
    gaps = np.diff(stamps)
    runs = np.round(gaps[gaps > 0.015] / 0.01) - 1  # lost packets per gap
    assert runs.mean() == pytest.approx(8.0, rel=0.25)


def test_loss_statistics_do_not_depend_on_the_packet_rate():
    # the chain runs in simulation time: 1 kHz and 50 Hz packets see the same loss fraction and burst time
    for period in (0.001, 0.02):
        em = LinkEmulator(LinkEmulation(loss=0.1, burst_s=0.05), np.random.default_rng(3))
        n = int(400.0 / period)
        lost = np.array([em.admit(k * period, k * period) is None for k in range(n)])
        assert lost.mean() == pytest.approx(0.1, abs=0.025)
        edges = np.flatnonzero(np.diff(lost.astype(int)) == 1)
        burst_s = lost.sum() * period / max(1, len(edges))
        assert burst_s == pytest.approx(0.05 + (period if period > 0.01 else 0), rel=0.3)


def test_jitter_is_bounded_and_in_order():
    em = LinkEmulator(LinkEmulation(jitter_s=0.03), np.random.default_rng(1))
    arrivals = []
    for k in range(5000):
        t0, t1 = 0.01 * k, 0.01 * k + 0.008  # packets of samples 8 ms long, 10 ms apart
        shift = em.admit(t0, t1)
        assert 0.0 <= shift <= 0.03 + 1e-6
        arrivals += [t0 + shift, t1 + shift]
    assert np.all(np.diff(arrivals) > 0)


def test_link_emulation_refuses_bad_numbers():
    for kw in ({"loss": 1.0}, {"loss": -0.1}, {"jitter_s": -1.0}, {"burst_s": float("nan")}):
        with pytest.raises(ValueError):
            LinkEmulation(**kw)


def test_jitter_delays_the_stamps_and_late_samples_are_counted():
    nb = _feed(LinkEmulation(delay=DelaySpec("constant", 0.05), jitter_s=0.02), n=200)
    stamps = nb.line.stamps
    original = 0.01 * np.arange(200)
    assert len(stamps) == 200 and nb.stats.late == 0
    # each sample is held back by a uniform extra delay in [0, 20 ms]: 10 ms on average
    assert stamps.mean() - original.mean() == pytest.approx(0.01, abs=0.002)
    assert stamps.min() >= 0.0 and stamps.max() <= original.max() + 0.02
    late = Neighbour(2, 1, LinkEmulation(delay=DelaySpec("constant", 0.001)), 1.0, np.random.default_rng(0))
    late.accept(decode(encode(1, 1, 2, 1, 0.0, np.array([2.0]), np.array([[0.0]]))), now_wall=0.01, speed=1.0)
    assert late.stats.late == 1  # 10 ms of transport for a 1 ms target delay


def test_lockstep_messages_are_sealed_with_the_swarms_key():
    from autopilot.swarm import lockstep
    from autopilot.swarm.auth import Secret

    key = Secret.from_passphrase("swarm")
    go = lockstep.encode_go(7, 0.14, key)
    assert lockstep.decode_go(go, key) == (7, 0.14)
    for bad in (lockstep.encode_go(7, 0.14), lockstep.encode_go(7, 0.14, Secret.from_passphrase("other")),
                go[:-1] + bytes([go[-1] ^ 1])):
        with pytest.raises(lockstep.ClockFormatError, match="refused"):
            lockstep.decode_go(bad, key)
    assert lockstep.decode_done(lockstep.encode_done(3, 2, key), key) == (3, 2)
    with pytest.raises(lockstep.ClockFormatError):
        lockstep.decode_done(lockstep.encode_done(3, 2), key)
