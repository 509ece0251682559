"""Command-line values shared by the vehicle process (``autopilot``) and the served plant (``sitl plant``):
``--home LAT,LON,ALT``, ``--spawn N,E`` (metres, NED) and ``--param NAME=VALUE``. Each raises
``argparse.ArgumentTypeError`` with the option's expected form when the text is not that."""

from __future__ import annotations

import argparse
import math

from .mavlink.geodesy import Home


def parse_home(s: str) -> Home:
    try:
        lat, lon, alt = (float(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--home must be LAT,LON,ALT, got {s!r}") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"--home out of range: {s}")
    return Home(lat, lon, alt)


def parse_spawn(s: str) -> tuple[float, float]:
    try:
        n, e = (float(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--spawn must be N,E in metres, got {s!r}") from None
    if not (math.isfinite(n) and math.isfinite(e) and math.hypot(n, e) <= 10000):
        raise argparse.ArgumentTypeError(f"--spawn out of range: {s}")
    return n, e


def parse_param(s: str) -> tuple[str, float]:
    name, _, value = s.partition("=")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--param must be NAME=VALUE, got {s!r}") from None
