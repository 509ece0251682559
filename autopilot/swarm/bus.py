"""Formation bus over Eclipse Zenoh: what each vehicle publishes for its neighbours, and the
emulated communication delays of Chapter 6.

Key space: ``sitl/{swarm}/{formation}/state/{sysid}``. Each vehicle publishes, at the formation
rate, exactly its law's exchanged variables (``LawSpec.msg_fields``) in a compact versioned binary
sample stamped with simulation time and a sequence number; it subscribes to its neighbours' keys
only. Received samples go through one :class:`DelayLine` per neighbour, so the law reads
``x_j(t - tau_ij(t))`` in simulation time whatever the transport added; the transport latency is
measured, and a sample whose transport took longer than its target delay is counted late.

Emulation per link direction (receiver side, seeded per link): see :mod:`autopilot.swarm.emulation`
(delay, in-order jitter, independent or bursty loss); the runner applies the same.
Bad samples (unparseable, wrong version or law, a sender outside
the formation, non-finite or physically impossible values) are counted and dropped.

Zenoh runs embedded in peer mode on loopback by default: explicit ``tcp/127.0.0.1:PORT``
endpoints, multicast and gossip scouting off.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from autopilot.control.delay_line import DelayLine
from autopilot.scenario import LinkEmulation
from autopilot.swarm.auth import BusAuthError, Secret
from autopilot.swarm.credentials import BusCredentials, vehicle_identity
from autopilot.swarm.emulation import LinkEmulator, link_rng
from autopilot.swarm.packet import BusFormatError, Packet, encode, parse_body, plausible_body

BUS_BASE_PORT = 7447
# log-spaced bins (ms) of the latency histogram in loop_stats.json, poolable over vehicles
LATENCY_BINS_MS = np.concatenate([[0.0], np.logspace(-2, 3, 201)])
LATENCY_FROM_S = 1.0  # transport latency statistics start at this sim time (s)
EXTRAPOLATE_S = 0.05  # longest linear prediction past the newest sample (s of sim time)
# a sample stamped further ahead of the receiver's sim time is refused: the swarm shares one clock
# from its epoch, and a vehicle more than a second ahead of another is not a state to follow
FUTURE_BOUND_S = 1.0
FUTURE_WALL_S = 5.0  # a packet sent (sender's clock) further ahead of its reception: refused (hosts' clocks differ)


def wake(fd: int) -> None:
    """One byte into a non-blocking self-pipe, so that a select() on its other end returns."""
    try:
        os.write(fd, b"\0")
    except (BlockingIOError, OSError):
        pass  # full: the reader has wake-ups pending anyway


# Zenoh's default is six runtime threads per process (rx 2, tx, app, acc, net); a swarm of vehicles on
# a few cores schedules better with three. rx and tx stay apart: with one thread for both, a put
# waiting for queue space while the receive task waits for the GIL stalled client sessions.
ZENOH_RUNTIME = ("(rx: (worker_threads: 1), tx: (worker_threads: 1), app: (worker_threads: 1), "
                 "acc: (handover: app), net: (handover: app))")


def zenoh_config(listen: list[str], connect: list[str], mode: str = "peer", credentials=None):
    """A zenoh configuration on exactly these endpoints (no multicast, no gossip). Also sets this
    process's zenoh runtime threads (ZENOH_RUNTIME, unless the environment says otherwise): zenoh
    reads them when it opens the process's first session, which follows this call.
    ``credentials``: an autopilot.swarm.credentials.BusCredentials (user/password, TLS, the router's
    access control)."""
    os.environ.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    if credentials is not None:
        credentials.apply(c, listen, connect)
    return c


def session_key(listen: list[str], connect: list[str], mode: str, credentials_dir: Path | None) -> tuple:
    """What a bus's zenoh session is made of (two buses with the same key may share one)."""
    return (tuple(listen), tuple(connect), mode, None if credentials_dir is None else str(credentials_dir))


@dataclass
class NeighbourStats:
    received: int = 0
    lost_emulated: int = 0
    late: int = 0
    dropped_bad: int = 0
    last_rx_wall: float = -math.inf
    latency_ms: deque = field(default_factory=lambda: deque(maxlen=5000))


