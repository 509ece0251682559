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
from tests.sitl.harness import AutopilotProcess, mavsdk_autopilot, until


async def _fly(api_port: int) -> dict:
    out: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await mavsdk_autopilot(sdk, api_port)
        tel = TelemetryAsync(system)
        action = ActionAsync(system)
        mission = MissionAsync(system)
        await until(tel.subscribe_health_all_ok(), lambda ok: ok, 30)
        out["health_all_ok"] = True
        await action.set_takeoff_altitude(3.0)
        out["takeoff_alt"] = await action.get_takeoff_altitude()
        await action.arm()
        await until(tel.subscribe_armed(), lambda a: a, 10)
        await action.takeoff()
        pos = await until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 2.7, 30)
        out["takeoff_position"] = (pos.latitude_deg, pos.longitude_deg, pos.relative_altitude_m)
        att = await until(tel.subscribe_attitude_euler(), lambda a: True, 5)
        out["attitude"] = (att.roll_deg, att.pitch_deg)
        out["in_air"] = await until(tel.subscribe_in_air(), lambda v: v, 10)
        out["mode_after_takeoff"] = await until(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 20)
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
        prog = await until(mission.subscribe_mission_progress(), lambda p: p.current == p.total and p.total > 0, 90)
        out["mission_progress"] = (prog.current, prog.total)
        await until(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 40)
        out["disarmed"] = not await until(tel.subscribe_armed(), lambda a: not a, 20)
        pv = await until(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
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


async def _second_flights(api_port: int) -> dict:
    """A mission with speeds ending in return-to-launch, to the end; then, on the same vehicle, a
    second flight in offboard after the landing and disarm; set_current_speed; integer params."""
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.plugins.offboard import VelocityNedYaw

    out: dict = {}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await mavsdk_autopilot(sdk, api_port)
        tel, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        param, offboard = ParamAsync(system), OffboardAsync(system)
        await until(tel.subscribe_health_all_ok(), lambda ok: ok, 30)
        # integer parameters are INT32 (PX4's bytewise encoding): get and set them as ints
        out["ctl_law"] = await param.get_param_int("CTL_LAW")
        await param.set_param_int("SIM_SEED", 3)
        out["sim_seed"] = await param.get_param_int("SIM_SEED")
        out["takeoff_alt_float"] = await param.get_param_float("MIS_TAKEOFF_ALT")
        # a mission whose items carry a speed (MAVSDK adds DO_CHANGE_SPEED items) and RTL at the end
        home = Home()
        items = []
        for n, e in [(6.0, 0.0), (6.0, 6.0)]:
            lat, lon, _ = home.to_geodetic(n, e, 0.0)
            items.append(MissionItem(lat, lon, 4.0, 2.5, True, float("nan"), float("nan"),
                                     MissionItem.CameraAction.NONE, float("nan"), float("nan"), 0.5,
                                     float("nan"), float("nan"), MissionItem.VehicleAction.NONE))
        await mission.set_return_to_launch_after_mission(True)
        await mission.upload_mission(MissionPlan(items))
        await action.arm()
        await mission.start_mission()
        prog = await until(mission.subscribe_mission_progress(), lambda p: p.current == p.total and p.total > 0, 120)
        out["progress"] = (prog.current, prog.total)
        out["finished"] = await mission.is_mission_finished()
        await until(tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, 60)
        await until(tel.subscribe_armed(), lambda a: not a, 20)
        pv = await until(tel.subscribe_position_velocity_ned(), lambda p: True, 5)
        out["after_mission_ned"] = (pv.position.north_m, pv.position.east_m, pv.position.down_m)
        # the second flight: arm again (no instant auto-disarm from the old touchdown), offboard climb
        await action.arm()
        await asyncio.sleep(1.5)
        out["armed_after_1_5_s"] = await until(tel.subscribe_armed(), lambda a: True, 5)
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -1.0, 0.0))
        await offboard.start()
        await until(tel.subscribe_position(), lambda p: p.relative_altitude_m > 2.5, 20)
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await offboard.stop()
        out["mode_after_offboard"] = await until(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)
        await action.set_current_speed(1.5)  # DO_CHANGE_SPEED outside a mission
        out["speed_set"] = True
        await action.land()
        await until(tel.subscribe_armed(), lambda a: not a, 40)
        out["landed_again"] = True
    return out


def test_mavsdk_mission_progress_to_the_end_second_offboard_flight_speed_and_int_params(tmp_path):
    # the mission's RTL returns at the altitude it has (the climb to RTL_RETURN_ALT: the unit tests)
    with AutopilotProcess(tmp_path / "state", extra=["--speed", "2", "--param", "RTL_RETURN_ALT=3"]) as ap:
        out = asyncio.run(asyncio.wait_for(_second_flights(ap.api_port), 240))
        assert ap.proc.poll() is None
    assert out["ctl_law"] == 1 and out["sim_seed"] == 3 and out["takeoff_alt_float"] == pytest.approx(2.5)
    assert out["progress"][0] == out["progress"][1] == 2 and out["finished"]
    n, e, d = out["after_mission_ned"]
    assert abs(n) < 0.6 and abs(e) < 0.6 and d > -0.15  # returned home and landed
    assert out["armed_after_1_5_s"] and out["mode_after_offboard"] == FlightMode.HOLD
    assert out["speed_set"] and out["landed_again"]
