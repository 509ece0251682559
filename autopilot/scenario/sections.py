"""One parser per section of the formation/scenario file (schema in the README).

Each takes the section's raw YAML value and the dotted path it sits at, and returns plain data or
raises :class:`~autopilot.scenario.fields.ScenarioError` naming the field. ``parse_scenario`` in
:mod:`autopilot.scenario.files` calls them in order and then runs the theorem checks.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from autopilot.control import conditions as cond
from autopilot.control.reference import HarmonicReference
from autopilot.control.types import AUX_NAMES, GAIN_NAMES, make_gains

from .fields import ScenarioError, known_keys, mapping, number, vec3
from .latency import LinkEmulation, parse_delay
from .model import Link, Realism, VehicleSetup
from .physical import QuadXParams, RigidBodyParams, SensorNoiseParams, WindParams

TOP_KEYS = {"name", "description", "duration_s", "sim", "vehicle", "formation", "initial", "realism"}
# a scenario's name is part of the bus's key expressions (sitl/SWARM/NAME/state/ID) and of file names
NAME_RE = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def parse_names(data: dict, source_stem: str) -> tuple[str, str]:
    """``name`` (default: the file's stem, other characters made '-') and ``description``."""
    if "name" in data:
        name = data["name"]
        if not isinstance(name, str) or not NAME_RE.fullmatch(name):
            raise ScenarioError("name", f"must be 1-64 characters of A-Z a-z 0-9 _ . - (it names the bus keys), "
                                        f"got {name!r}")
    else:
        name = re.sub(r"[^A-Za-z0-9_.-]", "-", source_stem)[:64] or "scenario"
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError("description", f"must be text, got {desc!r}")
    return name, desc
FORMATION_KEYS = {"law", "law_version", "gains", "reference", "vehicles", "links", "offsets", "latency"}


@dataclass(frozen=True)
class SimSettings:
    """``sim``: rates in Hz; ``matched_damping``: the rate gain per axis as J (1 - e^(-k dt/J))/dt."""

    control_rate_hz: float
    physics_rate_hz: float
    matched_damping: bool
    log_rate_hz: float


def parse_sim(d: Any) -> SimSettings:
    simd = mapping(d, "sim")
    known_keys(simd, {"control_rate_hz", "physics_rate_hz", "damping", "log_rate_hz"}, "sim")
    physics_rate = number(simd, "physics_rate_hz", "sim", 1000.0, lo=1, hi=100000)
    control_rate = number(simd, "control_rate_hz", "sim", physics_rate, lo=1, hi=physics_rate)
    ratio = physics_rate / control_rate
    if abs(ratio - round(ratio)) > 1e-9:
        raise ScenarioError("sim.control_rate_hz", f"must divide physics_rate_hz ({physics_rate:g}) exactly")
    damping = simd.get("damping", "matched")
    if damping not in ("matched", "zoh"):
        raise ScenarioError("sim.damping", f"must be 'matched' or 'zoh', got {damping!r}")
    log_rate = number(simd, "log_rate_hz", "sim", 100.0, lo=1, hi=control_rate)
    return SimSettings(control_rate, physics_rate, damping == "matched", log_rate)


def parse_reference(d: Any, path: str) -> HarmonicReference:
    """``formation.reference``: v_d(t) as p0 + c t + amp sin(omega t + phase) per component."""
    if d is None:
        return HarmonicReference.rest()
    d = mapping(d, path, "a mapping with 'type'")
    kind = d.get("type", "rest")
    try:
        if kind == "rest":
            return HarmonicReference.rest()
        if kind == "thesis-ch5":
            return HarmonicReference.thesis_ch5()
        if kind == "thesis-ch4":
            return HarmonicReference.thesis_ch4()
        if kind == "constant":
            return HarmonicReference(p0=vec3(d.get("start_ned_m", [0, 0, 0]), f"{path}.start_ned_m"),
                                     c=vec3(d.get("velocity_ned_m_s"), f"{path}.velocity_ned_m_s"))
        if kind == "circle":
            return HarmonicReference.circle(vec3(d.get("center_ned_m", [0, 0, 0]), f"{path}.center_ned_m"),
                                            number(d, "radius_m", path, lo=0, strict_lo=True),
                                            number(d, "speed_m_s", path), number(d, "climb_m_s", path, 0.0))
        if kind == "harmonic":
            return HarmonicReference(**{k: vec3(d.get(k, [0, 0, 0]), f"{path}.{k}")
                                        for k in ("p0", "c", "amp", "omega", "phase")})
    except ValueError as e:
        if isinstance(e, ScenarioError):
            raise
        raise ScenarioError(path, str(e)) from None
    raise ScenarioError(f"{path}.type", f"unknown reference type {kind!r}; known: rest, thesis-ch5, "
                        "thesis-ch4, constant, circle, harmonic")


def parse_gains(d: Any, path: str, names: tuple[str, ...] = GAIN_NAMES) -> dict[str, float]:
    """A mapping of the document's gain names (``names``: the VTOL laws' ``GAIN_NAMES``, or
    Chapter 3's) to numbers >= 0."""
    g = mapping(d, path, "a mapping of gain names to numbers")
    known_keys(g, set(names), path)
    for name, v in g.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or v < 0:
            raise ScenarioError(f"{path}.{name}", f"must be a number >= 0, got {v!r}")
    return {k: float(v) for k, v in g.items()}


MEMBER_KEYS = {"vtol": {"id", "slot_ned_m", "gains", "mass_kg", "max_thrust_n"},
               "rigid-body": {"id", "gains", "inertia_kg_m2", "max_torque_nm"}}


def parse_members(vlist: Any, formation: bool, law_name: str, body: str = "vtol") -> list[int]:
    """``formation.vehicles``: the ids (MAVLink system ids 1..250), in file order."""
    if not isinstance(vlist, list) or not vlist:
        raise ScenarioError("formation.vehicles", "must be a non-empty list")
    if not formation and len(vlist) != 1:
        raise ScenarioError("formation.vehicles", f"law {law_name} tracks a single vehicle; got {len(vlist)}")
    ids: list[int] = []
    for k, v in enumerate(vlist):
        if not isinstance(v, dict) or not isinstance(v.get("id"), int) or isinstance(v.get("id"), bool):
            raise ScenarioError(f"formation.vehicles[{k}].id", "each vehicle needs an integer id")
        known_keys(v, MEMBER_KEYS[body], f"formation.vehicles[{k}]")
        if not 1 <= v["id"] <= 250:
            raise ScenarioError(f"formation.vehicles[{k}].id", f"must be a MAVLink system id 1..250, got {v['id']}")
        if v["id"] in ids:
            raise ScenarioError(f"formation.vehicles[{k}].id", f"duplicate id {v['id']}")
        ids.append(v["id"])
    return ids


def parse_initial(d: Any, ids: list[int]) -> tuple[dict, dict[int, dict]]:
    """``initial``: (defaults, entries by vehicle id), each still raw (see :func:`parse_vehicle`)."""
    init = mapping(d, "initial")
    known_keys(init, {"defaults", "vehicles"}, "initial")
    defaults = mapping(init.get("defaults"), "initial.defaults")
    by_id: dict[int, dict] = {}
    entries = init.get("vehicles") or []
    if not isinstance(entries, list):
        raise ScenarioError("initial.vehicles", f"must be a list, got {entries!r}")
    for k, v in enumerate(entries):
        if not isinstance(v, dict) or v.get("id") not in ids:
            raise ScenarioError(f"initial.vehicles[{k}].id", f"must name a vehicle of formation.vehicles ({ids})")
        by_id[v["id"]] = v
    return defaults, by_id


def parse_vehicle(k: int, v: dict, defaults: dict, base_gains: dict[str, float], init_def: dict, iv: dict,
                  sim: SimSettings) -> VehicleSetup:
    """One member: ``formation.vehicles[k]`` with the ``vehicle`` defaults and its ``initial`` entry."""
    path = f"formation.vehicles[{k}]"
    g = dict(base_gains)
    g.update(parse_gains(v.get("gains"), f"{path}.gains"))
    default_mass = number(defaults, "mass_kg", "vehicle", 3.0, lo=0, strict_lo=True)
    mass = number(v, "mass_kg", path, default_mass, lo=0, strict_lo=True)
    inertia_raw = defaults.get("inertia_kg_m2", [0.13, 0.13, 0.04])
    try:
        inertia = np.asarray(inertia_raw, dtype=float)
        inertia = np.diag(inertia) if inertia.shape == (3,) else inertia
        body = RigidBodyParams(mass, inertia, number(defaults, "gravity_m_s2", "vehicle", 9.8, lo=0, strict_lo=True))
    except (TypeError, ValueError) as e:
        if isinstance(e, ScenarioError):
            raise
        raise ScenarioError("vehicle.inertia_kg_m2", f"must be 3 numbers or a 3x3 matrix: {e}") from None
    max_thrust = v.get("max_thrust_n", defaults.get("max_thrust_n"))
    if max_thrust is not None and not (isinstance(max_thrust, int | float) and not isinstance(max_thrust, bool)
                                       and max_thrust > 0):
        raise ScenarioError(f"{path}.max_thrust_n", f"must be a number > 0, got {max_thrust!r}")
    kom = float(g.get("k_omega", 0.0))
    dt_ctrl = 1.0 / sim.control_rate_hz
    axis = cond.matched_rate_gain(kom, np.diag(body.inertia_kg_m2), dt_ctrl) if sim.matched_damping else None
    gains = make_gains(body.mass_kg, body.inertia_kg_m2, body.gravity_m_s2, axis, **g)
    slot = vec3(v.get("slot_ned_m", [0, 0, 0]), f"{path}.slot_ned_m")
    ipath = f"initial.vehicles[id={v['id']}]"
    known_keys(iv, {"id", "pos_ned_m", "vel_ned_m_s", "quat_xyzw", "rate_frd_rad_s", "aux"}, ipath)
    x0 = np.zeros(13)
    x0[0:3] = vec3(iv.get("pos_ned_m", init_def.get("pos_ned_m", [0, 0, 0])), f"{ipath}.pos_ned_m")
    x0[3:6] = vec3(iv.get("vel_ned_m_s", init_def.get("vel_ned_m_s", [0, 0, 0])), f"{ipath}.vel_ned_m_s")
    qv = iv.get("quat_xyzw", init_def.get("quat_xyzw", [0, 0, 0, 1]))
    ok = isinstance(qv, list | tuple) and len(qv) == 4 and all(
        isinstance(c, int | float) and not isinstance(c, bool) for c in qv)
    if not ok or abs(np.linalg.norm(np.asarray(qv, float)) - 1) > 1e-6:
        raise ScenarioError(f"{ipath}.quat_xyzw", f"must be a unit quaternion (x, y, z, w), got {qv!r}")
    x0[6:10] = np.asarray(qv, float)
    x0[10:13] = vec3(iv.get("rate_frd_rad_s", init_def.get("rate_frd_rad_s", [0, 0, 0])), f"{ipath}.rate_frd_rad_s")
    aux0 = np.zeros((len(AUX_NAMES) + 1, 3))
    auxd = dict(mapping(init_def.get("aux"), "initial.defaults.aux"))
    auxd.update(mapping(iv.get("aux"), f"{ipath}.aux"))
    known_keys(auxd, set(AUX_NAMES), f"{ipath}.aux")
    pos_rows = []
    for r, name in enumerate(AUX_NAMES):
        if name in auxd:
            val = auxd[name]
            if val == "pos":
                pos_rows.append(r)
            aux0[r] = x0[0:3] if val == "pos" else vec3(val, f"{ipath}.aux.{name}")
    return VehicleSetup(v["id"], slot, gains, body, None if max_thrust is None else float(max_thrust), x0, aux0,
                        tuple(pos_rows))


def parse_links(links_raw: Any, lat_raw: Any, ids: list[int]) -> tuple[list[Link], float]:
    """``formation.links`` and ``formation.latency`` -> (links by vehicle index, delay bound in s)."""
    index = {vid: k for k, vid in enumerate(ids)}
    lat = mapping(lat_raw, "formation.latency")
    known_keys(lat, {"bound_s", "default", "per_receiver"}, "formation.latency")
    default_delay = parse_delay(lat.get("default", 0.0), "formation.latency.default")
    per_recv: dict[int, LinkEmulation] = {}
    for rid, spec in mapping(lat.get("per_receiver"), "formation.latency.per_receiver",
                             "a mapping of vehicle ids to delays").items():
        if rid not in index:
            raise ScenarioError(f"formation.latency.per_receiver.{rid}", f"unknown vehicle id; vehicles are {ids}")
        per_recv[rid] = parse_delay(spec, f"formation.latency.per_receiver.{rid}")
    raw = links_raw if links_raw is not None else []
    if not isinstance(raw, list):
        raise ScenarioError("formation.links", f"must be a list of links, got {raw!r}")
    links: list[Link] = []
    seen: set[tuple[int, int]] = set()
    for k, lk in enumerate(raw):
        path = f"formation.links[{k}]"
        if isinstance(lk, list):
            lk = {"between": lk}
        if not isinstance(lk, dict):
            raise ScenarioError(path, "must be [id_i, id_j] or a mapping with 'between'")
        known_keys(lk, {"between", "weight", "weight_d", "delay_ij", "delay_ji"}, path)
        pair = lk.get("between")
        if not (isinstance(pair, list) and len(pair) == 2 and all(
                isinstance(p, int) and p in index for p in pair) and pair[0] != pair[1]):
            raise ScenarioError(f"{path}.between", f"must name two different vehicles of {ids}, got {pair!r}")
        a, b = index[pair[0]], index[pair[1]]
        key = (min(a, b), max(a, b))
        if key in seen:
            raise ScenarioError(f"{path}.between", f"duplicate link {pair}")
        seen.add(key)
        w = number(lk, "weight", path, 1.0, lo=0, strict_lo=True)
        d_ab = parse_delay(lk["delay_ij"], f"{path}.delay_ij") if "delay_ij" in lk else per_recv.get(pair[0],
                                                                                                     default_delay)
        d_ba = parse_delay(lk["delay_ji"], f"{path}.delay_ji") if "delay_ji" in lk else per_recv.get(pair[1],
                                                                                                     default_delay)
        w_d = number(lk, "weight_d", path, 0.0, lo=0)
        links.append(Link(a, b, w, d_ab, d_ba, w_d))
    max_delay = max([max(lk.emu_ij.bound_s(), lk.emu_ji.bound_s()) for lk in links] + [0.0])
    bound = number(lat, "bound_s", "formation.latency", max_delay, lo=0)
    if bound < max_delay - 1e-12:
        raise ScenarioError("formation.latency.bound_s",
                            f"declared bound {bound} s is below the largest configured delay (with jitter) "
                            f"{max_delay} s")
    return links, bound


def apply_offsets(offs: Any, vehicles: list[VehicleSetup], ids: list[int]) -> None:
    """``formation.offsets``: explicit pairwise delta_ij replace the slots (checked antisymmetric,
    zero around every cycle, and fixing every vehicle's place)."""
    if offs is None:
        return
    if not isinstance(offs, list):
        raise ScenarioError("formation.offsets", f"must be a list of {{pair, delta_ned_m}}, got {offs!r}")
    index = {vid: k for k, vid in enumerate(ids)}
    pairs: dict[tuple[int, int], np.ndarray] = {}
    for k, o in enumerate(offs):
        path = f"formation.offsets[{k}]"
        if not isinstance(o, dict) or not (isinstance(o.get("pair"), list) and len(o["pair"]) == 2
                                           and all(isinstance(p, int) and p in index for p in o["pair"])):
            raise ScenarioError(f"{path}.pair", f"must name two vehicles of {ids}")
        pairs[(index[o["pair"][0]], index[o["pair"][1]])] = vec3(o.get("delta_ned_m"), f"{path}.delta_ned_m")
    verdict, slots = cond.check_offsets(len(vehicles), pairs)
    if slots is None:
        raise ScenarioError("formation.offsets", verdict.detail)
    covered = cond.check_connected(len(vehicles), list(pairs))
    if not covered.passed:
        raise ScenarioError("formation.offsets", f"offsets do not fix every vehicle's place: {covered.detail}")
    for v, s in zip(vehicles, slots, strict=True):
        v.slot_ned_m = s


def parse_realism(d: Any) -> Realism:
    """``realism``: the plant's optional layers and the seed."""
    if d is None:
        return Realism()
    d = mapping(d, "realism")
    known_keys(d, {"rotors", "ground", "wind", "sensor_noise", "seed"}, "realism")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError("realism.seed", f"must be an integer >= 0, got {seed!r}")
    out = Realism(seed=seed)
    layers = {"rotors": QuadXParams, "wind": WindParams, "sensor_noise": SensorNoiseParams}
    for key, cls in layers.items():
        v = d.get(key)
        if not v:
            continue
        kw = {} if v is True else mapping(v, f"realism.{key}", "true or a mapping of its parameters")
        try:
            setattr(out, key, cls(**kw))
        except (TypeError, ValueError) as e:
            raise ScenarioError(f"realism.{key}", str(e)) from None
    g = d.get("ground")
    if g:
        if g is True:
            out.ground_down_m = 0.0
        else:
            gd = mapping(g, "realism.ground", "true or a mapping {down_m}")
            known_keys(gd, {"down_m"}, "realism.ground")
            out.ground_down_m = number(gd, "down_m", "realism.ground", 0.0)
    return out
