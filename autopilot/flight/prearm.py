"""The conditions the vehicle's own flight (the tracking law behind the reference generator) needs
of its parameters: checked before arming and on every PARAM_SET (a refused value keeps the old)."""

from __future__ import annotations

import math

import numpy as np

from autopilot.control import conditions as cond
from autopilot.control.reference import REF_OVERSHOOT
from autopilot.scenario.physical import RigidBodyParams


def tracking_checks(values: dict[str, float], body: RigidBodyParams) -> list[cond.Verdict]:
    """Every condition, for a candidate set of parameter values and the body the flight software
    models: Assumption 4.1 (d) with the reference generator's acceleration bound, the discrete
    attitude loop at CTL_RATE_HZ, Theorem 4.2's observer gains (4.42), the thrust bound against the
    rotors' (with SIM_ROTORS), the battery levels' order."""
    g = body.gravity_m_s2
    kp, kd = values["CTL_KP"], values["CTL_KD"]
    acc = REF_OVERSHOOT * values["MPC_ACC_MAX"]  # |a_d| per axis, the generator's true bound
    out = []
    s = kp + kd
    ok = math.sqrt(3) * s <= g - acc
    out.append(cond.Verdict("assumption_4_1", "Assumption 4.1 (d)", ok,
                            f"sqrt3 (CTL_KP + CTL_KD) = {math.sqrt(3) * s:.2f} {'<=' if ok else '>'} "
                            f"g - {REF_OVERSHOOT:g} MPC_ACC_MAX = {g - acc:.2f}"))
    j = np.diag(body.inertia_kg_m2)  # the inertia in use (VEH_J* take effect at restart)
    out.append(cond.check_loop_rate(values["CTL_KQ"], values["CTL_KOMEGA"], values["CTL_KBETA"], j,
                                    values["CTL_RATE_HZ"], bool(values["CTL_DAMP_MATCH"])))
    if int(values["CTL_LAW"]) == 2:
        c = g + math.sqrt(3) * acc + math.sqrt(3) * s
        out.append(cond.check_observer_gains(values["CTL_LP"], values["CTL_LV"], values["CTL_KQ"],
                                             values["CTL_KBETA"], c, "(4.42)"))
    t_b = body.mass_kg * (g + math.sqrt(3) * acc + math.sqrt(3) * s)
    out.append(cond.check_thrust_bound(t_b, 4 * values["SIM_ROTOR_FMAX"] if values["SIM_ROTORS"] else None))
    low, crit, emerg = values["BAT_LOW_THR"], values["BAT_CRIT_THR"], values["BAT_EMERGEN_THR"]
    ok = emerg <= crit <= low
    out.append(cond.Verdict("battery_levels", "battery levels", ok,
                            f"BAT_EMERGEN_THR {emerg:g} <= BAT_CRIT_THR {crit:g} <= BAT_LOW_THR {low:g}"
                            + ("" if ok else " does not hold")))
    return out
