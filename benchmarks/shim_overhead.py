"""Per-message overhead of the channel shim, against a direct pair and a plain relay.

One run, three paths measured interleaved (message i goes down each path in turn, so all
three see the same machine load), each between separate processes on loopback:
- direct: publisher -> subscriber;
- relay:  publisher -> relay (a callback that republishes, nothing else) -> subscriber;
- shim:   publisher -> `python -m channel.shim` (one link, no loss, no delay) -> subscriber.
Latency is one-way: the publisher stamps CLOCK_MONOTONIC (shared by all processes on one
machine) into the payload and the subscriber subtracts it on arrival. The shim's overhead
beyond Zenoh's own hop is p50(shim) - p50(relay); target <= 50 us.

    .venv/bin/python benchmarks/shim_overhead.py [--count 2000] [--period-us 500]
"""

import argparse
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from targets import target  # noqa: E402

from cpsnav.zenoh_session import (  # noqa: E402
    AUTH_ENV,
    TokenWatch,
    endpoint,
    env_credentials,
    free_port,
    open_session,
    run_credentials,
)

MODES = ("direct", "relay", "shim")
WARMUP = 0xFFFFFFFF
FRAME = struct.Struct("<BIq")  # mode, index, send time (ns)
PAYLOAD = 64  # bytes per message
TARGET_US = 50.0


def run_sub(prefix: str, port: int, count: int, timeout_s: float) -> int:
    """Listen on the hub port; collect latencies (us) per mode; print them as JSON."""
    lat = {m: [] for m in MODES}
    warm: set[str] = set()
    done = threading.Event()
    token = {}

    with open_session(listen=[endpoint(port)], auth=env_credentials()) as session:

        def on_sample(sample) -> None:
            now = time.monotonic_ns()
            mode_id, index, t_ns = FRAME.unpack_from(sample.payload.to_bytes())
            mode = MODES[mode_id]
            if index == WARMUP:
                warm.add(mode)
                if len(warm) == len(MODES) and not token:
                    token["t"] = session.liveliness().declare_token(f"{prefix}/ready/sub")
                return
            lat[mode].append((now - t_ns) / 1e3)
            if all(len(v) >= count for v in lat.values()):
                done.set()

        sub = session.declare_subscriber(f"{prefix}/out/*", on_sample)
        done.wait(timeout_s)
        sub.undeclare()
    print(json.dumps(lat), flush=True)
    return 0


def run_relay(prefix: str, port: int) -> int:
    """Republish every sample of in/relay on out/relay, until stdin closes."""
    with open_session(connect=[endpoint(port)], auth=env_credentials()) as session:
        pub = session.declare_publisher(f"{prefix}/out/relay")
        sub = session.declare_subscriber(f"{prefix}/in/relay", lambda s: pub.put(s.payload))
        token = session.liveliness().declare_token(f"{prefix}/ready/relay")
        sys.stdin.read()
        token.undeclare()
        sub.undeclare()
    return 0


def _spawn(args: list[str], auth: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, *args], cwd=ROOT, text=True,
                            env={**os.environ, AUTH_ENV: str(auth)}, **kw)


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values)
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def orchestrate(count: int, period_s: float) -> int:
    """Every session of the benchmark (the shim's too) authenticates with credentials of its
    own, as a run's do."""
    with run_credentials() as auth:
        return _orchestrate(count, period_s, auth)


def _orchestrate(count: int, period_s: float, auth: Path) -> int:
    prefix = f"bench/shim{uuid.uuid4().hex[:8]}"
    port = free_port()
    tmp = Path(tempfile.mkdtemp(prefix="shim_bench_"))
    cfg = tmp / "shim.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "prefix": prefix,
                "zenoh": {"connect": [endpoint(port)]},
                "links": [
                    {"name": "bench", "source": f"{prefix}/in/shim",
                     "destination": f"{prefix}/out/shim"}
                ],
            }
        )
    )  # fmt: skip
    me = str(Path(__file__).resolve())
    common = ["--prefix", prefix, "--port", str(port)]
    sub = _spawn([me, "--role", "sub", *common, "--count", str(count)], auth,
                 stdout=subprocess.PIPE)
    time.sleep(0.5)  # the subscriber is the hub: let it listen first
    relay = _spawn([me, "--role", "relay", *common], auth, stdin=subprocess.PIPE)
    shim = _spawn(["-m", "channel.shim", "--config", str(cfg), "--log-level", "WARNING"],
                  auth, stdout=subprocess.DEVNULL)  # fmt: skip
    procs = [sub, relay, shim]
    try:
        with open_session(connect=[endpoint(port)], auth=auth) as session:
            keys = [f"{prefix}/out/direct", f"{prefix}/in/relay", f"{prefix}/in/shim"]
            pubs = [session.declare_publisher(k) for k in keys]
            pad = bytes(PAYLOAD - FRAME.size)
            ready = TokenWatch(session, f"{prefix}/ready/*")
            if not ready.wait(20.0, count=2):
                raise RuntimeError("relay or shim not ready")
            sub_ready = TokenWatch(session, f"{prefix}/ready/sub")
            while not sub_ready.wait(0.02):
                for i, p in enumerate(pubs):
                    p.put(FRAME.pack(i, WARMUP, time.monotonic_ns()) + pad)
            time.sleep(0.2)  # let the warm-up messages drain
            for n in range(count):
                for i, p in enumerate(pubs):
                    p.put(FRAME.pack(i, n, time.monotonic_ns()) + pad)
                    time.sleep(period_s)
            out, _ = sub.communicate(timeout=60)
    finally:
        relay.stdin.close()
        shim.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    lat = json.loads(out)
    stats = {m: _stats(lat[m]) for m in MODES}
    print(f"shim overhead benchmark: {count} messages of {PAYLOAD} B per path, "
          f"one every {period_s * 1e6:.0f} us, paths interleaved, one-way latency")  # fmt: skip
    for m in MODES:
        p50, p99 = stats[m]
        print(f"  {m:<7} received {len(lat[m]):>5}   p50 {p50:8.1f} us   p99 {p99:8.1f} us")
    d50, r50, s50 = (stats[m][0] for m in MODES)
    hop = r50 - d50
    overhead = s50 - r50
    print(f"  Zenoh's own extra hop (relay - direct, p50): {hop:8.1f} us")
    print(f"  shim - direct (p50):                         {s50 - d50:8.1f} us")
    print(f"  shim overhead beyond the hop (shim - relay): {overhead:8.1f} us")
    print(target("shim overhead beyond a Zenoh hop, p50", overhead, "<=", TARGET_US,
                 fmt=".1f", unit=" us"))
    print(f"  ratios p50: shim/direct {s50 / d50:.2f}, relay/direct {r50 / d50:.2f}, "
          f"shim/relay {s50 / r50:.2f}")  # fmt: skip
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--role", choices=["sub", "relay"], help=argparse.SUPPRESS)
    p.add_argument("--prefix", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, help=argparse.SUPPRESS)
    p.add_argument("--count", type=int, default=2000, help="messages per path")
    p.add_argument("--period-us", type=float, default=500.0, help="gap between messages")
    args = p.parse_args()
    if args.role == "sub":
        return run_sub(args.prefix, args.port, args.count, timeout_s=60.0)
    if args.role == "relay":
        return run_relay(args.prefix, args.port)
    return orchestrate(args.count, args.period_us / 1e6)


if __name__ == "__main__":
    sys.exit(main())
