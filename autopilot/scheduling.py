"""The scheduling a swarm of vehicle processes on a few cores needs.

The main thread runs a little below zenoh's threads (niceness MAIN_THREAD_NICE, env
SITL_VEHICLE_NICE) and zenoh's threads ask for short time slices (BUS_SLICE_US, env
SITL_BUS_SLICE_US, 0 = the kernel's default); the README's bus benchmark section has the figures.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from pathlib import Path

# the main thread's niceness relative to the bus threads (see yield_to_bus_threads); 0 turns it off
MAIN_THREAD_NICE = int(os.environ.get("SITL_VEHICLE_NICE", "10"))
BUS_SLICE_US = int(os.environ.get("SITL_BUS_SLICE_US", "100"))  # 0: the kernel's default slices


class _SchedAttr(ctypes.Structure):
    """Linux ``struct sched_attr`` (sched_setattr(2))."""

    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32), ("sched_flags", ctypes.c_uint64),
                ("sched_nice", ctypes.c_int32), ("sched_priority", ctypes.c_uint32),
                ("sched_runtime", ctypes.c_uint64), ("sched_deadline", ctypes.c_uint64),
                ("sched_period", ctypes.c_uint64), ("sched_util_min", ctypes.c_uint32),
                ("sched_util_max", ctypes.c_uint32)]


_SYS_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274}.get(os.uname().machine)


def _set_slice(tid: int, nice: int, slice_ns: int) -> bool:
    """SCHED_OTHER at ``nice`` with a requested time slice (EEVDF, Linux >= 6.12; older kernels
    ignore the slice). False where the call is not available."""
    if _SYS_SCHED_SETATTR is None or sys.platform != "linux":
        return False
    try:
        attr = _SchedAttr(size=ctypes.sizeof(_SchedAttr), sched_policy=0, sched_nice=nice, sched_runtime=slice_ns)
        return ctypes.CDLL(None, use_errno=True).syscall(_SYS_SCHED_SETATTR, tid, ctypes.byref(attr), 0) == 0
    except (OSError, AttributeError):
        return False


def yield_to_bus_threads() -> None:
    """Schedule this process for a swarm sharing a few cores, once zenoh's threads exist.

    The main thread runs a little below zenoh's threads (niceness MAIN_THREAD_NICE): a packet is
    then handed over when it arrives, not when the cores are free of other vehicles' control loops
    (which have slack: a batch is 10 ms). And zenoh's threads ask for a short time slice
    (BUS_SLICE_US): Linux's EEVDF scheduler lets a running thread finish its slice (1.4 ms by
    default on 2 cores) before a woken one runs unless the woken one's slice is shorter, which is
    where the bus's latency tail came from (bench/bus.py, A/B in alternation: 16-vehicle p99 about
    a third lower with 100 us). The zero-delay Chapter 5 formations at 1 kHz and 2x real time
    lost their 5 mm agreement with the runner in 2 of 3 full test runs with short slices. Those
    vehicles (2000 law periods and 1500 bus packets a second each) slip behind the swarm's clock
    by more than 100 ms of sim time 8-14 times a run even when they pass, beyond the 50 ms a
    zero-delay link is predicted for: the likely cause, so the tests fly them at 1x."""
    me = threading.get_native_id()
    if MAIN_THREAD_NICE > 0:
        try:
            os.setpriority(os.PRIO_PROCESS, me, MAIN_THREAD_NICE)
        except (OSError, AttributeError):
            pass
    if BUS_SLICE_US <= 0:
        return
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return
    for t in tasks:
        try:
            name = Path(f"/proc/self/task/{t}/comm").read_text().strip()
        except OSError:
            continue
        if int(t) != me and name.split("-")[0] in ("rx", "tx", "app"):  # zenoh's runtime threads
            _set_slice(int(t), os.getpriority(os.PRIO_PROCESS, int(t)), BUS_SLICE_US * 1000)
