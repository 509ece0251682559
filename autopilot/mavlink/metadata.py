"""Component metadata (COMPONENT_METADATA -> general.json -> parameter metadata), served over FTP.

QGroundControl asks for COMPONENT_METADATA, downloads the general file named by its URI over
MAVLink FTP, and from it the parameter metadata in PX4's schema (``{"version": 1, "parameters":
[{name, type, shortDesc, longDesc, units, min, max, default, decimalPlaces, group}]}``), so that it
shows every parameter of this vehicle with its description, unit and range instead of its
bundled PX4 metadata. The files are made once from the parameter table; their CRC32 is the cache
key QGC keeps them under (it never checks the CRC against the content: a changed table gives a
changed CRC).
"""

from __future__ import annotations

import json
import zlib

from autopilot.dialect import vtol_formation as m
from autopilot.flight.params import TABLE, ParamDef

GENERAL_PATH = "etc/general.json"
PARAMS_PATH = "etc/parameters.json"
COMP_METADATA_TYPE_PARAMETER = 1
GROUPS = {  # name prefix -> QGC's parameter group
    "MIS": "Mission", "MPC": "Multicopter Position Control", "RTL": "Return Mode", "NAV": "Mission",
    "COM": "Commander", "CTL": "Tracking law (Theorems 4.1, 4.2)", "VEH": "Vehicle model", "SIM": "Simulation",
    "BAT": "Battery", "TEL": "Telemetry", "SYS": "System", "CAL": "Sensor Calibration", "GF": "Geofence",
    "FORM": "Formation", "MC": "Multicopter Attitude Control", "MAN": "Manual Control",
}


def _decimals(d: ParamDef) -> int:
    if d.integer:
        return 0
    step = min((abs(x) for x in (d.default, d.min, d.max) if x), default=1.0)
    return 3 if step < 0.1 else 2


def parameter_entry(d: ParamDef) -> dict:
    short, _, long = d.description.partition("; ")
    e = {"name": d.name, "type": "Int32" if d.integer else "Float", "shortDesc": short[:120],
         "min": d.min, "max": d.max, "default": int(d.default) if d.integer else d.default,
         "decimalPlaces": _decimals(d),
         "group": GROUPS.get(d.name.split("_")[0], "Other")}
    if d.choices:
        e["values"] = [{"value": c, "description": text} for c, text in d.choices]
    if long or len(short) > 120:
        e["longDesc"] = d.description
    if d.unit:
        e["units"] = d.unit
    if "restart" in d.description:
        e["rebootRequired"] = True
    return e


def parameters_json() -> bytes:
    return json.dumps({"version": 1, "parameters": [parameter_entry(d) for d in TABLE]}, indent=1).encode()


class ComponentMetadata:
    """The metadata files of the autopilot component and the COMPONENT_METADATA that points to them."""

    def __init__(self) -> None:
        params = parameters_json()
        general = json.dumps({"version": 1, "metadataTypes": [
            {"type": COMP_METADATA_TYPE_PARAMETER, "uri": f"mftp://{PARAMS_PATH}", "fileCrc": zlib.crc32(params)},
        ]}, indent=1).encode()
        self.files = {GENERAL_PATH: general, PARAMS_PATH: params}
        self.general_crc = zlib.crc32(general)

    def file(self, path: str) -> bytes | None:
        return self.files.get(path.lstrip("/"))

    def message(self, mav: m.MAVLink, time_boot_ms: int):
        return mav.component_metadata_encode(time_boot_ms, self.general_crc, f"mftp://{GENERAL_PATH}".encode())