class Neighbour:
    """One neighbour's incoming samples: emulation, delay line, statistics."""

    def __init__(self, sysid: int, msg_dim: int, emu: LinkEmulation, horizon_s: float, rng: np.random.Generator,
                 extrapolate_s: float = EXTRAPOLATE_S):
        self.sysid = sysid
        self.msg_dim = msg_dim
        self.emu = emu
        # a link whose target delay is below what the transport can give is predicted a little
        self.line = DelayLine(msg_dim, horizon_s, extrapolate_s=extrapolate_s)
        self.stats = NeighbourStats()
        self.emulator = LinkEmulator(emu, rng)
        self.newest_raw = -math.inf  # newest stamp the transport delivered, lost or not (lockstep)

    def accept(self, s: Packet, now_wall: float, speed: float) -> None:
        self.receive(s.wall_t, np.column_stack((s.sim_t, s.values)), now_wall, speed)

    def receive(self, wall_t: float, samples: np.ndarray, now_wall: float, speed: float) -> None:
        """A packet's samples (k, 1 + d: sim s, then the values) sent at wall_t, received at now_wall."""
        st = self.stats
        st.last_rx_wall = now_wall  # the transport delivered: the neighbour is alive
        t_last = float(samples[-1, 0])
        if t_last > self.newest_raw:
            self.newest_raw = t_last
        shift = self.emulator.admit(float(samples[0, 0]), t_last)
        if shift is None:
            st.lost_emulated += 1
            return
        latency = now_wall - wall_t
        if latency < 0.0:
            latency = 0.0
        if t_last >= LATENCY_FROM_S:  # steady state: not the swarm's start-up
            st.latency_ms.append(latency * 1000.0)
        # late: the transport took longer than the delay the law asks for (hellos sent while waiting
        # for the start, stamped 0, are not law samples)
        if t_last > 0.0 and latency * speed > self.emu.delay(t_last) + shift:
            st.late += 1
        # the jitter is applied by stamping the packet's samples later in simulation time
        self.line.push_many(samples, shift)
        st.received += 1

    def delayed_many(self, ts_sim: np.ndarray, newest_s: float = math.inf) -> np.ndarray | None:
        """x_j(t - tau_ij(t)) at each of ts_sim (n,): (n, d); None before the first sample."""
        return self.line.delayed_many(ts_sim, self.emu.delay, newest_s)

    @property
    def newest(self) -> float:
        return self.line.newest_time


