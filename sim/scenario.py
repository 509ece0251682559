"""Scenario files: load, validate, check against the document's conditions.

A scenario is YAML (schema in the README) with a ``formation`` section (law, gains, reference,
slots, links, latency: the same section the ground station uploads) plus initial states and
simulation settings. :func:`load_scenario` returns a validated :class:`Scenario` or raises
:class:`ScenarioError` naming the field and the violated condition; nothing runs before that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from autopilot.control import conditions as cond
from autopilot.control.delay_line import DelaySpec
from autopilot.control.laws import LAWS, LawSpec
from autopilot.control.reference import HarmonicReference
from autopilot.control.types import Gains, make_gains
from autopilot.link_emulation import LinkEmulation

from .rotors import QuadXParams
from .vehicle import RigidBodyParams
from .world import SensorNoiseParams, WindParams

GAIN_NAMES = ("k_p", "k_d", "k_v", "k_q", "k_omega", "k_beta", "k_psi", "k_r", "l_p", "l_d", "l_v", "l_psi", "lam")
AUX_NAMES = ("theta", "theta_dot", "alpha", "alpha_dot", "psi", "xi_hat", "nu")


class ScenarioError(ValueError):
    """A scenario that must not run: ``field`` is the dotted path of the offending entry."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package (the document's simulations)."""
    return sorted(p.name[:-5] for p in resources.files("sim.scenarios").iterdir() if p.name.endswith(".yaml"))


def _builtin_path(name: str) -> Path | None:
    p = resources.files("sim.scenarios") / f"{name}.yaml"
    return Path(str(p)) if p.is_file() else None


# ------------------------------------------------------------------------------------ validation
def _check_finite(node: Any, path: str) -> None:
    """Every number in the tree must be finite (YAML admits .nan and .inf)."""
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, f"{path}[{i}]")
    elif isinstance(node, float) and not math.isfinite(node):
        raise ScenarioError(path, f"must be a finite number, got {node}")


def _num(d: dict, key: str, path: str, default: float | None = None, lo: float | None = None,
         hi: float | None = None, strict_lo: bool = False) -> float:
    if key not in d or d[key] is None:
        if default is None:
            raise ScenarioError(f"{path}.{key}", "is required")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{path}.{key}", f"must be a number, got {v!r}")
    v = float(v)
    if lo is not None and (v < lo or (strict_lo and v == lo)):
        raise ScenarioError(f"{path}.{key}", f"must be {'>' if strict_lo else '>='} {lo}, got {v}")
    if hi is not None and v > hi:
        raise ScenarioError(f"{path}.{key}", f"must be <= {hi}, got {v}")
    return v


def _vec3(v: Any, path: str) -> np.ndarray:
    if not isinstance(v, list | tuple) or len(v) != 3 or not all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in v
    ):
        raise ScenarioError(path, f"must be a list of 3 numbers, got {v!r}")
    return np.array(v, dtype=float)


def _known_keys(d: dict, allowed: set[str], path: str) -> None:
    extra = set(d) - allowed
    if extra:
        raise ScenarioError(f"{path}.{sorted(extra)[0]}" if path else sorted(extra)[0],
                            f"unknown key; allowed: {', '.join(sorted(allowed))}")


def _delay(v: Any, path: str) -> LinkEmulation:
    """Seconds (a constant delay) or a mapping: kind (constant | abs_sine | periodic), tau_s,
    omega_rad_s, offset_s, harmonics, and the link's jitter_s, loss and burst_s."""
    if isinstance(v, int | float) and not isinstance(v, bool):
        if v < 0:
            raise ScenarioError(path, f"a delay must be >= 0, got {v}")
        return LinkEmulation(DelaySpec("constant", float(v)))
    if not isinstance(v, dict):
        raise ScenarioError(path, f"must be seconds or a mapping with 'kind', got {v!r}")
    _known_keys(v, {"kind", "tau_s", "omega_rad_s", "offset_s", "harmonics", "jitter_s", "loss", "burst_s"}, path)
    kind = v.get("kind", "constant")
    try:
        harmonics = tuple(tuple(float(x) for x in h) for h in v.get("harmonics", ()))
        if any(len(h) != 3 for h in harmonics):
            raise ValueError("each harmonic is [amplitude_s, omega_rad_s, phase_rad]")
        spec = DelaySpec(kind, float(v.get("tau_s", 0.0)), float(v.get("omega_rad_s", 0.5)),
                         float(v.get("offset_s", 0.0)), harmonics)
        return LinkEmulation(spec, float(v.get("jitter_s", 0.0)), float(v.get("loss", 0.0)),
                             float(v.get("burst_s", 0.0)))
    except (TypeError, ValueError) as e:
        raise ScenarioError(path, str(e)) from None


