"""A fuzzer at a flying vehicle for 30 s at 600 frames/s: CRC-valid frames of every message id of the dialect with
random fields (commands and setters included, aimed at the vehicle, at broadcast and at other
system ids), random bytes, and frames with bad CRCs. The vehicle keeps flying where it was, its loop
does not slip, its mode, armed state and parameters do not change, and its counters show the drops."""

from __future__ import annotations

import json
import math
import random
import re
import socket
import struct
import time

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink.geodesy import Home
from autopilot.mavlink.px4_modes import custom_mode_parts, mode_from_px4
from tests.sitl.harness import NAN, AutopilotProcess, Client, M

FUZZ_S = 30.0
# frames per second: 18 000 in all (the fuzzer's own CPU on a 2-core machine, about two thirds of a core)
RATE_HZ = 600
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}
FLOATS = (0.0, 1.0, -1.0, NAN, math.inf, -math.inf, 1e38, -1e38, 21196.0, 400.0)


def _value(rng: random.Random, ftype: str, length: int):
    def one():
        if ftype in ("float", "double"):
            return rng.choice(FLOATS) if rng.random() < 0.3 else rng.uniform(-1e4, 1e4)
        lo, hi = INT_RANGES[ftype]
        return rng.choice((lo, hi, 0, 1)) if rng.random() < 0.3 else rng.randint(lo, hi)

    if ftype == "char":
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, max(1, length))))
    if length:
        return [one() for _ in range(length)]
    return one()


def _random_message(rng: random.Random, cls):
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = [_value(rng, t, lengths[name]) for name, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)]
    msg = cls(*args)
    if hasattr(msg, "target_system"):
        msg.target_system = rng.choice((1, 1, 1, 0, 2, 255))
    if cls is m.MAVLink_set_mode_message and mode_from_px4(*custom_mode_parts(msg.custom_mode)) is not None:
        msg.custom_mode = 0  # a valid mode by chance would be a legitimate command, not fuzz
    return msg


def _state(c: Client) -> tuple:
    hb = c.latest("HEARTBEAT")
    return hb.custom_mode, bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _params(c: Client) -> dict[str, float]:
    c.conn.mav.param_request_list_send(c.target, 1)
    out: dict[str, float] = {}
    end = time.monotonic() + 15
    while time.monotonic() < end:
        p = c.recv("PARAM_VALUE", 1.0)
        if p is None:
            continue
        out[p.param_id] = p.param_value
        if len(out) == p.param_count:
            break
    return out


def test_fuzzed_frames_change_nothing_and_are_counted(tmp_path):
    rng = random.Random(20261215)
    classes = [m.mavlink_map[k] for k in sorted(m.mavlink_map)]
    with AutopilotProcess(tmp_path / "state") as ap:
        c = Client(ap.gcs_port)
        c.wait_heartbeat()
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, Home().alt_m + 5) == M.MAV_RESULT_ACCEPTED
        hold = c.wait_for(lambda p: abs(p.z + 5) < 0.15 and abs(p.vz) < 0.1, 30)
        before_state, before_params = _state(c), _params(c)
        assert len(before_params) > 40
        # the fuzzer speaks from its own socket to both of the vehicle's links
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        ports = [int(x) for x in re.findall(r"(?:gcs|api) link 127\.0\.0\.1:(\d+)", ap.banner)]
        assert len(ports) == 2, ap.banner
        targets = [("127.0.0.1", p) for p in ports]
        mav = m.MAVLink(None, srcSystem=rng.choice((255, 254, 1)), srcComponent=190)
        sent = {"frames": 0, "junk": 0, "bad_crc": 0}
        t_end = time.monotonic() + FUZZ_S
        ids = set()
        while time.monotonic() < t_end:
            t0 = time.monotonic()
            for _ in range(RATE_HZ // 10):
                kind = rng.random()
                if kind < 0.8:
                    cls = rng.choice(classes)
                    ids.add(cls.id)
                    try:
                        frame = bytes(_random_message(rng, cls).pack(mav))
                    except (struct.error, OverflowError, ValueError, TypeError):
                        continue
                    sent["frames"] += 1
                elif kind < 0.9:
                    frame = bytes(rng.randrange(256) for _ in range(rng.randint(1, 300)))
                    sent["junk"] += 1
                else:
                    frame = bytearray(_random_message(rng, m.MAVLink_command_long_message).pack(mav))
                    frame[-1] ^= 0xFF
                    frame = bytes(frame)
                    sent["bad_crc"] += 1
                for addr in targets:
                    s.sendto(frame, addr)
            time.sleep(max(0.0, 0.1 - (time.monotonic() - t0)))
        s.close()
        assert len(ids) > 0.9 * len(classes)  # (nearly) every message id of the dialect
        time.sleep(1.0)
        after_state, after_params = _state(c), _params(c)
        pos = c.latest("LOCAL_POSITION_NED")
        assert after_state == before_state
        assert after_params == before_params
        assert math.hypot(pos.x - hold.x, pos.y - hold.y) < 0.5 and abs(pos.z - hold.z) < 0.5
        c.close()
    stats = json.loads(next((tmp_path / "state").glob("vehicle-*/loop_stats.json")).read_text())
    print(f"fuzzed {sent} ({len(ids)} message ids) -> vehicle counted rx_bad {stats['rx_bad']}, "
          f"rx_unknown {stats['rx_unknown']}, loop faults {stats['loop_faults']}, slips {stats['slips']}")
    assert stats["slips"] == 0 and stats["loop_faults"] == 0
    assert stats["rx_bad"] >= sent["bad_crc"] and stats["rx_bad"] > 0.5 * sent["junk"]
