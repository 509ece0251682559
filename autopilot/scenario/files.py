"""Formation/scenario files: the built-ins, loading, parsing (once) and the theorem checks.

A scenario is YAML (schema in the README) with a ``formation`` section (law, gains, reference,
slots, links, latency: the same section the ground station uploads) plus initial states and
simulation settings. :func:`load_scenario` returns a validated :class:`Scenario` or raises
:class:`ScenarioError` naming the field and the violated condition; nothing runs before that.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from autopilot.control.laws import ALL_LAWS, law_version

from . import rigid_body as rb
from .checks import check_scenario
from .fields import ScenarioError, check_finite, known_keys, mapping, number
from .latency import parse_latency_spec, with_latency
from .model import Scenario
from .sections import (
    FORMATION_KEYS,
    TOP_KEYS,
    apply_offsets,
    parse_gains,
    parse_initial,
    parse_links,
    parse_members,
    parse_names,
    parse_realism,
    parse_reference,
    parse_sim,
    parse_vehicle,
)
from .user_laws import is_file_reference, load_law

# libyaml's safe loader where PyYAML has it (its wheels do): the same documents, five times
# faster than the Python one (a vehicle parses every uploaded formation)
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
BUILTIN_PACKAGE = "autopilot.scenario.builtin"
VEHICLE_TYPES = ("vtol", "rigid-body")


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package (the document's simulations)."""
    return sorted(p.name[:-5] for p in resources.files(BUILTIN_PACKAGE).iterdir() if p.name.endswith(".yaml"))


def builtin_path(name: str) -> Path | None:
    """The file of built-in scenario ``name`` (None if there is no such built-in)."""
    p = resources.files(BUILTIN_PACKAGE) / f"{name}.yaml"
    return Path(str(p)) if p.is_file() else None


def resolve(name_or_file: str) -> Path:
    """A built-in name or a file path -> the file (ScenarioError if neither)."""
    p = builtin_path(name_or_file)
    path = p if p is not None else Path(name_or_file)
    if not path.is_file():
        raise ScenarioError("scenario", f"{name_or_file!r} is neither a built-in ({', '.join(builtin_names())}) "
                            "nor a readable file")
    return path


def read_text(name_or_file: str) -> str:
    """The text of a built-in or a file (what the ground station uploads)."""
    path = resolve(name_or_file)
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError("scenario", f"{path} cannot be read as text: {e}") from None


def parse_yaml(text: str, source: str = "scenario") -> Any:
    """YAML text -> the mapping (ScenarioError on a syntax error or binary data)."""
    try:
        return yaml.load(text, Loader=SAFE_LOADER)  # noqa: S506 - a safe loader
    except yaml.YAMLError as e:
        raise ScenarioError("scenario", f"{source} is not valid YAML: {e}") from None


def load_scenario(name_or_file: str, latency: str | None = None) -> Scenario:
    """A built-in name (``thesis-5.1``) or a YAML file path -> validated Scenario.

    ``latency`` (a :func:`parse_latency_spec` string) replaces every link's latency; the bound
    used by the delay conditions is then the spec's."""
    path = resolve(name_or_file)
    data = parse_yaml(read_text(str(path)), str(path))
    if latency is not None:
        data = with_latency(data, parse_latency_spec(latency))
    return parse_scenario(data, source=str(path))


def upload_text(scn: Scenario) -> str:
    """The text the ground station uploads for scenario ``scn`` (loaded from a built-in or a file,
    :func:`load_scenario`): its file's own, with its law named (a file's law by its declared name:
    the vehicles hold it, loaded with ``--law``) and the version of the law's code here
    (``formation.law_version``, 8 hex digits), so that a vehicle holding other sources of it
    refuses the formation with the reason."""
    data = parse_yaml(read_text(scn.source), scn.source)
    fm = data["formation"]
    fm["law"] = scn.law.name if is_file_reference(str(fm["law"])) else fm["law"]
    fm["law_version"] = f"{law_version(scn.law):08x}"
    return yaml.safe_dump(data, sort_keys=False)


def parse_text(text: str | bytes, source: str = "upload") -> Scenario:
    """Scenario text (an uploaded formation) -> validated Scenario."""
    if isinstance(text, bytes):
        try:
            text = text.decode()
        except UnicodeDecodeError as e:
            raise ScenarioError("scenario", f"{source} is not UTF-8 text: {e}") from None
    return parse_scenario(parse_yaml(text, source), source=source, sent=True)


