"""Every MAVSDK offboard setter flies a real autopilot process (MAVSDK-Python's own server, real UDP):
position with a heading, attitude, body rates, body velocity after a yaw, NED acceleration, global
position. (The offboard-loss action when a stream stops: tests/sitl/test_pymavlink.py, and with
its timing tests/unit/test_multicopter.py.)"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import (
    AccelerationNed,
    Attitude,
    AttitudeRate,
    PositionGlobalYaw,
    PositionNedYaw,
    VelocityBodyYawspeed,
)
from mavsdk.plugins.telemetry import FlightMode

from autopilot.mavlink.geodesy import Home
from tests.sitl.harness import AutopilotProcess, mavsdk_autopilot, until


async def _latest(agen):
    return await asyncio.wait_for(agen.__anext__(), 5)


async def _fly(api_port: int) -> dict:
    out: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await mavsdk_autopilot(sdk, api_port)
        tel, action, off = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await until(tel.subscribe_health_all_ok(), lambda ok: ok, 30)
        await action.set_takeoff_altitude(8.0)
        await action.arm()
        await action.takeoff()
        await until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 7.7, 40)
        await until(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 20)
        pv = await _latest(tel.subscribe_position_velocity_ned())
        n0, e0 = pv.position.north_m, pv.position.east_m

        # position with a heading: hold here facing east
        await off.set_position_ned(PositionNedYaw(n0, e0, -8.0, 90.0))
        await off.start()
        await until(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 5)
        att = await until(tel.subscribe_attitude_euler(), lambda a: abs(a.yaw_deg - 90) < 1, 15)
        out["heading_deg"] = att.yaw_deg

        # body velocity after the yaw: 1 m/s ahead is east
        await off.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(4.0)
        v = (await _latest(tel.subscribe_position_velocity_ned())).velocity
        out["body_velocity_ned"] = (v.north_m_s, v.east_m_s, v.down_m_s)

        # attitude: roll 10 deg at 0.55 thrust (MPC_THR_HOVER 0.5: it climbs)
        await off.set_attitude(Attitude(10.0, 0.0, 90.0, 0.55))
        await asyncio.sleep(2.0)
        att = await _latest(tel.subscribe_attitude_euler())
        out["attitude_deg"] = (att.roll_deg, att.pitch_deg, att.yaw_deg)
        v = (await _latest(tel.subscribe_position_velocity_ned())).velocity
        out["attitude_climb_m_s"] = -v.down_m_s

        # body rates: 20 deg/s of yaw, level, hover thrust
        await off.set_attitude_rate(AttitudeRate(0.0, 0.0, 20.0, 0.5))
        await asyncio.sleep(2.0)
        w = await _latest(tel.subscribe_attitude_angular_velocity_body())
        out["yaw_rate_deg_s"] = math.degrees(w.yaw_rad_s)

        # hold again, then accelerate north at 0.5 m/s^2 for 2 s
        pv = await _latest(tel.subscribe_position_velocity_ned())
        await off.set_position_ned(PositionNedYaw(pv.position.north_m, pv.position.east_m, -8.0, 0.0))
        await until(tel.subscribe_position_velocity_ned(),
                     lambda p: math.hypot(p.velocity.north_m_s, p.velocity.east_m_s) < 0.05, 20)
        await off.set_acceleration_ned(AccelerationNed(0.5, 0.0, 0.0))
        await asyncio.sleep(0.5)  # the tilt established
        v0 = (await _latest(tel.subscribe_position_velocity_ned())).velocity.north_m_s
        t0 = time.monotonic()
        await asyncio.sleep(2.0)
        v1 = (await _latest(tel.subscribe_position_velocity_ned())).velocity.north_m_s
        out["acceleration_dv_m_s"] = (v1 - v0, time.monotonic() - t0)

        # a global position 5 m above home at (12 N, -6 E)
        home = Home()
        lat, lon, _ = home.to_geodetic(12.0, -6.0, 0.0)
        await off.set_position_global(PositionGlobalYaw(lat, lon, 5.0, 0.0, PositionGlobalYaw.AltitudeType.REL_HOME))
        pv = await until(tel.subscribe_position_velocity_ned(),
                          lambda p: math.dist((p.position.north_m, p.position.east_m, p.position.down_m),
                                              (12.0, -6.0, -5.0)) < 0.1, 40)
        out["global_position_ned"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)

    return out


def test_every_mavsdk_offboard_setter_flies(tmp_path):
    with AutopilotProcess(tmp_path / "state") as ap:
        out = asyncio.run(asyncio.wait_for(_fly(ap.api_port), 300))
    print(out)  # the figures (pytest -s)
    assert out["heading_deg"] == pytest.approx(90.0, abs=1.0)
    vn, ve, vd = out["body_velocity_ned"]
    assert ve == pytest.approx(1.0, abs=0.1) and abs(vn) < 0.1 and abs(vd) < 0.1
    roll, pitch, _ = out["attitude_deg"]
    assert roll == pytest.approx(10.0, abs=1.0) and abs(pitch) < 1.0
    assert out["attitude_climb_m_s"] > 0.3
    assert out["yaw_rate_deg_s"] == pytest.approx(20.0, abs=1.0)
    dv, dt = out["acceleration_dv_m_s"]
    # integrated at 0.5 m/s^2 less the drag (SIM_DRAG 0.3 N s/m on 3 kg at about 1 m/s: 0.1 m/s^2)
    assert 0.38 < dv / dt < 0.52
    n, e, d = out["global_position_ned"]
    assert math.dist((n, e, d), (12.0, -6.0, -5.0)) < 0.1
