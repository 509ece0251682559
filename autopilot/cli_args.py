"""Command-line pieces shared by the commands: the values of the vehicle process (``autopilot``) and
the served plant (``sitl plant``), ``--home LAT,LON,ALT``, ``--spawn N,E`` (metres, NED) and
``--param NAME=VALUE``, each raising ``argparse.ArgumentTypeError`` with the option's expected form
when the text is not that; and :func:`stop_on_signals`, how every long-running command stops."""

from __future__ import annotations

import argparse
import math
import signal
import threading
from collections.abc import Callable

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


def stop_on_signals() -> Callable[[], bool]:
    """From now on SIGINT and SIGTERM ask a command's loop to stop (handlers are set only in the main
    thread, where Python allows them): the returned callable tells whether one came."""
    asked = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: asked.set())
    return asked.is_set
