"""Processes that try to get into a TLS run through its router, for tests/test_multihost.py:
`python tests/intruder.py listen ROUTER PREFIX KEY... --ca OURS [--theirs DIR]` and
`python tests/intruder.py forge ROUTER PREFIX --certs DIR --as NAME KEY...`.

- `listen`: a peer that connects to ROUTER trusting our authority `--ca`, presenting no
  certificate or (`--theirs`) one named `sensor` of another authority, and subscribes to
  `PREFIX/**` and to each KEY (under PREFIX: keys the sensor's certificate may receive,
  which the access control would let through); a peer opens even when it cannot link, and
  keeps trying;
- `forge`: a certified client (mutual TLS as NAME of `--certs`) that puts garbage on each KEY
  (under PREFIX) every 20 ms, through publishers, which send where they know of a subscriber.
Each prints `ready`, then runs until SIGTERM and prints one JSON line: the samples it heard
(`listen`) or the puts it made and how many of them had a matching subscriber (`forge`),
and the routers and peers it was linked with.
"""

import argparse
import json
import signal
import sys
import threading
from pathlib import Path

import zenoh

from cpsnav.deploy.tls import apply_tls
from cpsnav.zenoh_session import client_config, close_quietly

PUT_PERIOD_S = 0.02


def _listener_config(router: str, ca: Path, theirs: Path | None) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("connect/endpoints", json.dumps([router]))
    if theirs is not None:
        apply_tls(config, theirs, "sensor", verify_name=False)
    config.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(ca)))
    return config


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=["listen", "forge"])
    p.add_argument("router")
    p.add_argument("prefix")
    p.add_argument("keys", nargs="*")
    p.add_argument("--ca", type=Path)
    p.add_argument("--theirs", type=Path)
    p.add_argument("--certs", type=Path)
    p.add_argument("--as", dest="name")
    args = p.parse_args()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.role == "listen":
        session = zenoh.open(_listener_config(args.router, args.ca, args.theirs))
    else:
        session = zenoh.open(client_config(args.router, None, False, args.certs, args.name))
    heard: list[str] = []
    try:
        result: dict = {}
        if args.role == "listen":
            subs = [session.declare_subscriber(f"{args.prefix}/{k}",
                                               lambda s: heard.append(str(s.key_expr)))
                    for k in ["**", *args.keys]]
            print("ready", flush=True)
            stop.wait()
            for sub in subs:
                sub.undeclare()
            result["heard"] = heard
        else:
            pubs = [session.declare_publisher(f"{args.prefix}/{k}") for k in args.keys]
            print("ready", flush=True)
            puts = matched = 0
            while not stop.wait(PUT_PERIOD_S):
                for pub in pubs:
                    matched += pub.matching_status.matching
                    pub.put(b"forged")
                    puts += 1
            result.update(puts=puts, matched=matched)
        result["routers"] = len(session.info.routers_zid())
        result["peers"] = len(session.info.peers_zid())
        print(json.dumps(result), flush=True)
    finally:
        close_quietly(session)
    return 0


if __name__ == "__main__":
    sys.exit(main())
