"""The formation/scenario spec: one schema, one parser (one function per section), the theorem
checks, the built-in files and the plant parameters as plain data.

At the bottom of the stack (it imports only ``autopilot.control``): the runner, the launcher, the
vehicle process and the ground station all parse a file with :func:`load_scenario` /
:func:`parse_text` once and pass the :class:`Scenario` on.
"""

from .checks import check_scenario, failed
from .fields import ScenarioError
from .files import builtin_names, builtin_path, load_scenario, parse_scenario, parse_text, read_text, resolve
from .latency import LinkEmulation, parse_latency_spec, with_latency
from .model import AIR_START_MIN_ALT_M, Link, Realism, Scenario, VehicleSetup, air_start_offset, translated

__all__ = [
    "AIR_START_MIN_ALT_M", "Link", "LinkEmulation", "Realism", "Scenario", "ScenarioError", "VehicleSetup",
    "air_start_offset", "builtin_names", "builtin_path", "check_scenario", "failed", "load_scenario",
    "parse_latency_spec", "parse_scenario", "parse_text", "read_text", "resolve", "translated", "with_latency",
]
