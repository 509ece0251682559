"""MAVLink 2 signing without sockets: the verifier's order (signature, then timestamp), replays, the
unsigned exceptions, key files, and SETUP_SIGNING on a vehicle over MemoryLinks."""

from __future__ import annotations

import os

import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink.signing import SigningKey, Verifier, split_frames, timestamp_now
from autopilot.swarm.auth import write_key_file
from tests.unit.drive import pump

KEY = SigningKey.from_passphrase("a swarm's secret")


def _signed(msg, key: SigningKey = KEY, ts: int | None = None, sysid: int = 255) -> bytes:
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=190)
    mav.signing.secret_key = key.secret
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = timestamp_now() if ts is None else ts
    return bytes(msg.pack(mav))


def _hb():
    return m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def test_signature_first_then_timestamp_and_replays():
    v = Verifier(KEY)
    now = timestamp_now()
    genuine = _signed(_hb(), ts=now)
    assert v.check(genuine) is None
    assert v.check(genuine) == "replay"  # the same frame again
    # pymavlink's weakness: a forged frame stamped far ahead, bad signature, same stream
    forged = bytearray(_signed(_hb(), ts=now + 1))
    forged[-12:-6] = (2**47).to_bytes(6, "little")
    assert v.check(bytes(forged)) == "bad signature"
    assert v.check(_signed(_hb(), ts=now + 2)) is None  # the genuine stream goes on
    assert v.check(_signed(_hb(), key=SigningKey.from_passphrase("other"))) == "bad signature"
    # a new stream more than a minute behind the local clock is a replay of an old recording
    assert v.check(_signed(_hb(), ts=now - 61 * 100_000, sysid=7)) == "replay"
    assert v.check(_signed(_hb(), ts=now - 30 * 100_000, sysid=8)) is None
    # unsigned: refused, but RADIO_STATUS (a radio cannot sign)
    plain = m.MAVLink(None, srcSystem=255, srcComponent=190)
    assert v.check(bytes(_hb().pack(plain))) == "unsigned"
    assert v.check(bytes(m.MAVLink_radio_status_message(200, 190, 50, 40, 30, 0, 0).pack(plain))) is None
    assert (v.stats.accepted, v.stats.replayed, v.stats.bad_signature, v.stats.unsigned) == (3, 2, 2, 1)


def test_frames_split_from_a_datagram_with_junk():
    a, b = _signed(_hb()), bytes(_hb().pack(m.MAVLink(None)))
    frames, junk = split_frames(b"\x01\x02" + a + b + a[:5])
    assert frames == [a, b] and junk == 2 + 5


def test_key_files_are_private_and_never_printed(tmp_path):
    f = tmp_path / "k"
    write_key_file(f, "pass phrase")
    assert os.stat(f).st_mode & 0o777 == 0o600
    assert SigningKey.from_file(f) == SigningKey.from_passphrase("pass phrase")
    os.chmod(f, 0o640)
    with pytest.raises(ValueError, match="chmod 600"):
        SigningKey.from_file(f)
    assert "pass" not in repr(SigningKey.from_passphrase("pass phrase"))


def test_setup_signing_on_a_vehicle(make_vehicle):
    v = make_vehicle()
    gcs = v.links[0]
    setup = gcs.client.setup_signing_encode(1, 1, list(KEY.secret), timestamp_now())
    gcs.feed(setup)
    pump(v)
    assert v.signing_key == KEY and all(ln.signing is not None for ln in v.links)
    assert (v.state_dir / "signing.key").read_text().startswith("hex:")
    assert os.stat(v.state_dir / "signing.key").st_mode & 0o777 == 0o600
    # now an unsigned command is refused, a signed one taken
    arm = m.MAVLink_command_long_message(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    gcs.feed(arm)
    pump(v)
    assert not v.modes.armed and gcs.stats.rx_refused_signing == 1
    gcs.feed(_signed(arm))
    pump(v)
    assert v.modes.armed
    # an unsigned SETUP_SIGNING cannot take the vehicle over; a signed one with zeros turns signing off
    other = SigningKey.from_passphrase("intruder")
    gcs.feed(gcs.client.setup_signing_encode(1, 1, list(other.secret), timestamp_now()))
    pump(v)
    assert v.signing_key == KEY
    gcs.feed(_signed(m.MAVLink_setup_signing_message(1, 1, [0] * 32, 0)))
    pump(v)
    assert v.signing_key is None and not (v.state_dir / "signing.key").exists()
    assert not any(KEY.secret.hex() in t for _, t in v.statustexts)
