"""The formation member: this vehicle's place in a formation, as ArduPilot's ``AP_Follow`` owns its
target, its estimates and its messages.

It holds which law the vehicle flies (Theorem 5.1 / 5.2 / 6.1 / 6.2: the compiled kernels of
:mod:`autopilot.control.packed`), the vehicle's gains, its neighbours j with their weights k_ij and
offsets delta_ij = slot_i - slot_j (NED, m), and the bus session they speak on. It engages and leaves
the law, and runs its control periods: the neighbours' delayed values from the bus, the law and the
plant over the batch, the vehicle's own values published.

No I/O of its own: the bus session is opened through the injected ``open_bus`` (the vehicle hands
in :class:`autopilot.swarm.bus.FormationBus`), and the wall clock is passed in.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from autopilot.control import attitude_sync as sync
from autopilot.control.controllers import FormationController, SyncController
from autopilot.control.delay_line import warm_kernels as warm_delay_lines
from autopilot.control.laws import law_version
from autopilot.control.mixer import Mixer, ideal
from autopilot.control.packed import exchange_all, pack_gains
from autopilot.control.reference import SpinReference
from autopilot.control.types import Estimate
from autopilot.plant import Plant

# a link's state: nothing received yet since the law started, data in use, data too old (left out
# of the law: FORM_NB_STALE_T past the link's delay bound), nothing received for FORM_NB_LOST_T
WAITING, FRESH, STALE, LOST = "waiting", "fresh", "stale", "lost"
LATE_NOTE_PERIOD_S = 5.0  # a link whose samples arrive later than its delay is reported this often at most
LINKS_PERIOD_S = 0.05  # the links' states are updated this often (wall s): thresholds are 0.05 s and more
# a formation's batches of periods (wall s): a neighbour's samples reach the others a batch after
# their time, so a link's least delay allows batches of a fifth of it, between these two
BATCH_MIN_S = 0.002  # (a zero-delay link of Chapter 5: extrapolated over the batch, kept short)
BATCH_MAX_S = 0.02  # (the loop's longest batch: autopilot.clocks.WAKE_MAX_S)

Warn = Callable[[str], None]  # reports a warning to the ground station (STATUSTEXT)
# open_bus(swarm, scenario, vehicle_id, law_id, msg_dim, emulations {sysid: LinkEmulation}, listen,
# connect, horizon_s, seed, mode, key, credentials_dir, law_version) -> a bus session
# (autopilot.swarm.bus.FormationBus)
OpenBus = Callable[..., Any]


@dataclass
class FormationConfig:
    """The formation law this vehicle flies (from a scenario or an uploaded formation)."""

    law_id: int
    msg_dim: int
    gain_row: np.ndarray
    k_axis: np.ndarray
    dt_ctrl: float  # the formation law's control period (s)
    n_sub: int
    aux0: np.ndarray  # (AUX_ROWS, 3) initial law states
    aux_pos_rows: tuple[int, ...]  # rows of aux0 that start at the vehicle's position
    nb_sysids: list[int]
    nb_weight: np.ndarray  # (L,) k_ij
    nb_offset: np.ndarray  # (L, 3) delta_ij NED m
    t0: float = 0.0  # sim time at which the reference's t = 0
    active: bool = False


@dataclass
class AttitudeLinks:
    """What a rigid body's member holds besides :class:`FormationConfig` (Chapter 3): the second
    graph's weights, one auxiliary quaternion Q-bar_ij per link (the first approach integrates them),
    its place among each neighbour's neighbours (where its q^e_ji sits in their bus rows), the bus
    row's layout and the reference attitude. The links are in increasing neighbour id."""

    weight_d: np.ndarray  # (L,) k^d_ij
    link_qbar0: np.ndarray  # (4,) Q-bar_ij(0)
    link_qbar: np.ndarray  # (L, 4) Q-bar_ij now
    slots: np.ndarray  # (L,) this vehicle's index among neighbour j's neighbours (sorted ids)
    first_entry: int  # column of the first q^e_jk in a bus row (-1: none)
    max_torque_nm: float
    ref_params: np.ndarray  # (11,) SpinReference.packed()
    views: np.ndarray  # (L, 4) the latest attitude received from each neighbour


