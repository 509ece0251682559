"""PX4's flight-mode encoding: the one table the vehicle and the ground station share.

Heartbeats carry PX4's custom-mode encoding (``MAV_AUTOPILOT_PX4``, main mode in bits 16-23, sub
mode in 24-31; ``px4_custom_mode.h``) because MAVSDK and QGroundControl decode flight modes per
autopilot family and PX4's is the family whose modes (takeoff, hold, mission, RTL, land, offboard)
match this vehicle's; a generic autopilot would leave every client showing an unknown mode.
"""

from __future__ import annotations

from autopilot.flight.modes import Mode

# PX4 main modes and AUTO sub modes (px4_custom_mode.h)
PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO, PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD = 1, 2, 3, 4, 5, 6
PX4_MAIN_STABILIZED = 7
PX4_SUB_READY, PX4_SUB_TAKEOFF, PX4_SUB_LOITER, PX4_SUB_MISSION, PX4_SUB_RTL, PX4_SUB_LAND = 1, 2, 3, 4, 5, 6
PX4_SUB_FORMATION = 20  # ours: an AUTO sub mode PX4 does not use
# what the heartbeat says: on the ground PX4 reports AUTO.LOITER (no PX4 state is AUTO.READY, which
# pymavlink and MAVProxy show as UNKNOWN), so READY goes out as Hold
PX4_MODES: dict[Mode, tuple[int, int]] = {
    Mode.READY: (PX4_MAIN_AUTO, PX4_SUB_LOITER),
    Mode.TAKEOFF: (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF),
    Mode.HOLD: (PX4_MAIN_AUTO, PX4_SUB_LOITER),
    Mode.MISSION: (PX4_MAIN_AUTO, PX4_SUB_MISSION),
    Mode.RTL: (PX4_MAIN_AUTO, PX4_SUB_RTL),
    Mode.LAND: (PX4_MAIN_AUTO, PX4_SUB_LAND),
    Mode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
    Mode.FORMATION: (PX4_MAIN_AUTO, PX4_SUB_FORMATION),
    Mode.POSCTL: (PX4_MAIN_POSCTL, 0),
    Mode.ALTCTL: (PX4_MAIN_ALTCTL, 0),
    Mode.STABILIZED: (PX4_MAIN_STABILIZED, 0),
    Mode.ACRO: (PX4_MAIN_ACRO, 0),
    Mode.MANUAL: (PX4_MAIN_MANUAL, 0),
}


def px4_custom_mode(mode: Mode) -> int:
    main, sub = PX4_MODES[mode]
    return (main << 16) | (sub << 24)


# what a mode request (or a heartbeat) means: AUTO.LOITER is HOLD (on the ground too: the commander
# keeps a landed vehicle READY); AUTO.READY, which MAVSDK knows, still asks for READY
DECODE: dict[tuple[int, int], Mode] = {
    **{pair: mode for mode, pair in PX4_MODES.items() if mode != Mode.READY},
    (PX4_MAIN_AUTO, PX4_SUB_READY): Mode.READY,
}

# AVAILABLE_MODES, in QGroundControl's order: (name, MAV_STANDARD_MODE, mode); PX4's standard-mode
# mapping (RTL is SAFE_RECOVERY, Position POSITION_HOLD, Altitude ALTITUDE_HOLD)
AVAILABLE: tuple[tuple[str, int, Mode], ...] = (
    ("Manual", 0, Mode.MANUAL),
    ("Altitude", 4, Mode.ALTCTL),
    ("Position", 1, Mode.POSCTL),
    ("Acro", 0, Mode.ACRO),
    ("Stabilized", 0, Mode.STABILIZED),
    ("Hold", 0, Mode.HOLD),
    ("Takeoff", 8, Mode.TAKEOFF),
    ("Mission", 6, Mode.MISSION),
    ("Return", 5, Mode.RTL),
    ("Land", 7, Mode.LAND),
    ("Offboard", 0, Mode.OFFBOARD),
    ("Formation", 0, Mode.FORMATION),
)


def mode_from_px4(main: int, sub: int, exact: bool = False) -> Mode | None:
    """The mode a DO_SET_MODE / SET_MODE or a heartbeat means (``exact``: only the table's own pairs;
    otherwise a main mode with no sub modes takes any sub mode, as PX4 ignores it)."""
    mode = DECODE.get((main, sub))
    if mode is None and not exact and main != PX4_MAIN_AUTO:
        mode = DECODE.get((main, 0))
    return mode


def custom_mode_parts(custom_mode: int) -> tuple[int, int]:
    """HEARTBEAT/SET_MODE ``custom_mode`` -> PX4 (main, sub)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(custom_mode: int) -> str:
    """PX4 custom mode -> our mode name (``HOLD``, ``FORMATION``...), or 'main/sub' if unknown."""
    mode = mode_from_px4(*custom_mode_parts(custom_mode), exact=True)
    if mode is None:
        main, sub = custom_mode_parts(custom_mode)
        return f"{main}/{sub}"
    return mode.value


ALIASES = {"LOITER": "HOLD", "AUTO.LOITER": "HOLD", "AUTO.RTL": "RTL", "AUTO.LAND": "LAND",
           "AUTO.MISSION": "MISSION", "AUTO.TAKEOFF": "TAKEOFF", "AUTO.READY": "READY", "POSITION": "POSCTL",
           "ALTITUDE": "ALTCTL", "STABILIZE": "STABILIZED"}


def mode_by_name(name: str) -> tuple[int, int]:
    """A mode name (case-insensitive; PX4's AUTO.* names and LOITER accepted) -> PX4 (main, sub)."""
    key = name.strip().upper()
    key = ALIASES.get(key, key)
    for mode, pair in PX4_MODES.items():
        if mode.value == key:
            return pair
    raise ValueError(f"unknown mode {name!r}; known: {', '.join(mo.value for mo in PX4_MODES)}")
