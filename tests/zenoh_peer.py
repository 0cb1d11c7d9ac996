"""Publisher and subscriber processes for the shim's loopback test (run as scripts).

pub: waits for the shim's readiness token, sends probes until the subscriber is ready, sends
     one DELETE (a message the shim must count and drop), then messages "0".."N-1".
sub: one wildcard subscriber over the shim's outputs; declares its readiness token on the
     first probe (which proves the shim -> subscriber path), collects data indices until it
     has `--expect` of them (plus a short linger for extras) or times out, then prints JSON.
"""

import argparse
import json
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cpsnav.zenoh_session import TokenWatch, open_session, wait_for_liveliness  # noqa: E402


def run_pub(args: argparse.Namespace) -> int:
    with open_session(connect=[args.connect]) as session:
        if not wait_for_liveliness(session, args.shim_ready, 20.0):
            print("pub: shim not ready", file=sys.stderr)
            return 1
        probe = session.declare_publisher(args.probe_key)
        sub_ready = TokenWatch(session, args.sub_ready)
        deadline = time.monotonic() + 20.0
        while not sub_ready.wait(0.02):
            probe.put(b"probe")
            if time.monotonic() > deadline:
                print("pub: subscriber not ready", file=sys.stderr)
                return 1
        sub_ready.close()
        data = session.declare_publisher(args.data_key)
        session.delete(args.data_key)
        for i in range(args.count):
            data.put(str(i).encode())
            time.sleep(args.period)
        wait_for_liveliness(session, args.sub_done, 30.0)
    return 0


def run_sub(args: argparse.Namespace) -> int:
    received: list[int] = []
    enough = threading.Event()
    lock = threading.Lock()
    with open_session(connect=[args.connect]) as session:
        state = {"token": None}

        def on_sample(sample) -> None:
            key = str(sample.key_expr)
            with lock:
                if key == args.probe_key and state["token"] is None:
                    state["token"] = session.liveliness().declare_token(args.sub_ready)
                elif key == args.data_key:
                    received.append(int(sample.payload.to_bytes()))
                    if len(received) >= args.expect:
                        enough.set()

        subscriber = session.declare_subscriber(args.outputs, on_sample)
        got_all = enough.wait(args.timeout)
        time.sleep(args.linger if got_all else 0.0)
        with lock:
            result = list(received)
        subscriber.undeclare()
        done = session.liveliness().declare_token(args.sub_done)
        print(json.dumps({"received": result}), flush=True)
        time.sleep(0.2)  # let the done token reach the publisher before closing
        done.undeclare()
    return 0


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("role", choices=["pub", "sub"])
    p.add_argument("--connect", required=True)
    p.add_argument("--data-key", required=True)
    p.add_argument("--probe-key", required=True)
    p.add_argument("--sub-ready", required=True)
    p.add_argument("--sub-done", required=True)
    p.add_argument("--shim-ready", default="")
    p.add_argument("--outputs", default="")
    p.add_argument("--count", type=int, default=0)
    p.add_argument("--period", type=float, default=0.001)
    p.add_argument("--expect", type=int, default=0)
    p.add_argument("--timeout", type=float, default=30.0)
    p.add_argument("--linger", type=float, default=0.3)
    args = p.parse_args()
    return run_pub(args) if args.role == "pub" else run_sub(args)


if __name__ == "__main__":
    sys.exit(main())