class FormationBus:
    """The vehicle's zenoh session: one publisher, one subscriber per neighbour.

    Callbacks run on zenoh threads; they only decode and queue. The vehicle loop calls
    :meth:`drain` to move queued samples into the delay lines (one thread touches them).
    """

    def __init__(
        self, swarm: str, formation: str, sysid: int, law_id: int, msg_dim: int,
        neighbours: dict[int, LinkEmulation], listen: list[str], connect: list[str], horizon_s: float,
        seed: int = 0, mode: str = "peer", key: Secret | None = None, credentials_dir: Path | None = None,
        extrapolate_s: float = EXTRAPOLATE_S, law_version: int = 0, session=None,
    ) -> None:
        """``session``: a zenoh session to declare on, one :meth:`release` gave back (its endpoints,
        mode and credentials those of :func:`session_key`): a new formation on the same endpoints
        then needs no new session, whose open waits out the connects to peers that are reopening
        theirs at the same moment (0.6 s of a 16-vehicle upload's commit).
        ``law_version``: this vehicle's version of the law's code
        (autopilot.control.laws.law_version); packets of the law at another version are refused
        (``rx_other_version``). ``key``: the swarm's key; every packet then carries its MAC and packets without a valid
        one are refused (``rx_unauth``). ``credentials_dir``: the swarm's credentials directory
        (autopilot.swarm.credentials): this vehicle authenticates to the router as vehicle-SYSID.
        ``extrapolate_s``: how far past a neighbour's newest sample its values are predicted
        linearly (0: held)."""
        import zenoh

        self.prefix = f"sitl/{swarm}/{formation}/state"
        self.sysid = sysid
        self.law_id = law_id
        self.law_version = law_version
        self.msg_dim = msg_dim
        self.seq = 0
        self.neighbours = {j: Neighbour(j, msg_dim, emu, horizon_s, link_rng(seed, sysid, j), extrapolate_s)
                           for j, emu in neighbours.items()}
        self.rx_bad = 0  # unparseable or wrong schema
        self.rx_foreign = 0  # from a vehicle that is not our neighbour in this formation
        self.rx_invalid = 0  # non-finite or impossible values, or the wrong law
        self.rx_other_version = 0  # this law, at another version of its code (another source)
        self.other_versions: dict[int, int] = {}  # sender -> the version it flies, when not ours
        self.rx_unauth = 0  # no valid MAC under the swarm's key
        self.rx_replay = 0  # not newer (sender's wall clock) than the sender's last packet
        self.rx_future = 0  # stamped more than FUTURE_BOUND_S of sim time ahead of this vehicle
        self.key = key
        self._last_wall: dict[int, float] = {}
        self._queue: deque = deque()
        self.wakeup_fd: int | None = None  # a pipe written on every sample (lockstep waits on it)
        creds = None if credentials_dir is None else BusCredentials(credentials_dir, vehicle_identity(sysid))
        self.session_key = session_key(listen, connect, mode, credentials_dir)
        self.session = session if session is not None else zenoh.open(zenoh_config(listen, connect, mode, creds))
        self.publisher = self.session.declare_publisher(
            f"{self.prefix}/{sysid}", congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        # keep references: an undeclared subscriber stops delivering. The callback runs on zenoh's
        # receive thread (indirect=False): by default zenoh-python hands every sample to one more
        # Python thread per subscriber, a wake-up per packet that a swarm sharing two cores pays in
        # tail latency (16 vehicles, with the GCS link at PX4's rates: p99 about 30 % lower). The
        # callback only queues, and put()
        # releases the GIL, so the receive thread is never held long (a two-process flood with
        # BLOCK congestion control and slow callbacks ran without a stall).
        self.subscribers = [
            self.session.declare_subscriber(f"{self.prefix}/{j}", zenoh.handlers.Callback(self._on_sample_from(j),
                                                                                          indirect=False))
            for j in self.neighbours]

    def _on_sample_from(self, key_sysid: int):
        """The callback of the subscriber to neighbour key_sysid's key."""

        def on_sample(sample) -> None:
            # zenoh's receive thread: keep it short; the reception time first
            t_rx = time.time()
            self._queue.append((sample.payload.to_bytes(), key_sysid, t_rx))
            if self.wakeup_fd is not None:
                wake(self.wakeup_fd)

        return on_sample

    def inject(self, payload: bytes, key: str) -> None:
        """Deliver a raw payload as if it had come from the bus on ``key`` (tests of the validation path)."""
        tail = key.rsplit("/", 1)[-1]
        self._queue.append((payload, int(tail) if key.startswith(self.prefix + "/") and tail.isdigit() else -1,
                            time.time()))

    def publish(self, sim_t: np.ndarray, values: np.ndarray) -> None:
        """Send k samples (stamps (k,), values (k, d)) in one packet."""
        self.seq += 1
        buf = encode(self.law_id, self.law_version, self.sysid, self.seq, time.time(), sim_t, values)
        self.publisher.put(buf if self.key is None else self.key.seal(buf))

    def drain(self, speed: float, now_sim: float = math.inf) -> int:
        """Validate queued samples and push them into the delay lines; returns how many were kept.
        In order: the swarm's MAC (with a key), the schema, the sender (a neighbour, under its own
        key expression), newer than its last packet, the law and its version, the values (finite, physically
        possible), stamps no more than FUTURE_BOUND_S ahead of ``now_sim`` (this vehicle's sim time)
        and a send time no more than FUTURE_WALL_S ahead of its reception: one far-future packet
        would otherwise make every genuine one after it look stale or replayed."""
        kept = 0
        q = self._queue
        key = self.key
        while q:
            payload, key_sysid, t_rx = q.popleft()
            if key is not None:
                try:
                    payload = key.open(payload)
                except BusAuthError:
                    self.rx_unauth += 1
                    continue
            try:
                law_id, law_version, sysid, _seq, wall_t, k, d, body = parse_body(payload)
            except BusFormatError:
                self.rx_bad += 1
                continue
            nb = self.neighbours.get(sysid)
            if nb is None or sysid != key_sysid:  # not a neighbour, or published under another's key
                self.rx_foreign += 1
                continue
            if law_id == self.law_id and law_version != self.law_version:
                self.rx_other_version += 1
                self.other_versions[sysid] = law_version
                nb.stats.dropped_bad += 1
                continue
            if law_id != self.law_id or d != self.msg_dim or not plausible_body(body):
                self.rx_invalid += 1
                nb.stats.dropped_bad += 1
                continue
            if body[-1, 0] > now_sim + FUTURE_BOUND_S or wall_t > t_rx + FUTURE_WALL_S:
                self.rx_future += 1
                nb.stats.dropped_bad += 1
                continue
            if not wall_t > self._last_wall.get(sysid, -math.inf):
                self.rx_replay += 1
                continue
            self._last_wall[sysid] = wall_t
            nb.receive(wall_t, body, t_rx, speed)
            kept += 1
        return kept

    def latency_percentiles(self, recent: int | None = None) -> dict[str, float]:
        """p50/p99/max (ms) of the received samples' transport latency (the last ``recent`` per
        neighbour, or all kept), with the histogram over LATENCY_BINS_MS when all are asked for."""
        if recent is not None:
            lat = [x for nb in self.neighbours.values() for x in list(nb.stats.latency_ms)[-recent:]]
            if not lat:
                return {}
            a = np.array(lat)
            return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "n": len(lat)}
        lat = [x for nb in self.neighbours.values() for x in nb.stats.latency_ms]
        if not lat:
            return {}
        a = np.array(lat)
        counts, _ = np.histogram(a, LATENCY_BINS_MS)
        return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "n": len(lat),
                "max_ms": float(a.max()), "histogram": counts.tolist()}

    def same_endpoints(self, listen: list[str], connect: list[str], mode: str, credentials_dir: Path | None) -> bool:
        """A bus on these would be on this one's session (:meth:`release`, ``session=``)."""
        return self.session is not None and self.session_key == session_key(listen, connect, mode, credentials_dir)

    def release(self):
        """Undeclare this bus's publisher and subscribers and give its session back, open (for the
        next formation's bus: ``session=``); this bus then neither sends nor receives."""
        for entity in [self.publisher, *self.subscribers]:
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - an entity the session has already dropped
                pass
        self.subscribers = []
        self._queue.clear()
        session, self.session = self.session, None
        return session

    def close(self) -> None:
        if self.session is None:  # released
            return
        try:
            self.session.close()
        except Exception:
            pass
