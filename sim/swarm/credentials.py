"""``sitl credentials DIR -n N``: make the swarm's Zenoh credentials (see autopilot.swarm.credentials).

A certificate authority, the router's certificate (for 127.0.0.1, localhost and every ``--host``),
and for each vehicle 1..N and the lockstep clock a certificate (common name = its user name), a
private key and a random password; the router's user:password dictionary. Certificates are made
with the ``openssl`` command (OpenSSL 1.1.1 or later: P-256 keys, ten years). Running it again adds
the missing identities and keeps the existing ones (a CA is never replaced).
"""

from __future__ import annotations

import ipaddress
import os
import secrets
import shutil
import subprocess
import tempfile
from pathlib import Path

from autopilot.swarm.auth import write_key_file
from autopilot.swarm.credentials import CredentialsError, read_users, vehicle_identity

DAYS = 3650


def _openssl(*args: str) -> None:
    exe = shutil.which("openssl")
    if exe is None:
        raise CredentialsError("the openssl command is needed to make certificates (apt install openssl)")
    r = subprocess.run([exe, *args], capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        raise CredentialsError(f"openssl {args[0]}: {r.stderr.strip()[-400:]}")


def _new_key(path: Path) -> None:
    # the key is written by openssl under a 0077 umask: 0600 from the start
    old = os.umask(0o077)
    try:
        _openssl("genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out", str(path))
    finally:
        os.umask(old)


def _sign(d: Path, name: str, sans: list[str]) -> None:
    """NAME.key and NAME.pem signed by the CA, with these subject alternative names."""
    _new_key(d / f"{name}.key")
    with tempfile.TemporaryDirectory() as tmp:
        csr, ext = Path(tmp) / "req.csr", Path(tmp) / "ext.cnf"
        _openssl("req", "-new", "-key", str(d / f"{name}.key"), "-subj", f"/CN={name}", "-out", str(csr))
        ext.write_text("basicConstraints=CA:FALSE\nkeyUsage=digitalSignature\n"
                       "extendedKeyUsage=serverAuth,clientAuth\n"
                       + (f"subjectAltName={','.join(sans)}\n" if sans else ""))
        _openssl("x509", "-req", "-in", str(csr), "-CA", str(d / "ca.pem"), "-CAkey", str(d / "ca.key"),
                 "-set_serial", str(secrets.randbits(63)), "-days", str(DAYS), "-extfile", str(ext),
                 "-out", str(d / f"{name}.pem"))


def make_credentials(directory: Path, n: int, hosts: list[str] = ()) -> list[str]:
    """Make (or complete) DIR for vehicles 1..n, the clock and the router; returns the identities
    made now. ``hosts``: the router's addresses or names besides 127.0.0.1 and localhost."""
    if not 1 <= n <= 250:
        raise CredentialsError("-n: 1..250 vehicles (MAVLink system ids)")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    made: list[str] = []
    if not (d / "ca.pem").exists():
        _new_key(d / "ca.key")
        _openssl("req", "-x509", "-new", "-key", str(d / "ca.key"), "-subj", "/CN=sitl swarm CA",
                 "-days", str(DAYS), "-addext", "basicConstraints=critical,CA:TRUE",
                 "-addext", "keyUsage=critical,keyCertSign,cRLSign", "-out", str(d / "ca.pem"))
        made.append("ca")
    sans = ["IP:127.0.0.1", "DNS:localhost"]
    for h in hosts:
        try:
            ipaddress.ip_address(h)
            sans.append(f"IP:{h}")
        except ValueError:
            sans.append(f"DNS:{h}")
    if not (d / "router.pem").exists():
        _sign(d, "router", sans)
        made.append("router")
    users = read_users(d / "users.txt") if (d / "users.txt").exists() else {}
    for name in [vehicle_identity(i) for i in range(1, n + 1)] + ["clock"]:
        if not (d / f"{name}.pem").exists():
            _sign(d, name, [])
            made.append(name)
        if name not in users:
            users[name] = secrets.token_urlsafe(24)
            write_key_file(d / f"{name}.pass", users[name])
    write_key_file(d / "users.txt", "\n".join(f"{u}:{p}" for u, p in sorted(users.items())))
    return made
