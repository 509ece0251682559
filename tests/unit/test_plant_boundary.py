"""The boundary between the flight software and the simulator (autopilot.plant): the in-process
plant's compiled loop flies a controller as the period-by-period loop over actuate() does, and the
law's input is the sensors', never the true state."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from autopilot import plant as boundary
from autopilot.control.controllers import TrackingController
from autopilot.flight.params import ParamStore
from autopilot.plant import run_periods
from autopilot.scenario.physical import RigidBodyParams, initial_state
from sim.plants.sitl import SimPlant


def _plant(**params: float) -> SimPlant:
    p = ParamStore(None, params or None).values
    plant = SimPlant(RigidBodyParams(p["VEH_MASS"], np.diag([p["VEH_JXX"], p["VEH_JYY"], p["VEH_JZZ"]])), 0)
    plant.apply_params(p)
    plant.reset(initial_state(np.zeros(3)))
    return plant


def _takeoff(v) -> TrackingController:
    ctl = dataclasses.replace(v.tracking)
    ctl.aux, ctl.ref, ctl.mixer = v.aux.copy(), v.ref.copy(), v.current_mixer()
    ctl.flying = True
    ctl.target_pos = np.array([1.0, -2.0, -3.0])
    ctl.target_vel = np.zeros(3)
    return ctl


def test_the_compiled_loop_flies_as_the_loop_over_actuate(make_vehicle):
    # rotors, wind and drag on; the noise off, so that both loops see the same samples
    v = make_vehicle(SIM_NOISE=0, SIM_WIND_N=2.0, SIM_DRAG=0.3)
    a, b = _plant(SIM_NOISE=0, SIM_WIND_N=2.0, SIM_DRAG=0.3), _plant(SIM_NOISE=0, SIM_WIND_N=2.0, SIM_DRAG=0.3)
    assert a.airframe.name == "quad-X"
    ca, cb = _takeoff(v), _takeoff(v)
    for _ in range(300):  # 3 s of climb, 5 periods a batch
        a.run(ca, 5)
        run_periods(b, cb, 5)
    assert np.max(np.abs(a.x - b.x)) < 1e-9 and a.x[2] < -1.0
    np.testing.assert_allclose(ca.aux, cb.aux, atol=1e-9)
    np.testing.assert_allclose(ca.cmd, cb.cmd, atol=1e-9)
    assert np.all((ca.u >= 0) & (ca.u <= 1))  # normalised rotor commands


def test_the_estimate_differs_from_the_truth_by_the_sensor_statistics(make_vehicle):
    v = make_vehicle(SIM_NOISE=1)  # 1 cm, 5 mm/s, 0.5 mrad (0.2 s correlated); gyro 2 mrad/s white
    assert v.modes.arm(True)[0] and v.modes.takeoff(v.x[0:3], 3.0)[0]
    v.begin_flight()
    err = []
    for k in range(3000):  # 30 s, one sample of the error per batch
        v.control_batch(5)
        if k > 1000:
            err.append(v.est - v.plant.x)
    e = np.array(err)
    assert not np.any(np.all(e == 0.0, axis=1))  # never the true state
    pos = e[:, 0:3].std(axis=0)
    vel = e[:, 3:6].std(axis=0)
    gyro = (e[:, 10:13] - e[:, 10:13].mean(axis=0)).std(axis=0)
    assert np.all((0.006 < pos) & (pos < 0.014)), pos
    assert np.all((0.003 < vel) & (vel < 0.007)), vel
    assert np.all((0.0017 < gyro) & (gyro < 0.0023)), gyro  # white: the sample's spread is sigma
def test_the_plant_interface_carries_no_law_gain_or_neighbour():
    words = ("law", "gain", "nb", "neighbour", "ref", "aux")
    for cls in (boundary.Plant, SimPlant):
        for name, fn in inspect.getmembers(cls, inspect.isfunction):
            if name.startswith("_"):
                continue
            params = inspect.signature(fn).parameters
            assert not [p for p in params if any(w in p for w in words)], (cls.__name__, name, list(params))


def test_a_crash_is_the_simulators_it_resets_the_body_and_the_flight_software_starts_over(make_vehicle):
    # the plant: a state blown up (a law gone wrong) is put back at rest below its spawn point
    plant = _plant()
    plant.reset(initial_state(np.array([3.0, -4.0, -10.0])), hover=True)
    plant.x[3] = np.nan
    plant.actuate(np.array([plant.body.mass_kg * plant.body.gravity_m_s2, 0, 0, 0]), 0.004)
    assert plant.crashes == 1 and "non-finite" in plant.crash_reason
    assert np.array_equal(plant.x, initial_state(np.array([3.0, -4.0, 0.0]))) and plant.landed
    assert np.all(np.isfinite(plant.sample))
    # the flight software sees the count change: the flight starts over, disarmed on the ground
    v = make_vehicle(SIM_NOISE=0)
    assert v.modes.arm(True)[0] and v.modes.takeoff(v.x[0:3], 3.0)[0]
    v.begin_flight()
    for _ in range(20):  # 2 s
        v.control_batch(100)
    assert v.est[2] < -1.0 and v.modes.flying
    v.plant.x[7] = np.inf
    v.control_batch(5)
    assert v.plant.crashes == 1 and not v.modes.armed and v.modes.landed
    assert any("crash: the body's state became non-finite; the simulator reset the vehicle" in t
               for _, t in v.statustexts)
    assert np.all(np.isfinite(v.est)) and np.all(np.isfinite(v.aux)) and np.all(v.ref[0] == v.est[0:3])
    # and it flies again
    assert v.modes.arm(True)[0] and v.modes.takeoff(v.x[0:3], 3.0)[0]
    v.begin_flight()
    for _ in range(20):
        v.control_batch(100)
    assert v.est[2] < -1.0 and v.plant.crashes == 1


def test_actuator_outputs_and_throttle_are_what_the_flight_software_commands(make_vehicle):
    from autopilot.mavlink import streams

    v = make_vehicle(SIM_NOISE=0, SIM_MOTOR_TAU=0.3)  # slow motors: the rotors lag the commands
    assert v.modes.arm(True)[0] and v.modes.takeoff(v.x[0:3], 3.0)[0]
    v.begin_flight()
    v.control_batch(50)  # 50 ms into the climb
    fmax = v.params["SIM_ROTOR_FMAX"]
    mav = v.links[0].mav
    out = np.array(streams.actuator_output_status(v, mav).actuator[0:4])
    assert np.allclose(out, v.actuators * fmax, rtol=1e-6)  # the commands sent, in N
    assert not np.allclose(out, v.plant.rotor_thrust_n, rtol=0.05)  # not the simulator's motors
    hud = streams.vfr_hud(v, mav)
    assert hud.throttle == round(100 * out.sum() / (4 * fmax))
    assert hud.airspeed == pytest.approx(float(np.linalg.norm(v.est[3:6])), rel=1e-6)
    assert v.modes.disarm(force=True)[0]
    v.control_batch(5)
    assert streams.vfr_hud(v, mav).throttle == 0
    assert not any(streams.actuator_output_status(v, mav).actuator[0:4])
