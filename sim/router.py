"""A Zenoh router the project starts itself (no zenohd is packaged): ``sitl router --listen EP``.

Vehicles on several hosts connect to it with ``sitl up --router EP``; their sessions then meet only
through the router (no peer-to-peer links, no scouting).
"""

from __future__ import annotations

import signal
import sys
import time


def serve(listen: list[str]) -> int:
    import zenoh

    from autopilot.swarm.bus import zenoh_config

    session = zenoh.open(zenoh_config(listen, [], mode="router"))
    stop = {"flag": False}

    def on_signal(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    print(f"zenoh router listening on {', '.join(listen)}", flush=True)
    while not stop["flag"]:
        time.sleep(0.2)
    session.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="sitl router")
    ap.add_argument("--listen", default="tcp/127.0.0.1:7446", help="endpoints, comma separated")
    args = ap.parse_args(argv)
    return serve([e for e in args.listen.split(",") if e])


if __name__ == "__main__":
    sys.exit(main())