def parse_latency_spec(text: str) -> dict:
    """``sitl up --latency SPEC`` -> the mapping a formation file's latency entry takes.

    SPEC is a delay then optional ``key=value`` items, comma separated: ``0.2`` (constant, s),
    ``abs_sine:0.3`` or ``abs_sine:0.3:0.5`` (tau~|sin(omega t)|), then ``jitter=0.01``,
    ``loss=0.05``, ``burst=0.2`` (s). Example: ``0.1,jitter=0.005,loss=0.02,burst=0.05``."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise ScenarioError("--latency", "empty latency spec")
    out: dict[str, Any] = {}
    head, rest = parts[0], parts[1:]
    try:
        if "=" in head:
            rest = parts
            out["kind"] = "constant"
        elif head.startswith("abs_sine:") or head.startswith("abs-sine:"):
            nums = [float(x) for x in head.split(":")[1:]]
            out.update(kind="abs_sine", tau_s=nums[0])
            if len(nums) > 1:
                out["omega_rad_s"] = nums[1]
        else:
            out.update(kind="constant", tau_s=float(head))
        keys = {"jitter": "jitter_s", "loss": "loss", "burst": "burst_s"}
        for item in rest:
            k, _, val = item.partition("=")
            if k.strip() not in keys:
                raise ValueError(f"unknown item {item!r}; known: jitter=S, loss=FRACTION, burst=S")
            out[keys[k.strip()]] = float(val)
    except (ValueError, IndexError) as e:
        raise ScenarioError("--latency", f"{text!r}: {e}") from None
    _delay(out, "--latency")  # validate now
    return out


def _reference(d: dict | None, path: str) -> HarmonicReference:
    if d is None:
        return HarmonicReference.rest()
    if not isinstance(d, dict):
        raise ScenarioError(path, "must be a mapping with 'type'")
    kind = d.get("type", "rest")
    try:
        if kind == "rest":
            return HarmonicReference.rest()
        if kind == "thesis-ch5":
            return HarmonicReference.thesis_ch5()
        if kind == "thesis-ch4":
            return HarmonicReference.thesis_ch4()
        if kind == "constant":
            return HarmonicReference(p0=_vec3(d.get("start_ned_m", [0, 0, 0]), f"{path}.start_ned_m"),
                                     c=_vec3(d.get("velocity_ned_m_s"), f"{path}.velocity_ned_m_s"))
        if kind == "circle":
            return HarmonicReference.circle(_vec3(d.get("center_ned_m", [0, 0, 0]), f"{path}.center_ned_m"),
                                            _num(d, "radius_m", path, lo=0, strict_lo=True),
                                            _num(d, "speed_m_s", path), _num(d, "climb_m_s", path, 0.0))
        if kind == "harmonic":
            return HarmonicReference(**{k: _vec3(d.get(k, [0, 0, 0]), f"{path}.{k}")
                                        for k in ("p0", "c", "amp", "omega", "phase")})
    except ValueError as e:
        if isinstance(e, ScenarioError):
            raise
        raise ScenarioError(path, str(e)) from None
    raise ScenarioError(f"{path}.type", f"unknown reference type {kind!r}; known: rest, thesis-ch5, "
                        "thesis-ch4, constant, circle, harmonic")


# ------------------------------------------------------------------------------------ data model
@dataclass
class VehicleSetup:
    """One vehicle of a scenario: identity, slot, gains, body, initial state."""

    vid: int
    slot_ned_m: np.ndarray
    gains: Gains
    body: RigidBodyParams
    max_thrust_n: float | None
    x0: np.ndarray  # (13,) initial physics state
    aux0: np.ndarray  # (8, 3)
    aux_pos_rows: tuple[int, ...] = ()  # rows of aux0 given as "pos" (start at the vehicle's position)


@dataclass
class Link:
    """An undirected link (i, j) by vehicle index, with weight k_ij and an emulation per direction.

    ``emu_ij`` is what i sees of j's data (tau_ij: i receives x_j(t - tau_ij))."""

    i: int
    j: int
    weight: float
    emu_ij: LinkEmulation
    emu_ji: LinkEmulation

    @property
    def delay_ij(self) -> DelaySpec:
        return self.emu_ij.delay

    @property
    def delay_ji(self) -> DelaySpec:
        return self.emu_ji.delay


