"""The parameter protocol's client side for ``gcs param``: read every parameter of a vehicle, read
one, set one (the vehicle's PARAM_VALUE echo and the STATUSTEXT of a refusal)."""

from __future__ import annotations

import time

from autopilot.mavlink.params_protocol import from_wire


def read_all(link, sysid: int, timeout_s: float, retries: int) -> dict[str, float]:
    """Every parameter of vehicle ``sysid`` (PARAM_REQUEST_LIST, asked again ``retries`` times while
    PARAM_VALUEs are missing after ``timeout_s`` s): name -> value."""
    values: dict[str, float] = {}
    count = {"n": None}

    def on_msg(msg) -> None:
        # _HASH_CHECK (index 65535, PX4 sends it with the list) is the list's hash, not a parameter
        if msg.get_type() == "PARAM_VALUE" and msg.get_srcSystem() == sysid and msg.param_index != 65535:
            values[msg.param_id] = from_wire(msg.param_value, msg.param_type)
            count["n"] = msg.param_count

    link.add_handler(on_msg)
    try:
        link.send(sysid, link.mav.param_request_list_encode(sysid, 1))
        for _ in range(retries + 1):
            end = time.monotonic() + timeout_s
            while time.monotonic() < end and (count["n"] is None or len(values) < count["n"]):
                link.poll(0.02)
            if count["n"] is not None and len(values) >= count["n"]:
                break
            link.send(sysid, link.mav.param_request_list_encode(sysid, 1))
    finally:
        link.remove_handler(on_msg)
    return values


def exchange(link, sysid: int, name: str, value: float | None, timeout_s: float,
             retries: int) -> tuple[float | None, str]:
    """PARAM_REQUEST_READ (value None) or PARAM_SET; the vehicle's PARAM_VALUE and any STATUSTEXT."""
    from autopilot.dialect import vtol_formation as m

    got: dict[str, float] = {}
    text = {"t": ""}

    def on_msg(msg) -> None:
        if msg.get_srcSystem() != sysid:
            return
        if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
            got["v"] = from_wire(msg.param_value, msg.param_type)
        elif msg.get_type() == "STATUSTEXT" and name in msg.text:
            text["t"] = msg.text

    link.add_handler(on_msg)
    try:
        for _ in range(retries):
            if value is None:
                link.send(sysid, link.mav.param_request_read_encode(sysid, 1, name.encode(), -1))
            else:
                link.send(sysid, link.mav.param_set_encode(sysid, 1, name.encode(), value, m.MAV_PARAM_TYPE_REAL32))
            end = time.monotonic() + timeout_s
            while "v" not in got and time.monotonic() < end:
                link.poll(0.02)
            if "v" in got:
                # a refusal's STATUSTEXT may come just after the echo
                end = time.monotonic() + 0.1
                while not text["t"] and time.monotonic() < end:
                    link.poll(0.02)
                break
    finally:
        link.remove_handler(on_msg)
    return got.get("v"), text["t"]