def parse_scenario(data: Any, source: str = "", sent: bool = False) -> Scenario:
    """Validate a scenario mapping (already parsed YAML), section by section, and run the checks.
    ``sent``: the text came from elsewhere (an upload): its law must be one this process holds."""
    if not isinstance(data, dict):
        raise ScenarioError("scenario", "the file must hold a mapping")
    check_finite(data, "")
    known_keys(data, TOP_KEYS, "")
    fm = data.get("formation")
    if not isinstance(fm, dict):
        raise ScenarioError("formation", "is required (a mapping with law, gains, vehicles, links)")
    known_keys(fm, FORMATION_KEYS, "formation")
    law_name = fm.get("law")
    if not isinstance(law_name, str):
        raise ScenarioError("formation.law", f"unknown law {law_name!r}; known laws: {', '.join(ALL_LAWS)}")
    # a user's law: ./file.py:Name relative to the scenario file, or an entry point
    base_dir = Path(source).parent if source and not sent and Path(source).is_file() else None
    if sent and is_file_reference(law_name):
        # an uploaded text never makes a vehicle import a file: it names a law the vehicle holds
        raise ScenarioError("formation.law", f"a formation sent as text names its law, not a file ({law_name}): "
                            "gcs formation upload sends the file's law by name and version, and each vehicle "
                            "loads the file at start (--law)")
    law = load_law(law_name, base_dir, here=not sent)
    if "law_version" in fm:
        theirs, ours = fm["law_version"], f"{law_version(law):08x}"
        if not isinstance(theirs, str) or len(theirs) != 8 or any(c not in "0123456789abcdef" for c in theirs):
            raise ScenarioError("formation.law_version", f"must be 8 lower-case hex digits, got {theirs!r}")
        if theirs != ours:
            raise ScenarioError("formation.law_version", f"law version {ours} here, {theirs} uploaded ({law.name}: "
                                "other sources of the law; load the same file everywhere)")
    sim = parse_sim(data.get("sim"))
    duration = number(data, "duration_s", "", 40.0, lo=0, strict_lo=True)
    defaults = dict(mapping(data.get("vehicle"), "vehicle"))
    vtype = defaults.pop("type", "vtol")
    if vtype not in VEHICLE_TYPES:
        raise ScenarioError("vehicle.type", f"must be one of {', '.join(VEHICLE_TYPES)}, got {vtype!r}")
    if vtype != law.body:
        raise ScenarioError("vehicle.type", f"law {law.name} flies a {law.body} vehicle; the file says {vtype!r} "
                            f"(set vehicle.type: {law.body})")
    rigid = vtype == "rigid-body"
    ids = parse_members(fm.get("vehicles"), law.formation, law.name, law.body)
    init_def, init_by_id = parse_initial(data.get("initial"), ids)
    attitude_ref = None
    if rigid:
        rb.check_vehicle_section(defaults)
        reference = parse_reference(None, "formation.reference")
        attitude_ref = rb.parse_attitude_reference(fm.get("reference"), "formation.reference")
        base_gains = rb.parse_sync_gains(fm.get("gains"), "formation.gains")
        vehicles = [rb.parse_rigid_vehicle(k, v, defaults, base_gains, init_def, init_by_id.get(v["id"], {}))
                    for k, v in enumerate(fm["vehicles"])]
        if "offsets" in fm:
            raise ScenarioError("formation.offsets", "a rigid-body formation aligns attitudes: it has no offsets")
    else:
        known_keys(defaults, {"mass_kg", "inertia_kg_m2", "gravity_m_s2", "max_thrust_n"}, "vehicle")
        reference = parse_reference(fm.get("reference"), "formation.reference")
        base_gains = parse_gains(fm.get("gains"), "formation.gains")
        for gd in law.gains:  # a declared gain the file leaves out takes the declaration's default
            base_gains.setdefault(gd.name, gd.default)
        vehicles = [parse_vehicle(k, v, defaults, base_gains, init_def, init_by_id.get(v["id"], {}), sim)
                    for k, v in enumerate(fm["vehicles"])]
    links, bound = parse_links(fm.get("links"), fm.get("latency"), ids)
    if law.formation and not links and len(vehicles) > 1:
        raise ScenarioError("formation.links", "a formation needs at least one link")
    if not rigid:
        apply_offsets(fm.get("offsets"), vehicles, ids)
    realism = parse_realism(data.get("realism"))
    if rigid and (realism.rotors or realism.wind or realism.sensor_noise or realism.ground_down_m is not None):
        raise ScenarioError("realism", "a rigid-body vehicle has no rotors, ground or wind, and its sensor "
                            "noise is not modelled; only realism.seed applies")
    name, description = parse_names(data, Path(source).stem if source else "scenario")
    scn = Scenario(
        name=name, description=description, law=law, duration_s=duration,
        control_rate_hz=sim.control_rate_hz, physics_rate_hz=sim.physics_rate_hz,
        matched_damping=sim.matched_damping, log_rate_hz=sim.log_rate_hz, reference=reference, vehicles=vehicles,
        links=links, delay_bound_s=bound, realism=realism, source=source, vehicle_type=vtype,
        attitude_reference=attitude_ref,
    )
    scn.verdicts = check_scenario(scn)
    return scn
