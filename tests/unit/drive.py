"""Driving a vehicle in memory: one pass of message handling, a command and its ack, flight time."""

from __future__ import annotations

from autopilot.vehicle import Vehicle


def pump(v: Vehicle, now: float = 0.0) -> None:
    """One pass of the loop's message handling (what run() does with readable links)."""
    for link in v.links:
        for msg in link.receive(now):
            v.handle(msg, link, now)
    for out in v.formation_server.tick(now):
        v.links[0].send(out)


def send_command(v: Vehicle, cmd: int, *p: float) -> int:
    """COMMAND_LONG ``cmd`` (params ``p``, the rest 0) from the ground-station link; its ACK's result."""
    gcs = v.links[0]
    gcs.feed(gcs.client.command_long_encode(v.sysid, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p)))))
    pump(v)
    acks = [a for a in gcs.sent("COMMAND_ACK") if a.command == cmd]
    assert len(acks) == 1, acks
    return acks[0].result


def fly(v: Vehicle, seconds: float) -> None:
    """``seconds`` of the tracking loop in batches of 5 periods."""
    for _ in range(int(seconds / (5 * v.dt_ctrl))):
        v.control_batch(5)
