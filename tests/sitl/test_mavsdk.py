"""MAVSDK-Python (the native binding, nobody here wrote or mocked it) flies a real autopilot process:
connect, wait for health_all_ok, arm, take off, read telemetry, upload and fly a mission, land,
see it disarm."""

from __future__ import annotations

import asyncio

import pytest

# MAVSDK-Python is a test dependency (pip install -e ".[test]"): a missing install fails, not skips
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState  # noqa: E402

from autopilot.mavlink.geodesy import Home
from tests.sitl.harness import AutopilotProcess


async def _until(agen, pred, timeout: float):
    async def first():
        async for v in agen:
            if pred(v):
                return v
    return await asyncio.wait_for(first(), timeout)


async def _fly(api_port: int) -> dict:
    out: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await sdk.first_autopilot(timeout_s=30.0)
        assert system is not None, "MAVSDK found no autopilot"
        tel = TelemetryAsync(system)
        action = ActionAsync(system)
        mission = MissionAsync(system)
        await _until(tel.subscribe_health_all_ok(), lambda ok: ok, 30)
        out["health_all_ok"] = True
        await action.set_takeoff_altitude(3.0)
        out["takeoff_alt"] = await action.get_takeoff_altitude()
        await action.arm()
        await _until(tel.subscribe_armed(), lambda a: a, 10)
        await action.takeoff()
        pos = await _until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 2.7, 30)
        out["takeoff_position"] = (pos.latitude_deg, pos.longitude_deg, pos.relative_altitude_m)
        att = await _until(tel.subscribe_attitude_euler(), lambda a: True, 5)
        out["attitude"] = (att.roll_deg, att.pitch_deg)
        out["in_air"] = await _until(tel.subscribe_in_air(), lambda v: v, 10)
        out["mode_after_takeoff"] = await _until(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 20)
        # a mission: two waypoints north-east of home, then land there
        home = Home()
        items = []
        for n, e, alt in [(8.0, 0.0, 4.0), (8.0, 5.0, 4.0)]:
            lat, lon, _ = home.to_geodetic(n, e, 0.0)
            items.append(MissionItem(lat, lon, alt, 3.0, True, float("nan"), float("nan"),
                                     MissionItem.CameraAction.NONE, float("nan"), float("nan"), 0.5,
                                     float("nan"), float("nan"), MissionItem.VehicleAction.NONE))
        lat, lon, _ = home.to_geodetic(8.0, 5.0, 0.0)
        items.append(MissionItem(lat, lon, 4.0, 3.0, True, float("nan"), float("nan"), MissionItem.CameraAction.NONE,
                                 float("nan"), float("nan"), 0.5, float("nan"), float("nan"),
                                 MissionItem.VehicleAction.LAND))
        await mission.upload_mission(MissionPlan(items))
        downloaded = await mission.download_mission()
        out["downloaded_items"] = len(downloaded.mission_items)
        await mission.start_mission()
        prog = await _until(mission.subscribe_mission_progress(), lambda p: p.current == p.total and p.total > 0, 90)
        out["mission_progress"] = (prog.current, prog.total)
        await _until(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 40)
        out["disarmed"] = not await _until(tel.subscribe_armed(), lambda a: not a, 20)
        pv = await _until(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        out["final_ned"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
    return out


def test_mavsdk_connect_health_arm_takeoff_mission_land(tmp_path):
    with AutopilotProcess(tmp_path / "state") as ap:
        out = asyncio.run(asyncio.wait_for(_fly(ap.api_port), 240))
    assert out["health_all_ok"] and out["in_air"]
    assert out["takeoff_alt"] == pytest.approx(3.0)
    lat, lon, rel = out["takeoff_position"]
    assert abs(lat - Home().lat_deg) < 1e-5 and abs(lon - Home().lon_deg) < 1e-5 and rel > 2.7
    assert abs(out["attitude"][0]) < 5 and abs(out["attitude"][1]) < 5  # level while holding
    assert out["downloaded_items"] == 3
    assert out["mission_progress"][0] == out["mission_progress"][1]
    assert out["disarmed"]
    n, e, d = out["final_ned"]
    assert abs(n - 8) < 0.6 and abs(e - 5) < 0.6 and d > -0.15