@dataclass
class Realism:
    rotors: QuadXParams | None = None
    ground_down_m: float | None = None
    wind: WindParams | None = None
    sensor_noise: SensorNoiseParams | None = None
    seed: int = 0


@dataclass
class Scenario:
    name: str
    description: str
    law: LawSpec
    duration_s: float
    control_rate_hz: float
    physics_rate_hz: float
    matched_damping: bool
    log_rate_hz: float
    reference: HarmonicReference
    vehicles: list[VehicleSetup]
    links: list[Link]
    delay_bound_s: float
    realism: Realism
    source: str = ""
    verdicts: list[cond.Verdict] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.vehicles)

    @property
    def has_delays(self) -> bool:
        """Some link has a delay, jitter or loss (the runner then routes samples through delay lines)."""
        return any(not (lk.emu_ij.is_ideal and lk.emu_ji.is_ideal) for lk in self.links)


def load_scenario(name_or_file: str, latency: str | None = None) -> Scenario:
    """A built-in name (``thesis-5.1``) or a YAML file path -> validated Scenario.

    ``latency`` (a :func:`parse_latency_spec` string) replaces every link's latency; the bound
    used by the delay conditions is then the spec's."""
    p = _builtin_path(name_or_file)
    path = p if p is not None else Path(name_or_file)
    if not path.is_file():
        raise ScenarioError("scenario", f"{name_or_file!r} is neither a built-in ({', '.join(builtin_names())}) "
                            "nor a readable file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ScenarioError("scenario", f"{path} is not valid YAML: {e}") from None
    if latency is not None:
        data = with_latency(data, parse_latency_spec(latency))
    scn = parse_scenario(data, source=str(path))
    return scn


def with_latency(data: Any, spec: dict) -> Any:
    """The scenario mapping with every link's latency replaced by ``spec`` (both directions)."""
    if not isinstance(data, dict) or not isinstance(data.get("formation"), dict):
        return data
    data = dict(data)
    fm = dict(data["formation"])
    fm["latency"] = {"default": dict(spec)}
    links = []
    for lk in fm.get("links", []) or []:
        if isinstance(lk, dict):
            lk = {k: v for k, v in lk.items() if k not in ("delay_ij", "delay_ji")}
        links.append(lk)
    fm["links"] = links
    data["formation"] = fm
    return data


def parse_scenario(data: Any, source: str = "") -> Scenario:
    """Validate a scenario mapping (already parsed YAML) and run the condition checks."""
    if not isinstance(data, dict):
        raise ScenarioError("scenario", "the file must hold a mapping")
    _check_finite(data, "")
    _known_keys(data, {"name", "description", "duration_s", "sim", "vehicle", "formation", "initial", "realism"}, "")
    fm = data.get("formation")
    if not isinstance(fm, dict):
        raise ScenarioError("formation", "is required (a mapping with law, gains, vehicles, links)")
    _known_keys(fm, {"law", "gains", "reference", "vehicles", "links", "offsets", "latency"}, "formation")
    law_name = fm.get("law")
    if law_name not in LAWS:
        raise ScenarioError("formation.law", f"unknown law {law_name!r}; known laws: {', '.join(LAWS)}")
    law = LAWS[law_name]

    simd = data.get("sim", {}) or {}
    _known_keys(simd, {"control_rate_hz", "physics_rate_hz", "damping", "log_rate_hz"}, "sim")
    physics_rate = _num(simd, "physics_rate_hz", "sim", 1000.0, lo=1, hi=100000)
    control_rate = _num(simd, "control_rate_hz", "sim", physics_rate, lo=1, hi=physics_rate)
    ratio = physics_rate / control_rate
    if abs(ratio - round(ratio)) > 1e-9:
        raise ScenarioError("sim.control_rate_hz", f"must divide physics_rate_hz ({physics_rate:g}) exactly")
    damping = simd.get("damping", "matched")
    if damping not in ("matched", "zoh"):
        raise ScenarioError("sim.damping", f"must be 'matched' or 'zoh', got {damping!r}")
    log_rate = _num(simd, "log_rate_hz", "sim", 100.0, lo=1, hi=control_rate)
    duration = _num(data, "duration_s", "", 40.0, lo=0, strict_lo=True)

    veh = data.get("vehicle", {}) or {}
    _known_keys(veh, {"mass_kg", "inertia_kg_m2", "gravity_m_s2", "max_thrust_n"}, "vehicle")
    reference = _reference(fm.get("reference"), "formation.reference")
    base_gains = fm.get("gains") or {}
    if not isinstance(base_gains, dict):
        raise ScenarioError("formation.gains", "must be a mapping of gain names to numbers")
    _known_keys(base_gains, set(GAIN_NAMES), "formation.gains")

    vlist = fm.get("vehicles")
    if not isinstance(vlist, list) or not vlist:
        raise ScenarioError("formation.vehicles", "must be a non-empty list")
    if not law.formation and len(vlist) != 1:
        raise ScenarioError("formation.vehicles", f"law {law.name} tracks a single vehicle; got {len(vlist)}")
    ids: list[int] = []
    for k, v in enumerate(vlist):
        if not isinstance(v, dict) or not isinstance(v.get("id"), int):
            raise ScenarioError(f"formation.vehicles[{k}].id", "each vehicle needs an integer id")
        _known_keys(v, {"id", "slot_ned_m", "gains", "mass_kg", "max_thrust_n"}, f"formation.vehicles[{k}]")
        if v["id"] in ids:
            raise ScenarioError(f"formation.vehicles[{k}].id", f"duplicate id {v['id']}")
        ids.append(v["id"])
    index = {vid: k for k, vid in enumerate(ids)}

    init = data.get("initial", {}) or {}
    _known_keys(init, {"defaults", "vehicles"}, "initial")
    init_def = init.get("defaults", {}) or {}
    init_by_id: dict[int, dict] = {}
    for k, v in enumerate(init.get("vehicles", []) or []):
        if not isinstance(v, dict) or v.get("id") not in index:
            raise ScenarioError(f"initial.vehicles[{k}].id", f"must name a vehicle of formation.vehicles ({ids})")
        init_by_id[v["id"]] = v

    vehicles: list[VehicleSetup] = []
    for k, v in enumerate(vlist):
        path = f"formation.vehicles[{k}]"
        g = dict(base_gains)
        over = v.get("gains") or {}
        _known_keys(over, set(GAIN_NAMES), f"{path}.gains")
        g.update(over)
        for gname, gv in g.items():
            if isinstance(gv, bool) or not isinstance(gv, int | float) or gv < 0:
                raise ScenarioError(f"{path}.gains.{gname}", f"must be a number >= 0, got {gv!r}")
        default_mass = _num(veh, "mass_kg", "vehicle", 3.0, lo=0, strict_lo=True)
        mass = _num(v, "mass_kg", path, default_mass, lo=0, strict_lo=True)
        inertia_raw = veh.get("inertia_kg_m2", [0.13, 0.13, 0.04])
        try:
            inertia = np.asarray(inertia_raw, dtype=float)
            inertia = np.diag(inertia) if inertia.shape == (3,) else inertia
            body = RigidBodyParams(mass, inertia, _num(veh, "gravity_m_s2", "vehicle", 9.8, lo=0, strict_lo=True))
        except ValueError as e:
            raise ScenarioError("vehicle.inertia_kg_m2", str(e)) from None
        max_thrust = v.get("max_thrust_n", veh.get("max_thrust_n"))
        if max_thrust is not None and not (isinstance(max_thrust, int | float) and max_thrust > 0):
            raise ScenarioError(f"{path}.max_thrust_n", f"must be a number > 0, got {max_thrust!r}")
        kom = float(g.get("k_omega", 0.0))
        dt_ctrl = 1.0 / control_rate
        axis = cond.matched_rate_gain(kom, np.diag(body.inertia_kg_m2), dt_ctrl) if damping == "matched" else None
        gains = make_gains(body.mass_kg, body.inertia_kg_m2, body.gravity_m_s2, axis, **g)
        slot = _vec3(v.get("slot_ned_m", [0, 0, 0]), f"{path}.slot_ned_m")
        iv = init_by_id.get(v["id"], {})
        ipath = f"initial.vehicles[id={v['id']}]"
        _known_keys(iv, {"id", "pos_ned_m", "vel_ned_m_s", "quat_xyzw", "rate_frd_rad_s", "aux"}, ipath)
        x0 = np.zeros(13)
        x0[0:3] = _vec3(iv.get("pos_ned_m", init_def.get("pos_ned_m", [0, 0, 0])), f"{ipath}.pos_ned_m")
        x0[3:6] = _vec3(iv.get("vel_ned_m_s", init_def.get("vel_ned_m_s", [0, 0, 0])), f"{ipath}.vel_ned_m_s")
        qv = iv.get("quat_xyzw", init_def.get("quat_xyzw", [0, 0, 0, 1]))
        q = np.asarray(qv, dtype=float)
        if q.shape != (4,) or abs(np.linalg.norm(q) - 1) > 1e-6:
            raise ScenarioError(f"{ipath}.quat_xyzw", f"must be a unit quaternion (x, y, z, w), got {qv!r}")
        x0[6:10] = q
        rate0 = iv.get("rate_frd_rad_s", init_def.get("rate_frd_rad_s", [0, 0, 0]))
        x0[10:13] = _vec3(rate0, f"{ipath}.rate_frd_rad_s")
        aux0 = np.zeros((8, 3))
        auxd = dict(init_def.get("aux", {}) or {})
        auxd.update(iv.get("aux", {}) or {})
        _known_keys(auxd, set(AUX_NAMES), f"{ipath}.aux")
        pos_rows = []
        for r, an in enumerate(AUX_NAMES):
            if an in auxd:
                val = auxd[an]
                if val == "pos":
                    pos_rows.append(r)
                aux0[r] = x0[0:3] if val == "pos" else _vec3(val, f"{ipath}.aux.{an}")
        vehicles.append(VehicleSetup(v["id"], slot, gains, body, None if max_thrust is None else float(max_thrust),
                                     x0, aux0, tuple(pos_rows)))

    # links and latency
    lat = fm.get("latency", {}) or {}
    _known_keys(lat, {"bound_s", "default", "per_receiver"}, "formation.latency")
    default_delay = _delay(lat.get("default", 0.0), "formation.latency.default")
    per_recv: dict[int, LinkEmulation] = {}
    for rid, spec in (lat.get("per_receiver", {}) or {}).items():
        if rid not in index:
            raise ScenarioError(f"formation.latency.per_receiver.{rid}", f"unknown vehicle id; vehicles are {ids}")
        per_recv[rid] = _delay(spec, f"formation.latency.per_receiver.{rid}")
    links: list[Link] = []
    seen: set[tuple[int, int]] = set()
    for k, lk in enumerate(fm.get("links", []) or []):
        path = f"formation.links[{k}]"
        if isinstance(lk, list):
            lk = {"between": lk}
        if not isinstance(lk, dict):
            raise ScenarioError(path, "must be [id_i, id_j] or a mapping with 'between'")
        _known_keys(lk, {"between", "weight", "delay_ij", "delay_ji"}, path)
        pair = lk.get("between")
        if not (isinstance(pair, list) and len(pair) == 2 and all(p in index for p in pair) and pair[0] != pair[1]):
            raise ScenarioError(f"{path}.between", f"must name two different vehicles of {ids}, got {pair!r}")
        a, b = index[pair[0]], index[pair[1]]
        key = (min(a, b), max(a, b))
        if key in seen:
            raise ScenarioError(f"{path}.between", f"duplicate link {pair}")
        seen.add(key)
        w = _num(lk, "weight", path, 1.0, lo=0, strict_lo=True)
        d_ab = _delay(lk["delay_ij"], f"{path}.delay_ij") if "delay_ij" in lk else per_recv.get(pair[0], default_delay)
        d_ba = _delay(lk["delay_ji"], f"{path}.delay_ji") if "delay_ji" in lk else per_recv.get(pair[1], default_delay)
        links.append(Link(a, b, w, d_ab, d_ba))
    if law.formation and not links and len(vehicles) > 1:
        raise ScenarioError("formation.links", "a formation needs at least one link")
    max_delay = max([max(lk.emu_ij.bound_s(), lk.emu_ji.bound_s()) for lk in links] + [0.0])
    bound = _num(lat, "bound_s", "formation.latency", max_delay, lo=0)
    if bound < max_delay - 1e-12:
        raise ScenarioError("formation.latency.bound_s",
                            f"declared bound {bound} s is below the largest configured delay (with jitter) "
                            f"{max_delay} s")

    # explicit pairwise offsets replace the slots
    offs = fm.get("offsets")
    if offs is not None:
        pairs: dict[tuple[int, int], np.ndarray] = {}
        for k, o in enumerate(offs):
            path = f"formation.offsets[{k}]"
            if not isinstance(o, dict) or not (isinstance(o.get("pair"), list) and len(o["pair"]) == 2
                                               and all(p in index for p in o["pair"])):
                raise ScenarioError(f"{path}.pair", f"must name two vehicles of {ids}")
            pairs[(index[o["pair"][0]], index[o["pair"][1]])] = _vec3(o.get("delta_ned_m"), f"{path}.delta_ned_m")
        verdict, slots = cond.check_offsets(len(vehicles), pairs)
        if slots is None:
            raise ScenarioError("formation.offsets", verdict.detail)
        covered = cond.check_connected(len(vehicles), list(pairs))
        if not covered.passed:
            raise ScenarioError("formation.offsets", f"offsets do not fix every vehicle's place: {covered.detail}")
        for v, s in zip(vehicles, slots, strict=True):
            v.slot_ned_m = s

    realism = _realism(data.get("realism"))
    scn = Scenario(
        name=str(data.get("name", Path(source).stem if source else "scenario")),
        description=str(data.get("description", "")), law=law, duration_s=duration,
        control_rate_hz=control_rate, physics_rate_hz=physics_rate, matched_damping=damping == "matched",
        log_rate_hz=log_rate, reference=reference, vehicles=vehicles, links=links, delay_bound_s=bound,
        realism=realism, source=source,
    )
    scn.verdicts = check_scenario(scn)
    return scn


def _realism(d: Any) -> Realism:
    if d is None:
        return Realism()
    if not isinstance(d, dict):
        raise ScenarioError("realism", "must be a mapping")
    _known_keys(d, {"rotors", "ground", "wind", "sensor_noise", "seed"}, "realism")
    out = Realism(seed=int(d.get("seed", 0)))
    try:
        if d.get("rotors"):
            out.rotors = QuadXParams(**({} if d["rotors"] is True else d["rotors"]))
        if d.get("ground"):
            out.ground_down_m = 0.0 if d["ground"] is True else float(d["ground"].get("down_m", 0.0))
        if d.get("wind"):
            out.wind = WindParams(**d["wind"])
        if d.get("sensor_noise"):
            out.sensor_noise = SensorNoiseParams(**d["sensor_noise"])
    except (TypeError, ValueError) as e:
        raise ScenarioError("realism", str(e)) from None
    return out


# ------------------------------------------------------------------------------------ the checks
def check_scenario(scn: Scenario) -> list[cond.Verdict]:
    """Every condition the chosen theorem needs, evaluated on the scenario's numbers."""
    out: list[cond.Verdict] = []
    law = scn.law
    n = scn.n
    weight_sum = np.zeros(n)
    for lk in scn.links:
        weight_sum[lk.i] += lk.weight
        weight_sum[lk.j] += lk.weight
    if law.formation and n > 1:
        out.append(cond.check_connected(n, [(lk.i, lk.j) for lk in scn.links]))
    acc_sup = scn.reference.acc_sup_norm()
    chapter6 = law.name.startswith("thm6")
    if chapter6:
        rest = scn.reference.acc_sup_norm() == 0 and not np.any(scn.reference.c) and not np.any(scn.reference.amp)
        out.append(cond.Verdict("reference_rest", "(6.1)", rest,
                                "Chapter 6 stabilises the formation at rest (v_d = 0)" if rest
                                else "Chapter 6 laws stabilise at rest: formation.reference must be type 'rest'"))
    emus = [e for lk in scn.links for e in (lk.emu_ij, lk.emu_ji)]
    # jitter makes a delay time-varying; loss is outside every theorem and is allowed everywhere
    delay_kinds = {e.delay.kind for e in emus} | ({"jitter"} if any(e.jitter_s > 0 for e in emus) else set())
    delayed = any(e.delay.bound_s() > 0 or e.jitter_s > 0 for e in emus)
    if law.delays == "none" and delayed:
        out.append(cond.Verdict("delay_free", law.equations, False,
                                f"{law.name} assumes undelayed communication; use a Chapter 6 law for delays"))
    if law.delays in ("constant", "arbitrary-constant") and delay_kinds - {"constant"}:
        out.append(cond.Verdict("constant_delays", law.equations, False,
                                f"{law.name} assumes constant delays; got {sorted(delay_kinds)} (use thm6.2)"))
    for k, v in enumerate(scn.vehicles):
        g = v.gains
        tag = f"vehicle {v.vid}"
        sat = cond.saturated_gain_sum(law.name, g.k_p, g.k_d, g.k_v, weight_sum[k])
        if chapter6:
            vd = cond.check_6_13(g.k_p, g.k_d, g.gravity_m_s2)
        else:
            vd = cond.check_assumption_4_1(scn.reference, sat, g.gravity_m_s2)
        vd.detail = f"{tag}: {vd.detail}"
        out.append(vd)
        t_b = cond.thrust_bound_n(g.mass_kg, g.gravity_m_s2, acc_sup, sat)
        vt = cond.check_thrust_bound(t_b, v.max_thrust_n)
        vt.detail = f"{tag}: {vt.detail}"
        out.append(vt)
        if law.name in ("thm4.2", "thm5.2"):
            vo = cond.check_observer_gains(g.l_p, g.l_v, g.k_q, g.k_beta, t_b / g.mass_kg,
                                           "(4.42)" if law.name == "thm4.2" else "(5.38)")
            vo.detail = f"{tag}: {vo.detail}"
            out.append(vo)
        if law.name in ("thm6.1", "thm6.2", "thm6.4"):
            vdl = cond.check_delay_condition(g.k_v, weight_sum[k], scn.delay_bound_s,
                                             "(6.29)" if law.name == "thm6.2" else "(6.14)")
            vdl.detail = f"{tag}: {vdl.detail}"
            out.append(vdl)
        vr = cond.check_loop_rate(g.k_q, g.k_omega, g.k_beta, np.diag(g.inertia_kg_m2), scn.control_rate_hz,
                                  scn.matched_damping)
        vr.detail = f"{tag}: {vr.detail}"
        out.append(vr)
        needed = {"k_q": g.k_q, "k_omega": g.k_omega}
        for gname, gv in needed.items():
            if gv <= 0:
                out.append(cond.Verdict("gain_positive", law.equations, False, f"{tag}: {gname} must be > 0"))
    return out


def failed(verdicts: list[cond.Verdict]) -> list[cond.Verdict]:
    return [v for v in verdicts if not v.passed]
