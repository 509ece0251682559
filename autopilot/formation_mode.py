"""The formation mode: a vehicle flying a Chapter 5/6 formation law (or Chapter 3's rigid-body law)
with its neighbours over the bus.

Loading a formation (from a scenario at start-up, or an upload the ground station committed, or the
one a restarted vehicle resumes), engaging and leaving the law, the law's batches of periods, the
formation-loss failsafe (FORM_LOSS_ACT) and the rejoin when a neighbour is fresh again. The
neighbours, link states and delay lines are the member's (:class:`autopilot.flight.member.FormationMember`);
this mode acts on the vehicle that flies it.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from autopilot.dialect import vtol_formation as m
from autopilot.scenario import air_start_offset, parse_text, translated
from autopilot.scenario.physical import initial_state
from autopilot.scenario.rigid_body import check_start

from .control.packed import AUX_ROWS
from .flight.member import BusEndpoints
from .flight.modes import Mode
from .flight.params import write_durably
from .mavlink.streams import VehicleView
from .scheduling import yield_to_bus_threads

FORMATION_FILE = "formation.json"  # in the vehicle's state folder: the formation last committed


class FormationMode:
    """The formation mode of vehicle ``v``."""

    def __init__(self, v: VehicleView) -> None:
        self.v = v
        self._form_loss_mode: Mode | None = None  # the mode a formation-loss failsafe chose (rejoin from it)
        self._next_rejoin_hello = 0.0

    def after_tracking_batch(self) -> None:
        """After a batch of the tracking law: out of formation by the failsafe, await the rejoin."""
        if self._form_loss_mode is not None and self.v.member.bus is not None:  # (set only with member.wanted)
            self._await_rejoin()

    def setup_formation(self, scn, vehicle_id: int, endpoints: BusEndpoints | None = None,
                        epoch: float | None = None, start: str = "air") -> None:
        """Load vehicle ``vehicle_id`` of scenario ``scn`` for the document's formation law, its
        neighbours over the Zenoh bus (``endpoints``; default: the member's, as given at start-up);
        the sim clock starts at the wall-clock ``epoch`` shared by the whole swarm (sim time is swarm
        time, so the delays are measured in one clock).

        ``start="air"``: as in the document's simulation: in flight at the scenario's initial state,
        gains, rates and realism, formation engaged at sim time 0; the swarm lifted by
        :func:`autopilot.scenario.air_start_offset` so that the flight stays above the vehicles' homes
        (each on the ground below its initial position). ``start="ground"``: on the ground
        below the initial position (home there), the vehicle's own physics; FORMATION is entered from
        HOLD by a mode command and left to HOLD (or LAND, RTL) like any other mode. ``start="keep"``:
        where the vehicle is (an uploaded formation)."""
        if start not in ("air", "ground", "keep"):
            raise ValueError(f"start must be 'air', 'ground' or 'keep', got {start!r}")
        if scn.rigid_body:
            self._setup_rigid_body(scn, vehicle_id, endpoints, epoch, start)
            return
        air = start == "air"
        if air:
            # the whole swarm lifted alike (same file, same lift), so that the document's flight stays
            # above the vehicles' homes; the laws fly the same trajectories, moved
            scn = translated(scn, air_start_offset(scn))
        me = self.v.member.load(scn, vehicle_id, endpoints)
        self.v.scn = scn
        self.v.use_body(me.body)
        # air: the scenario's realism, as the single-process runner has it; otherwise the vehicle's own
        # physics (parameters), always with the ground
        self.v.plant.use_realism(scn.realism if air else None, me.body, scn.physics_rate_hz if air else 1000.0)
        self.v.apply_control_params()  # the tracking law's gains for this body
        self.v.epoch = epoch
        below = np.array([me.x0[0], me.x0[1], 0.0])  # the ground below the initial position
        if air:
            self.v.plant.reset(me.x0)
            self.v.modes.home_ned_m = below
            self.v.modes.armed = True
            self.v.modes.landed = False
            self.engage(t0=0.0, aux=me.aux0)
        elif start == "ground":
            self.v.plant.reset(initial_state(below))
            self.v.modes.home_ned_m = below

    def _setup_rigid_body(self, scn, vehicle_id: int, endpoints: BusEndpoints | None, epoch: float | None,
                          start: str) -> None:
        """:meth:`setup_formation` for a rigid body: at the scenario's initial attitude and rates, its
        law engaged at sim time 0 (there is no ground to start from), or where it is
        (``start="keep"``, an upload: the law starts at the ground station's START)."""
        check_start(scn, start)
        me = self.v.member.load(scn, vehicle_id, endpoints)
        self.v.scn = scn
        self.v.use_body(me.body)
        self.v.plant.use_realism(None, me.body, scn.physics_rate_hz, rigid_body=True,
                               max_torque_nm=self.v.member.attitude.max_torque_nm)
        self.v.epoch = epoch
        self.v.modes.armed = True
        self.v.modes.landed = False
        if start == "air":  # an upload ("keep") waits for the ground station's START
            self.v.plant.reset(me.x0)
            self.engage(t0=0.0, aux=me.sync_aux0)

    def engage(self, t0: float | None = None, aux: np.ndarray | None = None) -> tuple[bool, str]:
        """Switch to the formation law from the current state (from HOLD: in the air, armed). The
        law's states start from the scenario's initial values, those given as "pos" at the vehicle's
        position; the reference v_d(t) is evaluated from ``t0`` (default: now)."""
        fm = self.v.modes
        if self.v.member.config is None:
            return False, "no formation loaded"
        if not fm.flying:
            return False, "formation refused: not flying"
        self.v.aux = self.v.member.engage(self.v.x[0:3], self.v.sim_t, t0, aux, time.time())
        self._form_loss_mode = None
        fm.mode = Mode.FORMATION
        fm.target_pos = None
        fm.target_vel = None
        return True, f"formation {self.v.scn.law.name} engaged"

    def leave(self) -> None:
        """Back to the tracking law: the reference generator starts where the vehicle is, at its
        velocity. A mode change (the user's, a failsafe's) ends the formation for this vehicle."""
        self.v.member.wanted = False
        self._form_loss_mode = None
        if not self.v.member.leave():
            return
        self.v.ref = np.zeros((5, 3))
        self.v.ref[0] = self.v.est[0:3]
        self.v.ref[1] = self.v.est[3:6]
        self.v.aux = np.zeros((AUX_ROWS, 3))

    def batch(self, n: int, newest_s: float = math.inf) -> None:
        """n periods of the formation law (see :meth:`FormationMember.periods`; samples stamped after
        ``newest_s`` ignored: lockstep)."""
        if n <= 0:
            return
        if not self.v.rigid_body:  # (a rigid body has no failsafe action: no return, no landing)
            self.v.mode_logic(formation=True)
        if not self.v.member.active:
            return  # a failsafe took the vehicle out of formation
        step = self.v.member.periods(self.v.plant, n, self.v.sim_t, self.v.aux, self.v.speed, time.time(), newest_s,
                                   self.v.current_mixer())
        self.v.aux, self.v.cmd, self.v.actuators, self.v.margin = step.aux, step.cmd, step.actuators, step.margin
        self.v.after_periods(n, self.v.member.dt_ctrl)
        if self.v.member.abandoned() and math.isinf(newest_s) and not self.v.rigid_body:
            # (lockstep waits for its neighbours instead; a rigid body flies on with the links it has)
            self._formation_abandoned()

    def _formation_abandoned(self) -> None:
        """No fresh neighbour is left: out of FORMATION into FORM_LOSS_ACT's mode, the formation
        still active (the vehicle rejoins when a neighbour is fresh again, unless the user changes mode)."""
        mode = {1: Mode.HOLD, 2: Mode.RTL, 3: Mode.LAND}[int(self.v.params["FORM_LOSS_ACT"])]
        ok, text = self.v.commander.request_mode(mode)
        self.v.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: no fresh neighbour: {mode.value if ok else text}")
        if ok:
            self.v.member.wanted = True
            self._form_loss_mode = mode

    def _await_rejoin(self) -> None:
        """Out of formation by the failsafe: tell the neighbours this vehicle's values (so that they
        see it alive), follow the links, and rejoin at the swarm's reference time when one is fresh."""
        member = self.v.member
        now = time.time()
        if now >= self._next_rejoin_hello:
            self._next_rejoin_hello = now + 0.05
            values = member.initial_values(self.v.x[0:3], self.v.x, self.v.body.inertia_kg_m2)
            member.bus.publish(np.array([self.v.sim_t]), values[None, :])
        member.update_links(self.v.sim_t, now)
        if member.fresh() and self.v.modes.flying and self.v.modes.mode == self._form_loss_mode:
            ok, why = self.engage(t0=member.config.t0)
            self.v.say(m.MAV_SEVERITY_INFO, f"neighbour back: {why}" if ok else f"rejoin refused: {why}")

    def say_hello(self) -> None:
        """Before the swarm's start: the neighbours get this vehicle's initial values."""
        self.v.member.hello(self.v.aux, self.v.x, self.v.body.inertia_kg_m2)

    def fly_uploaded(self, version: int, scn, text: str | None = None, resumed: bool = False) -> None:
        """Fly a committed formation (FORMATION_COMMAND COMMIT): same bus endpoints, the vehicle stays
        where it is; the kernels loaded now, not at the start time. ``text`` (the file as uploaded)
        is kept in the state folder, so that a restarted vehicle resumes with it."""
        kind = "rigid-body" if self.v.rigid_body else "vtol"
        if scn.vehicle_type != kind:
            raise ValueError(f"this vehicle is a {kind}; {scn.name} flies {scn.vehicle_type} vehicles")
        self.setup_formation(scn, self.v.sysid, epoch=self.v.epoch, start="keep")
        self.v.member.version = version
        self.v.load_kernels()
        yield_to_bus_threads()  # the new session's threads exist now
        if text is not None and not resumed:
            write_durably(self.v.state_dir / FORMATION_FILE, json.dumps({"version": version, "text": text}))
        self.v.say(m.MAV_SEVERITY_INFO, f"formation {scn.name} v{version} {'resumed' if resumed else 'committed'}")

    def resume(self) -> str | None:
        """At start: the formation last committed here (FORMATION_FILE), loaded as it was; None if
        there is none, else what was resumed or why it could not be (the file is then kept aside)."""
        path = self.v.state_dir / FORMATION_FILE
        if not path.is_file():
            return None
        try:
            saved = json.loads(path.read_text())
            version, text = int(saved["version"]), str(saved["text"])
            scn = parse_text(text, "uploaded formation")
            self.fly_uploaded(version, scn, text, resumed=True)
            self.v.formation_server.receiver.active = (version, scn, text)
            return f"resumed formation {scn.name} v{version}"
        except (OSError, ValueError, KeyError, TypeError) as e:
            aside = path.with_name(path.name + ".bad")
            path.replace(aside)
            self.v.say(m.MAV_SEVERITY_WARNING, f"saved formation not resumed: {e}")
            return f"saved formation not resumed ({e}); kept as {aside.name}"
