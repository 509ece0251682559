"""Scenario files: every built-in loads and passes its checks; bad files are refused before running
with a message that names the field and the violated condition."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from autopilot.scenario import ScenarioError, builtin_names, load_scenario, parse_scenario, parse_text
from sim.runners import Runner, ScenarioRefused
from sim.runners.sync_runner import AttitudeRunner

ROOT = Path(__file__).resolve().parents[1]
BUILTINS = ["thesis-3.1", "thesis-3.2", "thesis-3.3", "thesis-3.4", "thesis-3.5", "thesis-4.1", "thesis-4.2",
            "thesis-5.1", "thesis-5.2", "thesis-5.3", "thesis-6.1", "thesis-6.2", "thesis-6.3", "thesis-6.4"]


def _data(name: str) -> dict:
    return yaml.safe_load((ROOT / "autopilot" / "scenario" / "builtin" / f"{name}.yaml").read_text())


def test_builtins_listed_and_mirrored_in_examples():
    assert set(BUILTINS) <= set(builtin_names())
    for n in BUILTINS:
        ex = ROOT / "examples" / f"{n}.yaml"
        assert ex.is_file(), f"examples/{n}.yaml missing"
        assert ex.read_text() == (ROOT / "autopilot" / "scenario" / "builtin" / f"{n}.yaml").read_text()


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_passes_its_conditions(name):
    scn = load_scenario(name)
    bad = [v for v in scn.verdicts if not v.passed]
    assert not bad, [v.detail for v in bad]
    (AttitudeRunner if scn.rigid_body else Runner)(scn)  # constructs without refusal


def _refused(data: dict, field_part: str, text: str) -> None:
    with pytest.raises((ScenarioError, ScenarioRefused)) as e:
        Runner(parse_scenario(data))
    msg = str(e.value)
    assert field_part in msg and text in msg, msg


def test_disconnected_graph_refused():
    d = _data("thesis-5.1")
    d["formation"]["links"] = [{"between": [1, 2], "weight": 2}, {"between": [3, 4], "weight": 2}]
    _refused(d, "Section 2.5", "2 components")


def test_inconsistent_offsets_refused():
    d = _data("thesis-5.1")
    d["formation"]["offsets"] = [
        {"pair": [1, 2], "delta_ned_m": [4, 0, 0]}, {"pair": [2, 3], "delta_ned_m": [0, 4, 0]},
        {"pair": [1, 3], "delta_ned_m": [4, 4.5, 0]}, {"pair": [2, 4], "delta_ned_m": [-4, 4, 0]},
    ]
    _refused(d, "formation.offsets", "sum to 0.5000 m, not 0")
    d["formation"]["offsets"][2]["delta_ned_m"] = [4, 4, 0]
    scn = parse_scenario(d)  # consistent: accepted, slots from the offsets
    assert abs((scn.vehicles[0].slot_ned_m - scn.vehicles[2].slot_ned_m)[1] - 4) < 1e-12
    d["formation"]["offsets"].append({"pair": [2, 1], "delta_ned_m": [4, 0, 0]})
    _refused(d, "formation.offsets", "delta_ij must equal -delta_ji")


def test_gains_breaking_assumption_4_1_refused():
    d = _data("thesis-5.1")
    d["formation"]["gains"].update(k_p=5, k_d=5)
    _refused(d, "Assumption 4.1", "no case holds")


def test_non_finite_value_refused():
    d = _data("thesis-5.1")
    d["initial"]["vehicles"][2]["pos_ned_m"][1] = float("nan")
    _refused(d, "initial.vehicles[2].pos_ned_m[1]", "finite")
    d = _data("thesis-5.1")
    d["formation"]["gains"]["k_q"] = float("inf")
    _refused(d, "formation.gains.k_q", "finite")


def test_rate_where_gains_cannot_be_stable_refused():
    d = _data("thesis-6.2")
    d["sim"]["damping"] = "zoh"
    _refused(d, "discrete time", "k_Omega dt / J_z = 2.000")
    d["sim"]["control_rate_hz"] = 4000
    d["sim"]["physics_rate_hz"] = 4000
    Runner(parse_scenario(d))  # fast enough: accepted


def test_delay_above_6_14_refused():
    d = _data("thesis-6.1")
    d["formation"]["latency"]["bound_s"] = 2.5
    _refused(d, "(6.14)", "k_z")


def test_observer_condition_5_38_refused():
    d = _data("thesis-5.2")
    d["formation"]["gains"].update(l_p=1.0, l_v=0.95)
    _refused(d, "(5.38)", "k_q k_beta")


def test_other_malformed_entries():
    d = _data("thesis-5.1")
    d["formation"]["law"] = "thm9.9"
    _refused(d, "formation.law", "unknown law")
    d = _data("thesis-5.1")
    d["formation"]["links"][0]["between"] = [1, 7]
    _refused(d, "formation.links[0].between", "two different vehicles")
    d = _data("thesis-5.1")
    d["formation"]["gains"]["k_x"] = 1
    _refused(d, "formation.gains.k_x", "unknown key")
    d = _data("thesis-5.1")
    d["initial"]["vehicles"][0]["quat_xyzw"] = [0, 0, 0, 2]
    _refused(d, "quat_xyzw", "unit quaternion")
    d = _data("thesis-6.1")
    d["formation"]["latency"]["per_receiver"][1] = {"kind": "abs_sine", "tau_s": 0.1}
    _refused(d, "(6.2)-(6.12)", "assumes constant delays")
    d = _data("thesis-5.1")
    d["formation"]["latency"] = {"default": 0.1}
    _refused(d, "(5.4)-(5.16)", "undelayed communication")
    d = _data("thesis-5.1")
    d["vehicle"]["max_thrust_n"] = 40
    _refused(d, "(5.26)", "max thrust 40.00 N")
    with pytest.raises(ScenarioError, match="neither a built-in"):
        load_scenario("no-such-scenario")


def test_unchecked_runs_anyway():
    d = copy.deepcopy(_data("thesis-5.1"))
    d["vehicle"]["max_thrust_n"] = 40
    scn = parse_scenario(d)
    Runner(scn, check=False)


def test_latency_spec_overrides_every_link_and_is_checked():
    from autopilot.scenario import parse_latency_spec

    assert parse_latency_spec("0.2") == {"kind": "constant", "tau_s": 0.2}
    assert parse_latency_spec("abs_sine:0.3:0.5,jitter=0.01,loss=0.05,burst=0.2") == {
        "kind": "abs_sine", "tau_s": 0.3, "omega_rad_s": 0.5, "jitter_s": 0.01, "loss": 0.05, "burst_s": 0.2}
    scn = load_scenario("thesis-6.2", latency="abs_sine:0.2,jitter=0.02,loss=0.1,burst=0.05")
    assert all(v.passed for v in scn.verdicts), [v.detail for v in scn.verdicts if not v.passed]
    for lk in scn.links:
        for e in (lk.emu_ij, lk.emu_ji):
            assert (e.delay.kind, e.delay.tau_s, e.jitter_s, e.loss, e.burst_s) == ("abs_sine", 0.2, 0.02, 0.1, 0.05)
    assert scn.delay_bound_s == pytest.approx(0.22)  # the delay bound includes the jitter
    # (6.14) with the file's gains (k_v = 3, sum k = 1 or 1.5) allows tau < 2 s; 2.5 s is refused
    bad = [v for v in load_scenario("thesis-6.1", latency="2.5").verdicts if not v.passed]
    assert bad and "(6.14)" in bad[0].equation, [v.detail for v in bad]
    # jitter makes a delay time-varying: outside Theorem 6.1
    bad = [v for v in load_scenario("thesis-6.1", latency="0.1,jitter=0.01").verdicts if not v.passed]
    assert bad and "thm6.2" in bad[0].detail
    for text, part in (("fast", "could not convert"), ("0.1,wobble=3", "unknown item"), ("0.1,loss=1.5", "loss"),
                       ("-0.1", ">= 0"), ("", "empty")):
        with pytest.raises(ScenarioError) as e:
            parse_latency_spec(text)
        assert part in str(e.value), str(e.value)


WRONG_TYPES = [
    ("sim", 5, "sim"), ("formation.links", 5, "formation.links"), ("initial.defaults.aux", 5, "aux"),
    ("realism", 5, "realism"), ("realism.ground", 5, "realism.ground"),
    ("formation.latency.per_receiver", [1, 2], "per_receiver"), ("initial.vehicles.0.quat_xyzw", "abc", "quat_xyzw"),
    ("realism.seed", "abc", "seed"), ("formation", 5, "formation"), ("formation.vehicles", 5, "formation.vehicles"),
    ("formation.vehicles.0", 5, "formation.vehicles"), ("formation.vehicles.0.id", 300, "id"),
    ("formation.vehicles.0.id", "x", "id"), ("formation.gains", 5, "formation.gains"), ("initial", 5, "initial"),
    ("initial.vehicles", 5, "initial.vehicles"), ("formation.reference", 5, "formation.reference"),
    ("duration_s", "x", "duration_s"), ("formation.latency", 5, "formation.latency"),
    ("vehicle", 5, "vehicle"), ("vehicle.inertia_kg_m2", "x", "inertia_kg_m2"),
    ("initial.vehicles.0.pos_ned_m", [1, 2], "pos_ned_m"), ("initial.vehicles.0.pos_ned_m", [1, 2, "a"], "pos_ned_m"),
    ("formation.links.0.between", 5, "between"), ("formation.links.0", 5, "formation.links"),
    ("formation.links.0.weight", "x", "weight"), ("realism.wind", 5, "wind"), ("realism.rotors", 5, "rotors"),
    ("realism.sensor_noise", "x", "sensor_noise"), ("name", 5, "name"), ("name", "a/b", "name"),
    ("description", 5, "description"), ("sim.control_rate_hz", "x", "control_rate_hz"), ("formation.law", 5, "law"),
    ("initial.vehicles.0", 5, "initial.vehicles"), ("initial.vehicles.0.aux", [1], "aux"),
    ("formation.vehicles.0.gains", 5, "gains"),
]


def _set(d: dict, path: str, value):
    d = copy.deepcopy(d)
    cur = d
    keys = path.split(".")
    for k in keys[:-1]:
        cur = cur[int(k)] if isinstance(cur, list) else cur.setdefault(k, {})
    if isinstance(cur, list):
        cur[int(keys[-1])] = value
    else:
        cur[keys[-1]] = value
    return d


@pytest.mark.parametrize("path,value,field", WRONG_TYPES)
def test_a_wrong_type_anywhere_is_refused_naming_its_field(path, value, field):
    d = _set(_data("thesis-6.1"), path, value)
    with pytest.raises(ScenarioError) as e:
        parse_text(yaml.safe_dump(d), "t")
    assert field in str(e.value), str(e.value)


def test_binary_and_broken_files_are_refused_by_the_commands(tmp_path):
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    broken = tmp_path / "broken.yaml"
    broken.write_text("formation: [1, 2\n")
    for f in (binary, broken):
        for cmd in (["-m", "sim.cli", "scenario", str(f), "--quiet"], ["-m", "gcs.cli", "formation", "check", str(f)],
                    ["-m", "sim.swarm.vehicle_process", "--scenario", str(f), "--state-dir", str(tmp_path / "s")]):
            r = subprocess.run([sys.executable, *cmd], capture_output=True, text=True, timeout=120)
            out = r.stdout + r.stderr
            assert r.returncode == 2 and "Traceback" not in out and "scenario" in out, (cmd, out)
