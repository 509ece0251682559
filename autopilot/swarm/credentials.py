"""Zenoh's own security for the router set-up of several hosts: user/password authentication, TLS
with client certificates (mutual TLS), and access control on the router, so that a session without
the swarm's credentials cannot join the bus and a vehicle cannot publish as another.

A credentials directory (made by ``sitl credentials DIR -n N``) holds::

    ca.pem, ca.key        the swarm's certificate authority (ca.key: keep it where credentials are made)
    router.pem/.key       the router's certificate (subject alternative names: the hosts it serves on)
    users.txt             the router's user:password dictionary (zenoh's usrpwd ``dictionary_file``)
    NAME.pem/.key/.pass   one identity: "vehicle-N" (vehicle sysid N) or "clock" (the lockstep clock):
                          its certificate (common name NAME), its key, its password for user NAME

A vehicle's host needs only ca.pem and that vehicle's three files. Private keys, passwords and the
dictionary must be mode 0600 (refused otherwise, as the bus key is).

The router's access control (:func:`router_acl`, default deny): every authenticated session may
subscribe under ``sitl/``; user ``vehicle-N`` may publish only its own state
(``sitl/*/*/state/N``) and its own lockstep DONE (``sitl/*/clock/done/N``); user ``clock`` only the
lockstep GO. When the router listens on TLS only, a subject also needs the certificate whose common
name is its user name. The vehicles meet only through the router (client mode), so the router's
rules are the bus's rules; the per-packet MAC (:mod:`autopilot.swarm.auth`) still authenticates the
swarm end to end.
"""

from __future__ import annotations

import json
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

IDENTITY_RE = re.compile(r"^(vehicle-([1-9][0-9]{0,2})|clock)$")


class CredentialsError(ValueError):
    """A credentials directory that cannot be used (missing file, open permissions, bad name)."""


def vehicle_identity(sysid: int) -> str:
    return f"vehicle-{sysid}"


def _private(path: Path) -> Path:
    """``path``, refused if missing or readable by group or others."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise CredentialsError(f"{path}: no such file (make credentials with `sitl credentials`)") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise CredentialsError(f"{path} is readable by others (mode {stat.S_IMODE(st.st_mode):o}): chmod 600 {path}")
    return path


def _public(path: Path) -> Path:
    if not path.is_file():
        raise CredentialsError(f"{path}: no such file (make credentials with `sitl credentials`)")
    return path


def read_users(path: Path) -> dict[str, str]:
    """The router's dictionary: {user: password}, one ``user:password`` per line."""
    users: dict[str, str] = {}
    for n, line in enumerate(_private(path).read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not sep or not user or not password:
            raise CredentialsError(f"{path}:{n}: expected user:password")
        users[user] = password
    return users


@dataclass(frozen=True)
class BusCredentials:
    """One identity's credentials in ``directory``: ``name`` is "vehicle-N", "clock" or "router"."""

    directory: Path
    name: str

    def __post_init__(self) -> None:
        if self.name != "router" and not IDENTITY_RE.match(self.name):
            raise CredentialsError(f"identity {self.name!r}: expected vehicle-N (N 1..250), clock or router")

    def file(self, suffix: str) -> Path:
        return Path(self.directory) / f"{self.name}{suffix}"

    def password(self) -> str:
        text = _private(self.file(".pass")).read_text(encoding="utf-8").strip()
        if not text:
            raise CredentialsError(f"{self.file('.pass')} is empty")
        return text

    def check(self, listen: list[str], connect: list[str]) -> None:
        """Every file these endpoints need is there with the right mode (CredentialsError if not)."""
        tls = any(e.startswith("tls/") for e in listen + connect)
        if self.name == "router":
            read_users(Path(self.directory) / "users.txt")
            if tls:
                _private(self.file(".key"))
        else:
            self.password()
            if tls:
                _private(self.file(".key"))
        if tls:
            _public(self.file(".pem"))
            _public(Path(self.directory) / "ca.pem")

    def apply(self, config, listen: list[str], connect: list[str]) -> None:
        """Insert this identity's authentication into a zenoh.Config (router: the dictionary, the
        listening certificate and the access control; others: user, password, client certificate)."""
        d = Path(self.directory)
        tls = any(e.startswith("tls/") for e in listen + connect)

        def put(key: str, value) -> None:
            config.insert_json5(key, json.dumps(value))

        if tls:
            put("transport/link/tls/root_ca_certificate", str(_public(d / "ca.pem")))
            put("transport/link/tls/enable_mtls", True)
        if self.name == "router":
            users_txt = d / "users.txt"
            users = read_users(users_txt)
            put("transport/auth/usrpwd/dictionary_file", str(users_txt))
            if tls:
                put("transport/link/tls/listen_private_key", str(_private(self.file(".key"))))
                put("transport/link/tls/listen_certificate", str(_public(self.file(".pem"))))
            tls_only = bool(listen) and all(e.startswith("tls/") for e in listen)
            put("access_control", router_acl(sorted(users), with_certificates=tls_only))
        else:
            put("transport/auth/usrpwd/user", self.name)
            put("transport/auth/usrpwd/password", self.password())
            if tls:
                put("transport/link/tls/connect_private_key", str(_private(self.file(".key"))))
                put("transport/link/tls/connect_certificate", str(_public(self.file(".pem"))))


def router_acl(users: list[str], with_certificates: bool = False) -> dict:
    """The router's access_control section for these user names (see the module docstring)."""
    rules = [
        {"id": "subscribe", "permission": "allow", "flows": ["ingress"], "messages": ["declare_subscriber"],
         "key_exprs": ["sitl/**"]},
        {"id": "forward", "permission": "allow", "flows": ["egress"], "messages": ["put", "declare_subscriber"],
         "key_exprs": ["sitl/**"]},
        {"id": "clock", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": ["sitl/*/clock/go"]},
    ]
    subjects = [{"id": "everyone"}]
    policies = [{"rules": ["forward"], "subjects": ["everyone"]}]
    members = []
    for user in users:
        m = IDENTITY_RE.match(user)
        if not m:
            continue  # a user the dictionary knows but the swarm does not: authenticated, may do nothing
        subject = {"id": user, "usernames": [user]}
        if with_certificates:
            subject["cert_common_names"] = [user]
        subjects.append(subject)
        members.append(user)
        if m.group(2):
            sysid = m.group(2)
            rules.append({"id": f"publish-{user}", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
                          "key_exprs": [f"sitl/*/*/state/{sysid}", f"sitl/*/clock/done/{sysid}"]})
            policies.append({"rules": [f"publish-{user}"], "subjects": [user]})
        else:
            policies.append({"rules": ["clock"], "subjects": [user]})
    if members:
        policies.append({"rules": ["subscribe"], "subjects": members})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
