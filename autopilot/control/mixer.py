"""The mixer: a VTOL's commanded thrust and body torque to its actuators (PX4's control allocation).

The flight software owns it (the simulator only spins the motors it is given). Two airframes:

- **quad-X** (PX4's numbering, FRD body: 1 front-right, 2 rear-left, 3 front-left, 4 rear-right; 1-2
  spin counter-clockwise seen from above, 3-4 clockwise). Each rotor i gives thrust f_i >= 0 along
  -z_body and a reaction yaw torque ``s_i k_m f_i``::

      [T, Gx, Gy, Gz]^T = A f,  A = [[1, 1, 1, 1],
                                     [-d, d, d, -d],            roll  (+x torque: left rotors push up)
                                     [d, -d, d, -d],            pitch (+y torque: front rotors push up)
                                     [k_m, k_m, -k_m, -k_m]]    yaw

  with d = arm / sqrt(2). The mixer sends ``u = clip(A^-1 [T, G], 0, f_max) / f_max`` in 0..1, the
  normalised thrusts PX4 sends in HIL_ACTUATOR_CONTROLS (thrust first is not prioritised: a saturated
  command loses authority on all axes, as an ESC mixer without prioritisation would).
- **ideal** (the document's simulations: thrust and torque act as commanded): the actuators are
  [T (N), Gx, Gy, Gz (N m)] themselves, an identity allocation with no limit, so that the document's
  scenarios fly bit for bit as they did before the mixer moved out of the simulator.

A mixer is (airframe, inverse (4, 4) rotor N per wrench unit, normalisation f_max N): see
:func:`quad_x` and :func:`ideal`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .jit import njit

AIRFRAME_IDEAL = 0  # actuators = [T N, Gx, Gy, Gz N m]
AIRFRAME_QUAD_X = 1  # actuators = four normalised rotor thrusts 0..1, PX4's quad-X order
AIRFRAME_TORQUE = 2  # Chapter 3's rigid body: actuators = [0, Gx, Gy, Gz N m], no thrust, no mixer


class Mixer(NamedTuple):
    """The allocation the flight software applies (see the module docstring)."""

    airframe: int  # AIRFRAME_IDEAL or AIRFRAME_QUAD_X
    inverse: np.ndarray  # (4, 4): actuator value (before normalisation) per [T, Gx, Gy, Gz]
    rotor_max_n: float  # a rotor's full thrust (N): u = f / rotor_max_n, clipped to 0..1


def quad_x_allocation(arm_m: float, yaw_moment_per_thrust_m: float) -> np.ndarray:
    """The (4, 4) matrix A mapping rotor thrusts (N, PX4's quad-X order) to [T, Gx, Gy, Gz]."""
    d = arm_m / math.sqrt(2.0)
    km = yaw_moment_per_thrust_m
    return np.array([[1.0, 1.0, 1.0, 1.0], [-d, d, d, -d], [d, -d, d, -d], [km, km, -km, -km]])


def quad_x(arm_m: float, yaw_moment_per_thrust_m: float, rotor_max_n: float) -> Mixer:
    """A quad-X mixer for rotors of ``rotor_max_n`` N full thrust."""
    if not (math.isfinite(rotor_max_n) and rotor_max_n > 0):
        raise ValueError(f"a rotor's full thrust must be finite and > 0 N, got {rotor_max_n}")
    return Mixer(AIRFRAME_QUAD_X, np.linalg.inv(quad_x_allocation(arm_m, yaw_moment_per_thrust_m)),
                 float(rotor_max_n))


def ideal() -> Mixer:
    """The document's ideal actuators: the thrust and torque as commanded."""
    return Mixer(AIRFRAME_IDEAL, np.eye(4), 1.0)


def rotor_outputs_n(mixer: Mixer, u: np.ndarray) -> np.ndarray:
    """Each rotor's thrust (4,) N that the actuators ``u`` (4,) command (PX4's actuator outputs):
    the quad-X's normalised commands times full thrust, the ideal airframe's thrust shared by
    four rotors, none for Chapter 3's torque-actuated body."""
    u = np.asarray(u, float)
    if mixer.airframe == AIRFRAME_QUAD_X:
        return u * mixer.rotor_max_n
    if mixer.airframe == AIRFRAME_IDEAL:
        return np.full(4, max(0.0, float(u[0])) / 4.0)
    return np.zeros(4)


@njit
def _rotor(inverse: np.ndarray, i: int, thrust_n: float, w1: float, w2: float, w3: float, rotor_max_n: float):
    """Rotor i's normalised command for the wrench, clipped to 0..1, and whether it was clipped."""
    f = inverse[i, 0] * thrust_n + inverse[i, 1] * w1 + inverse[i, 2] * w2 + inverse[i, 3] * w3
    if f < 0.0:
        return 0.0, 1
    if f > rotor_max_n:
        return 1.0, 1
    return f / rotor_max_n, 0


@njit
def mix(thrust_n: float, torque_frd_nm, airframe: int, inverse: np.ndarray, rotor_max_n: float):
    """The actuators for a commanded thrust (N) and torque (FRD, N m, 3 floats): (u (4-tuple),
    saturated flag). The ideal airframe's are the wrench itself. No allocation (the controller
    step's inner loop)."""
    w1 = torque_frd_nm[0]
    w2 = torque_frd_nm[1]
    w3 = torque_frd_nm[2]
    if airframe == AIRFRAME_IDEAL:
        return (thrust_n, w1, w2, w3), 0
    u0, s0 = _rotor(inverse, 0, thrust_n, w1, w2, w3, rotor_max_n)
    u1, s1 = _rotor(inverse, 1, thrust_n, w1, w2, w3, rotor_max_n)
    u2, s2 = _rotor(inverse, 2, thrust_n, w1, w2, w3, rotor_max_n)
    u3, s3 = _rotor(inverse, 3, thrust_n, w1, w2, w3, rotor_max_n)
    return (u0, u1, u2, u3), s0 | s1 | s2 | s3
