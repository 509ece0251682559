"""RotorPy 3.0's multirotor as a plant: a foreign physics engine under this project's flight software.

RotorPy (``pip install rotorpy==3.0.0``, the ``rotorpy`` extra) integrates its own rigid body,
rotor aerodynamics (parasitic and rotor drag, translational lift) and first-order motor speed
model with scipy's RK45 (``Multirotor.step``). Here it flies its Hummingbird airframe
(``rotorpy.vehicles.hummingbird_params``: 0.5 kg, J = diag(3.65, 3.68, 7.03) g m^2, rotors 0.17 m
from the centre, 12.5 N each at 1500 rad/s), commanded by rotor speed (``cmd_motor_speeds``).

Conventions converted here and nowhere else (docs/research/simulator-boundary.md, section 6):

- RotorPy's world is ENU (z up), its body FLU: ``pos_ned = (y, x, -z)`` of ENU, body vectors
  ``FRD = (x, -y, -z)`` of FLU, ``R_ned_frd = M R_enu_flu F`` with M the ENU/NED swap and
  F = diag(1, -1, -1); its quaternion is scalar-last [i, j, k, w] of R_enu_flu.
- RotorPy's rotors r1..r4 are front-left, front-right, rear-right, rear-left (FLU), spinning CW,
  CCW, CW, CCW: PX4's quad-X rotors 3, 1, 4, 2. The flight software's normalised thrusts
  u (PX4's order, thrust linear in u as PX4's THR_MDL_FAC 0) become speeds
  ``omega = sqrt(u f_max / k_eta)``, which RotorPy's motors follow with their time constant.
- The accelerometer reads RotorPy's specific force ``R^T (v_dot - g)``, in FRD.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.mixer import AIRFRAME_QUAD_X, quad_x_allocation
from autopilot.plant import Airframe, Battery, PeriodByPeriod
from autopilot.scenario.physical import RigidBodyParams, initial_state

ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse
FLU_FRD = np.diag([1.0, -1.0, -1.0])  # its own inverse
ROTORPY_FROM_PX4 = np.array([2, 0, 3, 1])  # RotorPy's r1..r4 are PX4's rotors 3, 1, 4, 2
PX4_FROM_ROTORPY = np.argsort(ROTORPY_FROM_PX4)
GRAVITY_M_S2 = 9.81  # RotorPy's
BODY_MATCH_REL = 0.01  # a law's body within 1 % of the airframe's mass and inertia


def _require_rotorpy():
    try:
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        raise RuntimeError("the rotorpy plant needs RotorPy 3.0: pip install 'vtol-formation-sitl[rotorpy]' "
                           "(or pip install rotorpy==3.0.0)") from None
    return Multirotor, quad_params


def _rot_from_quat_xyzw(q) -> np.ndarray:
    x, y, z, w = (float(c) for c in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _quat_xyzw_from_rot(r: np.ndarray) -> np.ndarray:
    """The unit quaternion (x, y, z, w, w >= 0) of a rotation matrix (Shepperd)."""
    tr = float(np.trace(r))
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s])
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = np.array([0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s])
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = np.array([(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = np.array([(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def state_to_ned(state: dict) -> np.ndarray:
    """RotorPy's state (ENU, FLU, [i, j, k, w]) as this project's x (13,): pos, vel NED, the
    body-to-NED quaternion x, y, z, w, the body rate FRD."""
    r_ned_frd = ENU_NED @ _rot_from_quat_xyzw(state["q"]) @ FLU_FRD
    return np.concatenate([ENU_NED @ state["x"], ENU_NED @ state["v"], _quat_xyzw_from_rot(r_ned_frd),
                           FLU_FRD @ state["w"]])


def state_from_ned(x: np.ndarray, rotor_speeds: np.ndarray) -> dict:
    """This project's x (13,) as RotorPy's state (no wind; rotors at ``rotor_speeds`` rad/s)."""
    x = np.asarray(x, float)
    r_enu_flu = ENU_NED @ _rot_from_quat_xyzw(x[6:10]) @ FLU_FRD
    return {"x": ENU_NED @ x[0:3], "v": ENU_NED @ x[3:6], "q": _quat_xyzw_from_rot(r_enu_flu),
            "w": FLU_FRD @ x[10:13], "wind": np.zeros(3), "rotor_speeds": np.asarray(rotor_speeds, float).copy()}


class RotorPyPlant(PeriodByPeriod):
    """RotorPy's Hummingbird under this project's flight software (the :class:`autopilot.plant.Plant`
    boundary): actuators are four normalised rotor thrusts in PX4's quad-X order; the sample is the
    true state converted to NED/FRD and the accelerometer's specific force. ``ground``: RotorPy's
    ground plane (z = 0, this project's down = 0)."""

    rigid_body = False

    def __init__(self, x0: np.ndarray, ground: bool = True, aero: bool = True) -> None:
        multirotor, quad_params = _require_rotorpy()
        self.quad = dict(quad_params)
        q = self.quad
        self.k_eta = float(q["k_eta"])
        self.omega_max = float(q["rotor_speed_max"])
        self.rotor_max_n = self.k_eta * self.omega_max ** 2
        arm = float(np.linalg.norm(q["rotor_pos"]["r1"]))
        self.airframe = Airframe(AIRFRAME_QUAD_X, arm, float(q["k_m"]) / self.k_eta, self.rotor_max_n)
        self.body = RigidBodyParams(float(q["mass"]), np.array([[q["Ixx"], q["Ixy"], q["Ixz"]],
                                                                 [q["Ixy"], q["Iyy"], q["Iyz"]],
                                                                 [q["Ixz"], q["Iyz"], q["Izz"]]], float),
                                    GRAVITY_M_S2)
        self._alloc = quad_x_allocation(arm, float(q["k_m"]) / self.k_eta)
        self.model = multirotor(self.quad, control_abstraction="cmd_motor_speeds", aero=aero, enable_ground=ground)
        self.ground = ground
        self.applied = np.zeros(4)
        self.rotor_thrust_n = np.zeros(4)  # PX4's order, from RotorPy's rotor speeds
        self.steps = 0
        self.battery = Battery()
        self.crashes = 0  # resets after a crash (Plant.crashes)
        self.crash_reason = ""
        self.reset(x0)

    @property
    def hover_speed_rad_s(self) -> float:
        return float(np.sqrt(self.body.mass_kg * GRAVITY_M_S2 / 4 / self.k_eta))

    def check_body(self, body: RigidBodyParams) -> None:
        """A law flown here must model this airframe: its mass and inertia within 1 %."""
        mine = self.body
        if (abs(body.mass_kg - mine.mass_kg) > BODY_MATCH_REL * mine.mass_kg
                or np.abs(body.inertia_kg_m2 - mine.inertia_kg_m2).max() > BODY_MATCH_REL * np.abs(
                    mine.inertia_kg_m2).max()):
            def diag(b: RigidBodyParams) -> str:
                return ", ".join(f"{v:g}" for v in np.diag(b.inertia_kg_m2))

            raise ValueError(f"the rotorpy plant flies RotorPy's Hummingbird (mass {mine.mass_kg:g} kg, inertia "
                             f"diag({diag(mine)}) kg m^2); the law's body is {body.mass_kg:g} kg, diag({diag(body)}) "
                             "(examples/rotorpy-hummingbird-5.1.yaml declares the Hummingbird's)")

    def reset(self, x: np.ndarray, hover: bool | None = None) -> None:
        """Put the body at ``x`` (13,): on the ground with its rotors stopped, or in the air with
        them at hover speed (``hover`` None: whichever ``x`` is)."""
        x = np.asarray(x, float)
        self.spawn_ned_m = np.array([x[0], x[1], max(0.0, x[2])])
        airborne = x[2] < 0.0 if hover is None else hover
        speeds = np.full(4, self.hover_speed_rad_s if airborne else 0.0)
        self.state = state_from_ned(x, speeds)
        self._sense(speeds)

    def _sense(self, cmd_speeds: np.ndarray) -> None:
        st = self.state
        self.x = state_to_ned(st)
        vdot = self.model.statedot(st, {"cmd_motor_speeds": cmd_speeds}, 0.0)["vdot"]
        r_enu_flu = _rot_from_quat_xyzw(st["q"])
        f_flu = r_enu_flu.T @ (vdot + np.array([0.0, 0.0, GRAVITY_M_S2]))
        self.sample = np.concatenate([self.x, FLU_FRD @ f_flu])
        thrust = self.k_eta * np.asarray(st["rotor_speeds"], float) ** 2
        self.rotor_thrust_n = thrust[PX4_FROM_ROTORPY]
        self.applied = self._alloc @ self.rotor_thrust_n
        self.landed = int(self.ground and self.x[2] >= -0.002 and float(np.linalg.norm(self.x[3:6])) < 0.05)

    def actuate(self, u: np.ndarray, dt_ctrl: float) -> None:
        """RotorPy's step of ``dt_ctrl`` s with the rotor speeds for thrusts ``u`` (4,) (0..1, PX4's order)."""
        u = np.asarray(u, float)
        if not math.isfinite(float(u.sum())):  # RotorPy's integrator is not given NaN
            self.crash("a non-finite actuator command")
            return
        f = np.clip(u, 0.0, 1.0) * self.rotor_max_n
        speeds = np.sqrt(f[ROTORPY_FROM_PX4] / self.k_eta)
        self.state = self.model.step(self.state, {"cmd_motor_speeds": speeds}, dt_ctrl)
        self.steps += 1
        self._sense(speeds)
        self.battery.drain(float(self.applied[0]), bool(np.any(f > 0.0)), dt_ctrl)
        if not math.isfinite(float(self.x.sum())):
            self.crash("the body's state became non-finite")

    def crash(self, why: str) -> None:
        """Reset the body to rest on the ground below its spawn point and count the crash."""
        self.crashes += 1
        self.crash_reason = why
        self.reset(initial_state(self.spawn_ned_m))

    def idle(self) -> None:
        """Nothing: time moves only when the flight software runs periods."""

    def close(self) -> None:
        """Nothing to release."""

    def use_realism(self, realism=None, body: RigidBodyParams | None = None, physics_rate_hz: float = 0.0,
                    rigid_body: bool = False, max_torque_nm: float = 0.0) -> None:
        """RotorPy's physics is its own (the scenario's realism layers are not applied); the law's
        body must be this airframe's."""
        if rigid_body:
            raise ValueError("the rotorpy plant is a multirotor: it cannot fly Chapter 3's rigid bodies")
        if body is not None:
            self.check_body(body)

    def apply_params(self, values: dict[str, float]) -> None:
        """The Hummingbird's parameters are RotorPy's own (SIM_* do not apply); the battery pack's
        are the vehicle's (RotorPy has none)."""
        self.battery.set_pack(values)