def attitude_links(scn, index: int) -> tuple[list[tuple[int, float, float]], AttitudeLinks, int]:
    """A rigid body's links in scenario ``scn`` (vehicle ``index``): ([(neighbour id, k^p, k^d)] in
    increasing id, its AttitudeLinks, the bus row's columns)."""
    ids = [v.vid for v in scn.vehicles]
    nbrs: dict[int, list[int]] = {vid: [] for vid in ids}
    rows = []
    me = ids[index]
    for lk in scn.links:
        a, b = ids[lk.i], ids[lk.j]
        nbrs[a].append(b)
        nbrs[b].append(a)
        if me in (a, b):
            rows.append((b if a == me else a, lk.weight, lk.weight_d))
    rows.sort()
    degree = max(len(v) for v in nbrs.values())
    dim, first = sync.bus_layout(scn.law.law_id, degree)
    v = scn.vehicles[index]
    ref = scn.attitude_reference
    links = AttitudeLinks(
        weight_d=np.array([r[2] for r in rows], float), link_qbar0=np.asarray(v.link_qbar0, float),
        link_qbar=np.tile(np.asarray(v.link_qbar0, float), (len(rows), 1)),
        slots=np.array([sorted(nbrs[r[0]]).index(me) for r in rows], dtype=np.int64), first_entry=first,
        max_torque_nm=math.inf if v.max_torque_nm is None else float(v.max_torque_nm),
        ref_params=(ref if ref is not None else SpinReference.rest()).packed(),
        views=np.tile([0.0, 0.0, 0.0, 1.0], (len(rows), 1)))
    return rows, links, dim


class FormationStep(NamedTuple):
    """What :meth:`FormationMember.periods` returns: the law's states, the command (4,) [T N, G FRD
    N m], the actuators commanded (4,) in the plant's Airframe layout, the smallest extraction
    margin, the values published (n, d)."""

    aux: np.ndarray
    cmd: np.ndarray
    actuators: np.ndarray
    margin: float
    msgs: np.ndarray


@dataclass
class BusEndpoints:
    """Where the member's bus session listens and connects (Zenoh locators), its swarm's name, and
    peer or client mode. Kept so that a formation uploaded later opens its session on the same ones."""

    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    swarm: str = "default"
    mode: str = "peer"
    key: Any = None  # the swarm's key (autopilot.swarm.auth.Secret): every packet sealed with its MAC
    credentials_dir: Any = None  # the swarm's zenoh credentials (autopilot.swarm.credentials) for a router


def warm_formation_kernels(plant: Plant, reference, law_id: int, msg_dim: int, dt_ctrl: float, aux: np.ndarray,
                           x: np.ndarray, gain_row: np.ndarray, k_axis: np.ndarray, inertia_kg_m2: np.ndarray,
                           nb_offset: np.ndarray, mixer: Mixer) -> None:
    """Load (or compile) the kernels a formation member runs -- the exchange, the reference, the
    formation periods -- on copies: one set serves every law. aux (AUX_ROWS, 3), x (13,),
    nb_offset (L, 3) NED m."""
    warm_delay_lines()
    ref0 = reference.array(0.0)
    exchange_all(law_id, aux[None], x[None], ref0, gain_row[None], inertia_kg_m2[None], k_axis[None], msg_dim)
    reference.arrays(np.zeros(2))
    n_links = len(nb_offset)
    ctl = FormationController(law_id, gain_row, inertia_kg_m2, np.linalg.inv(inertia_kg_m2), k_axis, mixer, dt_ctrl,
                              msg_dim, aux=aux, refs=ref0[None], weight=np.zeros(n_links), nb_offset=nb_offset,
                              nb_msgs=np.zeros((1, n_links, msg_dim)))
    plant.warm_up(ctl)


