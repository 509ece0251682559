"""Ground-station side of the formation-upload protocol: upload to every vehicle, then commit
all or abort all; start and stop formation flight at one common time.

Upload: FORMATION_UPLOAD to each vehicle, answer its FORMATION_REQUESTs with FORMATION_CHUNKs,
collect each FORMATION_ACK (stage UPLOAD). Only when every vehicle has staged the version is it
committed everywhere; if any vehicle refuses or stops answering, every vehicle is told to abort,
and the formation each was flying stays the active one.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass

from autopilot.dialect import vtol_formation as m
from autopilot.swarm.upload import chunk_message, split_chunks

from .link import GroundLink

RESULTS = {v: k[len("FORMATION_RESULT_"):] for k, v in vars(m).items()
           if k.startswith("FORMATION_RESULT_") and isinstance(v, int) and not k.endswith("ENUM_END")}


@dataclass
class Outcome:
    ok: bool
    per_vehicle: dict[int, str]
    version: int
    seconds: float


def _collect_acks(link: GroundLink, ids: list[int], stage: int, send, timeout_s: float, retries: int,
                  version: int | None = None) -> dict[int, tuple[int, str, int]]:
    """Send (``send(sysid)``) and collect FORMATION_ACKs of ``stage``; resend to the silent ones."""
    acks: dict[int, tuple[int, str, int]] = {}

    def on(msg) -> None:
        if msg.get_type() == "FORMATION_ACK" and msg.stage == stage and msg.get_srcSystem() in ids:
            if version is None or msg.version == version or stage in (m.FORMATION_STAGE_START,
                                                                      m.FORMATION_STAGE_STOP):
                acks[msg.get_srcSystem()] = (msg.result, msg.text, msg.version)

    link.add_handler(on)
    try:
        for _ in range(retries):
            for s in ids:
                if s not in acks:
                    send(s)
            end = time.monotonic() + timeout_s
            while len(acks) < len(ids) and time.monotonic() < end:
                link.poll(0.01)
            if len(acks) == len(ids):
                break
    finally:
        link.remove_handler(on)
    return acks


def upload(link: GroundLink, text: str, ids: list[int], version: int | None = None, timeout_s: float = 3.0,
           retries: int = 3) -> Outcome:
    """Deliver ``text`` (a formation file) to every vehicle of ``ids``; commit all or abort all."""
    t0 = time.monotonic()
    data = text.encode()
    version = version or (int(time.time() * 1000) & 0x7FFFFFFF) or 1
    chunks = split_chunks(data)
    crc = zlib.crc32(data)

    def on_request(msg) -> None:
        if msg.get_type() == "FORMATION_REQUEST" and msg.version == version and msg.get_srcSystem() in ids:
            seq = msg.seq
            if 0 <= seq < len(chunks):
                link.send(msg.get_srcSystem(), chunk_message(msg.get_srcSystem(), version, seq, chunks[seq]))

    def announce(s: int) -> None:
        link.send(s, m.MAVLink_formation_upload_message(s, 1, version, len(data), crc, len(chunks)))

    link.add_handler(on_request)
    try:
        # the chunks flow while we wait: the timeout is per attempt of the whole transfer
        staged = _collect_acks(link, ids, m.FORMATION_STAGE_UPLOAD, announce, timeout_s, retries, version)
    finally:
        link.remove_handler(on_request)
    per: dict[int, str] = {}
    for s in ids:
        if s not in staged:
            per[s] = "no answer"
        elif staged[s][0] != m.FORMATION_RESULT_ACCEPTED:
            per[s] = f"{RESULTS.get(staged[s][0], staged[s][0])}: {staged[s][1]}"
    if per:  # not everyone has it: nobody switches
        _collect_acks(link, ids, m.FORMATION_STAGE_ABORT, lambda s: link.send(s, m.MAVLink_formation_command_message(
            s, 1, version, m.FORMATION_STAGE_ABORT, 0)), 0.5, 2, version)
        for s in ids:
            per.setdefault(s, "staged, then aborted (another vehicle failed)")
        return Outcome(False, per, version, time.monotonic() - t0)
    committed = _collect_acks(link, ids, m.FORMATION_STAGE_COMMIT, lambda s: link.send(
        s, m.MAVLink_formation_command_message(s, 1, version, m.FORMATION_STAGE_COMMIT, 0)), 1.0, retries, version)
    ok = True
    for s in ids:
        r = committed.get(s)
        if r is None or r[0] != m.FORMATION_RESULT_ACCEPTED:
            ok = False
            per[s] = "commit not acknowledged" if r is None else f"commit refused: {r[1]}"
        else:
            per[s] = f"version {version} active"
    return Outcome(ok, per, version, time.monotonic() - t0)


def switch(link: GroundLink, ids: list[int], start: bool, delay_s: float = 2.0, timeout_s: float = 0.5,
           retries: int = 3) -> Outcome:
    """START (or STOP) formation flight on every vehicle at now + delay_s (wall clock). Every vehicle
    must accept the same active version before that time, else every pending start is called off."""
    t0 = time.monotonic()
    stage = m.FORMATION_STAGE_START if start else m.FORMATION_STAGE_STOP
    at_us = int((time.time() + delay_s) * 1e6)
    acks = _collect_acks(link, ids, stage, lambda s: link.send(s, m.MAVLink_formation_command_message(
        s, 1, 0, stage, at_us)), timeout_s, retries)
    per: dict[int, str] = {}
    versions = {a[2] for a in acks.values() if a[0] == m.FORMATION_RESULT_ACCEPTED}
    for s in ids:
        a = acks.get(s)
        per[s] = "no answer" if a is None else (
            f"at +{delay_s:g} s, version {a[2]}" if a[0] == m.FORMATION_RESULT_ACCEPTED
            else f"{RESULTS.get(a[0], a[0])}: {a[1]}")
    ok = len(acks) == len(ids) and all(a[0] == m.FORMATION_RESULT_ACCEPTED for a in acks.values()) and len(
        versions) == 1
    if not ok and start:
        for s in ids:  # call the start off everywhere (before its time)
            v = acks.get(s, (0, "", 0))[2]
            link.send(s, m.MAVLink_formation_command_message(s, 1, v, m.FORMATION_STAGE_ABORT, 0))
        if len(versions) > 1:
            per = {s: f"{t} (vehicles hold different versions {sorted(versions)})" for s, t in per.items()}
    return Outcome(ok, per, versions.pop() if len(versions) == 1 else 0, time.monotonic() - t0)
