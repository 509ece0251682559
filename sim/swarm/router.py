"""A Zenoh router the project starts itself (no zenohd is packaged): ``sitl router --listen EP``.

Vehicles on several hosts connect to it with ``sitl up --router EP``; their sessions then meet only
through the router (no peer-to-peer links, no scouting).
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path


def serve(listen: list[str], credentials_dir: Path | None = None) -> int:
    """Run until SIGTERM or SIGINT. ``credentials_dir`` (sitl credentials): only the swarm's
    identities may connect (user/password; certificates on tls/ endpoints), each vehicle may publish
    only its own state (autopilot.swarm.credentials.router_acl)."""
    import zenoh

    from autopilot.swarm.bus import zenoh_config
    from autopilot.swarm.credentials import BusCredentials, CredentialsError

    creds = None
    if credentials_dir is not None:
        creds = BusCredentials(credentials_dir, "router")
        try:
            creds.check(listen, [])
        except CredentialsError as e:
            print(f"sitl router: {e}", file=sys.stderr)
            return 2
    try:
        session = zenoh.open(zenoh_config(listen, [], mode="router", credentials=creds))
    except zenoh.ZError as e:
        print(f"sitl router: {e}", file=sys.stderr)
        return 1
    stop = {"flag": False}

    def on_signal(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    how = " with the swarm's credentials and access control" if creds is not None else ""
    print(f"zenoh router listening on {', '.join(listen)}{how}", flush=True)
    while not stop["flag"]:
        time.sleep(0.2)
    session.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="sitl router")
    ap.add_argument("--listen", default="tcp/127.0.0.1:7446", help="endpoints, comma separated")
    ap.add_argument("--credentials", type=Path, help="the swarm's credentials directory (sitl credentials)")
    args = ap.parse_args(argv)
    return serve([e for e in args.listen.split(",") if e], args.credentials)


if __name__ == "__main__":
    sys.exit(main())