class FormationMember:
    """Vehicle ``sysid``'s membership of a formation (none loaded until :meth:`load`)."""

    def __init__(self, sysid: int, open_bus: OpenBus, warn: Warn, params) -> None:
        """``params``: FORM_NB_STALE_T, FORM_NB_LOST_T are read from it."""
        self.sysid = sysid
        self.open_bus = open_bus
        self.warn = warn
        self.params = params
        self.wanted = False  # the formation is active for this vehicle (engaged, not stopped or taken over)
        self.links: dict[int, str] = {}  # neighbour sysid -> WAITING / FRESH / STALE / LOST
        self._waiting_since = 0.0  # wall time the law (re)started: a link silent since then is lost
        self._next_links = 0.0
        self._late_seen: dict[int, int] = {}
        self._late_said: dict[int, float] = {}
        self._version_said: dict[int, int] = {}  # neighbour -> the other law version last reported
        self.scn = None
        self.config: FormationConfig | None = None
        self.controller: FormationController | None = None  # a VTOL formation's (its mixer: the vehicle's)
        self.sync_controller: SyncController | None = None  # a rigid body's
        self.bus = None
        self.version = 0  # the uploaded formation version flown (0: from the command line)
        self.endpoints = BusEndpoints()
        self.announced: list[str] = []  # every link-state change said so far (loop_stats.json)
        self.attitude: AttitudeLinks | None = None  # a rigid body's links (Chapter 3)
        self.sync_error_rad = 0.0  # a rigid body: the largest relative angle to a neighbour, last batch
        self.least_delay_s = math.inf  # the least delay over the links (s): how long a batch may be

    @property
    def active(self) -> bool:
        """The formation law is flying."""
        return self.config is not None and self.config.active

    @property
    def dt_ctrl(self) -> float:
        return self.config.dt_ctrl

    def batch_wall_s(self, speed: float) -> float:
        """How long (wall s, at sim speed ``speed``) a batch of the law's periods may be: a fifth of
        the least delay over the links (each neighbour's samples arrive a batch late, and the law
        asks for them only that delay late), between BATCH_MIN_S and BATCH_MAX_S."""
        return min(BATCH_MAX_S, max(BATCH_MIN_S, self.least_delay_s / 5.0 / speed))

    def load(self, scn, vehicle_id: int, endpoints: BusEndpoints | None = None):
        """Take vehicle ``vehicle_id``'s place in scenario ``scn`` (its law, gains, neighbours and a
        bus session for them; a previous session is closed). Returns the scenario's VehicleSetup."""
        index = next((k for k, v in enumerate(scn.vehicles) if v.vid == vehicle_id), None)
        if index is None:
            raise ValueError(f"vehicle id {vehicle_id} is not in scenario {scn.name}")
        if not scn.law.formation:
            raise ValueError(f"law {scn.law.name} is not a formation law")
        me = scn.vehicles[index]
        rows, emus = [], {}
        for lk in scn.links:
            if index in (lk.i, lk.j):
                other = lk.j if lk.i == index else lk.i
                vid = scn.vehicles[other].vid
                rows.append((vid, lk.weight, me.slot_ned_m - scn.vehicles[other].slot_ned_m))
                emus[vid] = lk.emu_ij if lk.i == index else lk.emu_ji
        dt_ctrl = 1.0 / scn.control_rate_hz
        n_sub = int(round(scn.physics_rate_hz / scn.control_rate_hz))
        self.attitude = None
        bus_law_id = scn.law.law_id
        if scn.rigid_body:
            arows, self.attitude, msg_dim = attitude_links(scn, index)
            g = me.sync_gains
            config = FormationConfig(
                law_id=scn.law.law_id, msg_dim=msg_dim,
                gain_row=np.array([getattr(g, c) for c in sync.SYNC_GAIN_COLUMNS], float), k_axis=np.zeros(3),
                dt_ctrl=dt_ctrl, n_sub=n_sub, aux0=np.asarray(me.sync_aux0, float).copy(), aux_pos_rows=(),
                nb_sysids=[r[0] for r in arows], nb_weight=np.array([r[1] for r in arows], float),
                nb_offset=np.zeros((len(arows), 3)))
        else:
            config = FormationConfig(
                law_id=scn.law.law_id, msg_dim=scn.law.msg_dim, gain_row=pack_gains(me.gains),
                k_axis=np.asarray(me.gains.k_omega_axis, float), dt_ctrl=dt_ctrl, n_sub=n_sub, aux0=me.aux0.copy(),
                aux_pos_rows=me.aux_pos_rows, nb_sysids=[r[0] for r in rows],
                nb_weight=np.array([r[1] for r in rows], float),
                nb_offset=np.array([r[2] for r in rows], float).reshape(-1, 3),
            )
        if endpoints is not None:
            self.endpoints = endpoints
        e = self.endpoints
        extra = {}
        old = self.bus
        same = getattr(old, "same_endpoints", None)  # (a FormationBus; tests may give other buses)
        if same is not None and same(e.listen, e.connect, e.mode, e.credentials_dir):
            extra["session"] = old.release()  # the same endpoints: the session carries on
            self.bus = None
        self.close()
        if not scn.law.predict_neighbours:  # held, not predicted (Theorems 3.1-3.2: the declaration says why)
            extra["extrapolate_s"] = 0.0
        self.bus = self.open_bus(e.swarm, scn.name, vehicle_id, bus_law_id, config.msg_dim, emus, e.listen,
                                 e.connect, scn.delay_bound_s + 1.0, seed=scn.realism.seed, mode=e.mode, key=e.key,
                                 credentials_dir=e.credentials_dir, law_version=law_version(scn.law), **extra)
        self.scn = scn
        self.config = config
        self.least_delay_s = min((e.delay.floor_s() for e in emus.values()), default=math.inf)
        b = me.body
        if scn.rigid_body:
            at = self.attitude
            self.sync_controller = SyncController(config.law_id, config.gain_row, b.inertia_kg_m2, dt_ctrl,
                                                  config.msg_dim, at.first_entry, at.ref_params, config.aux0.copy(),
                                                  at.link_qbar.copy())
        else:
            self.controller = FormationController(config.law_id, config.gain_row, b.inertia_kg_m2, b.inertia_inv,
                                                  config.k_axis, ideal(), dt_ctrl, config.msg_dim,
                                                  nb_offset=config.nb_offset)
        self.links = dict.fromkeys(config.nb_sysids, WAITING)
        return me

    def engage(self, pos_ned_m: np.ndarray, sim_t: float, t0: float | None = None,
               aux: np.ndarray | None = None, wall_now: float = 0.0) -> np.ndarray:
        """Start the law: returns its initial states (AUX_ROWS, 3): the scenario's (or ``aux``), the
        rows given as "pos" at ``pos_ned_m``; the reference v_d(t) is evaluated from ``t0`` (sim s,
        default ``sim_t``)."""
        f = self.config
        a = self.initial_aux(pos_ned_m, aux)
        if self.attitude is not None:
            self.attitude.link_qbar[:] = self.attitude.link_qbar0
        f.t0 = sim_t if t0 is None else float(t0)
        f.active = True
        self.wanted = True
        self._waiting_since = wall_now
        self._next_links = 0.0
        self.links = dict.fromkeys(self.links, WAITING)  # judged afresh: old data do not count
        return a

    def initial_aux(self, pos_ned_m: np.ndarray, aux: np.ndarray | None = None) -> np.ndarray:
        """The law's initial states (AUX_ROWS, 3) at ``pos_ned_m``: the scenario's (or ``aux``), the rows
        given as "pos" there."""
        a = self.config.aux0.copy() if aux is None else np.array(aux, float)
        for r in self.config.aux_pos_rows:
            a[r] = pos_ned_m
        return a

    def initial_values(self, pos_ned_m: np.ndarray, x: np.ndarray, inertia_kg_m2: np.ndarray) -> np.ndarray:
        """What this vehicle would tell its neighbours if it engaged now at ``pos_ned_m`` (msg_dim,)."""
        return self.exchange(self.initial_aux(pos_ned_m), x, inertia_kg_m2)

    def leave(self) -> bool:
        """Stop the law; False if it was not flying."""
        if not self.active:
            return False
        self.config.active = False
        return True

    def exchange(self, aux: np.ndarray, x: np.ndarray, inertia_kg_m2: np.ndarray) -> np.ndarray:
        """What this vehicle tells its neighbours now (msg_dim,), from its law states and true state (13,)."""
        f = self.config
        if self.attitude is not None:
            at = self.attitude
            out = np.zeros(f.msg_dim)
            self._update_views()
            sync.bus_row_into(f.law_id, sync.unpack_sync_aux(aux), Estimate(x[0:3], x[3:6], x[6:10], x[10:13]),
                              at.link_qbar, at.views, at.first_entry, out)
            return out
        msgs = exchange_all(f.law_id, aux[None], x[None], self.scn.reference.array(0.0), f.gain_row[None],
                            inertia_kg_m2[None], f.k_axis[None], f.msg_dim)
        return msgs[0]

    def _update_views(self) -> None:
        """A rigid body's latest copy of each neighbour's attitude (what it tells them q^e_ji with)."""
        at = self.attitude
        for r, j in enumerate(self.config.nb_sysids):
            nbr = self.bus.neighbours[j]
            if math.isfinite(nbr.newest):
                v = nbr.line.sample(nbr.newest)
                if v is not None:
                    at.views[r] = v[0:4]

    def hello(self, aux: np.ndarray, x: np.ndarray, inertia_kg_m2: np.ndarray) -> None:
        """Publish the initial values, stamped sim time 0 (before the swarm's start)."""
        self.bus.publish(np.array([0.0]), self.exchange(aux, x, inertia_kg_m2)[None, :])

    def neighbour_inputs(self, ts: np.ndarray, newest_s: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
        """The law's neighbour inputs at sim times ``ts`` (n,): weights (L,) and delayed values (n, L,
        msg_dim). A link with nothing received, or whose data are older than FORM_NB_STALE_T past its
        delay bound (the neighbour left formation or went silent), gets weight 0; samples stamped after
        ``newest_s`` are not used (lockstep)."""
        f = self.config
        n = len(ts)
        nb_msgs = np.zeros((n, len(f.nb_sysids), f.msg_dim))
        weight = f.nb_weight.copy()
        stale_s = self.params["FORM_NB_STALE_T"]
        t_last = float(ts[-1])
        for r, j in enumerate(f.nb_sysids):
            nbr = self.bus.neighbours[j]
            if t_last - nbr.emu.bound_s() - min(nbr.newest, newest_s) > stale_s:
                weight[r] = 0.0
                continue
            v = nbr.delayed_many(ts, newest_s)
            if v is None:
                weight[r] = 0.0  # nothing received yet: the link is not used
                continue
            nb_msgs[:, r] = v
        return weight, nb_msgs

    def periods(self, plant: Plant, n: int, sim_t: float, aux: np.ndarray, speed: float, wall_now: float,
                newest_s: float, mixer: Mixer) -> FormationStep:
        """``n`` control periods of the law from ``sim_t``: the bus drained (``speed``: the swarm's
        sim-time rate), the plant advanced, this vehicle's values published, each link's state
        updated (``wall_now``: s since the epoch; each change announced)."""
        f = self.config
        self.bus.drain(speed, sim_t)
        ts = sim_t + f.dt_ctrl * np.arange(n)
        if self.attitude is not None:
            return self._attitude_periods(plant, n, ts, aux, wall_now, newest_s)
        ctl = self.controller
        ctl.refs = self.scn.reference.arrays(ts - f.t0)
        ctl.weight, ctl.nb_msgs = self.neighbour_inputs(ts, newest_s)
        ctl.aux, ctl.mixer = aux, mixer
        plant.run(ctl, n)
        step = FormationStep(ctl.aux, ctl.cmd, ctl.u.copy(), ctl.margin, ctl.msgs)
        self.bus.publish(ts, step.msgs)
        self.update_links(float(ts[-1]), wall_now, newest_s)
        return step

    def _attitude_periods(self, plant: Plant, n: int, ts: np.ndarray, aux: np.ndarray, wall_now: float,
                          newest_s: float) -> FormationStep:
        """A rigid body's periods (see :meth:`periods`): the neighbours' bus rows turned into the
        law's link rows (its own q^e_ji picked from each), the Chapter 3 law and the torque-actuated
        plant, the bus row published."""
        f, at = self.config, self.attitude
        weight, bus_rows = self.neighbour_inputs(ts, newest_s)
        nb_rows = sync.link_rows_from_bus(f.law_id, bus_rows, at.slots, at.first_entry)
        weight_d = np.where(weight > 0, at.weight_d, 0.0)
        ctl = self.sync_controller
        ctl.aux, ctl.link_qbar, ctl.ref_t0 = aux, at.link_qbar, float(ts[0] - f.t0)
        ctl.weight_p, ctl.weight_d, ctl.nb_rows = weight, weight_d, nb_rows
        plant.run(ctl, n)
        at.link_qbar = ctl.link_qbar
        step = ctl
        self.sync_error_rad = step.sync_error_rad
        self.bus.publish(ts, step.msgs)
        self.update_links(float(ts[-1]), wall_now, newest_s)
        return FormationStep(ctl.aux, ctl.cmd, ctl.cmd.copy(), math.inf, ctl.msgs)

    def update_links(self, sim_t: float, wall_now: float, newest_s: float = math.inf) -> None:
        """Each link's state at sim time ``sim_t`` and wall time ``wall_now`` (s since the epoch, the
        bus's clock); every change is announced."""
        if wall_now < self._next_links:
            return
        self._next_links = wall_now + LINKS_PERIOD_S
        stale_s, lost_s = self.params["FORM_NB_STALE_T"], self.params["FORM_NB_LOST_T"]
        for j, theirs in self.bus.other_versions.items():
            if self._version_said.get(j) != theirs:  # said once per version heard
                self._version_said[j] = theirs
                text = (f"neighbour {j} flies law {self.scn.law.name} version {theirs:08x}, this vehicle "
                        f"{self.bus.law_version:08x}: its samples are refused")
                self.announced.append(text)
                self.warn(text)
        for j, before in self.links.items():
            nbr = self.bus.neighbours[j]
            heard = nbr.stats.last_rx_wall
            silent = wall_now - (heard if heard > self._waiting_since else self._waiting_since)
            age = sim_t - nbr.emu.bound_s() - min(nbr.newest, newest_s)
            if before == WAITING and heard <= self._waiting_since:
                continue  # not heard since the law started: waited for, not judged on older data
            if silent > lost_s:
                now = LOST
            elif not math.isfinite(nbr.newest):
                now = WAITING if before == WAITING else STALE
            else:
                now = STALE if age > stale_s else FRESH
            late = nbr.stats.late
            # (a zero-delay link of Chapter 5 is always "late" by the transport's fraction of a ms: the
            # delay line predicts over it; only a declared delay is a promise the transport can break)
            if (late > self._late_seen.get(j, 0) and nbr.emu.bound_s() > 0
                    and wall_now >= self._late_said.get(j, 0.0)):
                # the transport is slower than the delay the law was checked with: said every 5 s at most
                d_ms = 1000.0 * nbr.emu.bound_s()
                text = (f"neighbour {j}: {late - self._late_seen.get(j, 0)} samples later than the link's "
                        f"declared delay {d_ms:.1f} ms")
                self._late_seen[j] = late
                self._late_said[j] = wall_now + LATE_NOTE_PERIOD_S
                self.announced.append(text)
                self.warn(text)
            if now == before or (before == WAITING and now == STALE):
                continue  # a link that has not started yet is not stale: it is waited for
            self.links[j] = now
            text = {FRESH: f"neighbour {j} fresh", STALE: f"neighbour {j} silent {age:.1f} s: stale, left out of "
                    "the law", LOST: f"neighbour {j} lost: nothing for {silent:.1f} s"}.get(now, f"neighbour {j} {now}")
            self.announced.append(text)
            self.warn(text)

    def fresh(self) -> int:
        """How many links are fresh."""
        return sum(st == FRESH for st in self.links.values())

    def abandoned(self) -> bool:
        """The formation law has neighbours, none is fresh and none is still awaited: every neighbour
        it has heard since the law started is gone (a vehicle engaged before its neighbours waits)."""
        return bool(self.links) and all(st in (STALE, LOST) for st in self.links.values())

    def warm_up(self, plant: Plant, aux: np.ndarray, x: np.ndarray, inertia_kg_m2: np.ndarray, mixer: Mixer) -> None:
        """Load the compiled kernels of this law (from the disk cache) on copies, before the clock runs."""
        f = self.config
        if self.attitude is not None:
            warm_delay_lines()
            at = self.attitude
            n_links = len(f.nb_sysids)
            ctl = dataclasses.replace(self.sync_controller, aux=aux, link_qbar=at.link_qbar,
                                      weight_p=np.zeros(n_links), weight_d=np.zeros(n_links),
                                      nb_rows=np.zeros((1, n_links, sync.SYNC_MSG_DIM)))
            plant.warm_up(ctl)
            self.exchange(aux, x, inertia_kg_m2)
            return
        warm_formation_kernels(plant, self.scn.reference, f.law_id, f.msg_dim, f.dt_ctrl, aux, x, f.gain_row,
                               f.k_axis, inertia_kg_m2, f.nb_offset, mixer)

    def report(self) -> dict | None:
        """The bus's counters and latency, per neighbour (None: no bus)."""
        if self.bus is None:
            return None
        b = self.bus
        return {
            "rx_bad": b.rx_bad, "rx_foreign": b.rx_foreign, "rx_invalid": b.rx_invalid, "rx_unauth": b.rx_unauth,
            "rx_replay": b.rx_replay, "rx_future": b.rx_future, "rx_other_version": b.rx_other_version,
            "latency": b.latency_percentiles(),
            "neighbours": {str(j): {"received": nb.stats.received, "late": nb.stats.late,
                                    "lost_emulated": nb.stats.lost_emulated, "starved": nb.line.starved}
                           for j, nb in b.neighbours.items()},
            "links": dict(sorted((str(j), st) for j, st in self.links.items())),
            "announced": self.announced[-50:],
        }

    def close(self) -> None:
        """Close the bus session (if any)."""
        if self.bus is not None:
            self.bus.close()
            self.bus = None

