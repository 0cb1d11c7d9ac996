"""Speed of the process graph against issue 4's targets, in one run.

The Fig. 20 scenario (configs/paper/fig20_burst_loss.yaml) at full Kinect resolution
(512 x 424) in lockstep, recorded as `cpsnav run` records it:
- real-time factor over Zenoh (target >= 10) and in-process, and their ratio (target >= 0.67);
- per-hop latency of the bus against raw Zenoh measured in the same run. A bus hop is one
  way, on the monotonic clock all processes share: from an agent's stamp before it packs
  and publishes a batch to the downstream agent's subscriber callback. One more Zenoh run
  (not in the RTF figures) is made with probes: before each batch the agent sends a raw
  8-byte Zenoh sample on the same link (`cpsnav.runtime.wire` PROBE), so every bus hop has
  a raw Zenoh hop beside it, between the same processes at the same moment. Target: bus
  p50 within 2x of that raw p50. For scale it also prints a raw ping-pong (64 B, a callback
  echo in another process; one-way legs and round trip / 2) on the idle machine and paced
  every 2 ms from its own processes alongside the probed run: how far the graph's own load
  slows every hop, raw or not. Callbacks are called as the bus's are (on Zenoh's thread);
- where the time goes: each agent's compute time and the recorder process's CPU time.

    .venv/bin/python benchmarks/graph_speed.py [--repeat N] [--duration S] [--pings N]
"""

import argparse
import queue
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from cpsnav.config import load_scenario
from cpsnav.launch import run
from cpsnav.zenoh_session import (
    close_quietly,
    endpoint,
    free_port,
    loopback_config,
    wait_for_liveliness,
)

CONFIG = Path(__file__).resolve().parent.parent / "configs/paper/fig20_burst_loss.yaml"
RTF_TARGET, RATIO_TARGET, HOP_TARGET = 10.0, 0.67, 2.0
KINECT = (512, 424)


_STAMPS = struct.Struct("<qq")  # the echo's (arrival of the ping, publication of the pong)


def _on_zenoh_thread(callback):
    """A subscriber handler called on Zenoh's receiving thread, as the agents' are."""
    return zenoh.handlers.Callback(callback, indirect=False)


def echo(ep: str, prefix: str) -> None:
    """The far end of the raw ping-pong: answer every ping from the callback with its
    arrival stamp and the pong's publication stamp."""
    session = zenoh.open(loopback_config(connect=[ep]))
    try:
        pub = session.declare_publisher(f"{prefix}/pong",
                                        congestion_control=zenoh.CongestionControl.BLOCK)

        def answer(_sample) -> None:
            arrival = time.monotonic_ns()
            pub.put(_STAMPS.pack(arrival, time.monotonic_ns()))

        sub = session.declare_subscriber(f"{prefix}/ping", _on_zenoh_thread(answer))
        token = session.liveliness().declare_token(f"{prefix}/alive/echo")
        sys.stdin.read()  # until the parent closes our stdin
        token.undeclare()
        sub.undeclare()
    finally:
        close_quietly(session)


def raw_ping_pong(n: int, size: int = 64, pause_s: float = 0.0,
                  stop: threading.Event | None = None) -> np.ndarray:
    """Rows (monotonic ns when sent, round trip / 2, ping leg, pong leg; latencies in ns) of a
    raw Zenoh ping-pong: `n` pings (or until `stop` is set), `pause_s` between pings."""
    ep, prefix = endpoint(free_port()), f"bench/{time.monotonic_ns()}"
    session = zenoh.open(loopback_config(listen=[ep]))
    child = subprocess.Popen([sys.executable, __file__, "--echo", ep, prefix],
                             stdin=subprocess.PIPE)
    try:
        if not wait_for_liveliness(session, f"{prefix}/alive/echo", 30.0):
            raise RuntimeError("the echo process did not come up")
        pongs: queue.SimpleQueue = queue.SimpleQueue()
        sub = session.declare_subscriber(f"{prefix}/pong", _on_zenoh_thread(
            lambda s: pongs.put((time.monotonic_ns(), s.payload.to_bytes()))))
        pub = session.declare_publisher(f"{prefix}/ping",
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        payload = bytes(size)
        samples = []
        for i in range(n + 50):  # the first 50 warm up
            if stop is not None and stop.is_set():
                break
            t = time.monotonic_ns()
            pub.put(payload)
            back, stamps = pongs.get(timeout=5.0)
            if i >= 50:
                there, answered = _STAMPS.unpack(stamps)
                samples.append((t, (back - t) / 2, there - t, back - answered))
            if pause_s:
                time.sleep(pause_s)
        sub.undeclare()
        return np.asarray(samples, dtype=float).reshape(-1, 4)
    finally:
        child.stdin.close()
        child.wait(10)
        close_quietly(session)


def graph_run(transport: str, duration: float | None, out: Path, probe: bool = False) -> dict:
    config = load_scenario(CONFIG)
    data = config.model_dump(by_alias=True)
    data["run"].update(transport=transport, mode="lockstep")
    if duration is not None:
        data["run"]["duration_s"] = duration
    config = type(config).model_validate(data)
    if (config.sensor.width, config.sensor.height) != KINECT:
        raise SystemExit(f"{CONFIG} is not at full Kinect resolution {KINECT}")
    summary = run(config, out, status=False, probe=probe)
    if summary["status"] != "completed":
        raise SystemExit(f"the {transport} run did not complete: {summary['error']}")
    return summary


def ms(ns) -> float:
    return float(ns) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs per transport (best is kept)")
    parser.add_argument("--duration", type=float, help="override run.duration_s")
    parser.add_argument("--pings", type=int, default=2000)
    parser.add_argument("--echo", nargs=2, metavar=("ENDPOINT", "PREFIX"),
                        help=argparse.SUPPRESS)
    parser.add_argument("--paced-pings", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        echo(*args.echo)
        return
    if args.paced_pings:  # the raw ping-pong beside a graph run, in its own process
        stop = threading.Event()
        signal.signal(signal.SIGINT, lambda *_: stop.set())
        np.save(args.paced_pings, raw_ping_pong(10**7, pause_s=0.002, stop=stop))
        return
    with tempfile.TemporaryDirectory() as tmp:
        progress(f"raw ping-pong on the idle machine ({args.pings} pings)")
        idle = raw_ping_pong(args.pings)
        runs = {"inproc": [], "zenoh": []}
        for i in range(args.repeat):
            for transport in runs:
                summary = graph_run(transport, args.duration, Path(tmp) / f"{transport}{i}")
                runs[transport].append(summary)
                progress(f"run {i + 1}/{args.repeat} {transport}: RTF "
                         f"{summary['real_time_factor']:.2f}")
        probed, paced = probed_run(args.duration, Path(tmp))
        progress(f"probed zenoh run: RTF {probed['real_time_factor']:.2f}")
    best = {t: max(rs, key=lambda s: s["real_time_factor"]) for t, rs in runs.items()}
    z, ip = best["zenoh"], best["inproc"]
    if len({z["content_hash"], ip["content_hash"], probed["content_hash"]}) != 1:
        raise SystemExit("content hashes differ between the buses or with probes")
    ratio = z["real_time_factor"] / ip["real_time_factor"]
    bus, raw = probed["bus_hop_ms"], probed["raw_hop_ms"]
    hop_ratio = bus["p50_ms"] / raw["p50_ms"]

    def verdict(ok: bool) -> str:
        return "met" if ok else "MISSED"

    print(f"Fig. 20 scenario, {z['sim_time_s']:g} s sim, {KINECT[0]} x {KINECT[1]} depth, "
          f"lockstep, recorded; best of {args.repeat} (2 shared cores)")
    for t, rs in runs.items():
        rtfs = ", ".join(f"{s['real_time_factor']:.2f}" for s in rs)
        print(f"  RTF {t:7s} {best[t]['real_time_factor']:6.2f}  (runs: {rtfs}; wall "
              f"{best[t]['wall_time_s']:.2f} s)")
    print(f"  RTF zenoh >= {RTF_TARGET:g}: {verdict(z['real_time_factor'] >= RTF_TARGET)}")
    print(f"  ratio zenoh / inproc {ratio:.2f} (target >= {RATIO_TARGET}): "
          f"{verdict(ratio >= RATIO_TARGET)}")
    print(f"  hops, one way, in the probed Zenoh run (RTF {probed['real_time_factor']:.2f}):")
    print(f"    bus hop            p50 {bus['p50_ms']:.3f} ms  p99 {bus['p99_ms']:.3f} ms  "
          f"({bus['n']}: each batch to each downstream agent)")
    print(f"    raw Zenoh probe    p50 {raw['p50_ms']:.3f} ms  p99 {raw['p99_ms']:.3f} ms  "
          f"({raw['n']}: 8 B just before each batch, same processes and links)")
    by_link = probed["raw_hop_ms_by_link"]
    per_link = ", ".join(f"{link} {h['p50_ms']:.3f}/{by_link[link]['p50_ms']:.3f}"
                         for link, h in probed["bus_hop_ms_by_link"].items())
    print(f"    p50 per link, bus/raw (ms): {per_link}")
    print(f"  bus / raw Zenoh p50 in the same run {hop_ratio:.2f} (target <= {HOP_TARGET:g}): "
          f"{verdict(hop_ratio <= HOP_TARGET)}")
    for name, r in (("idle machine", idle), ("paced in run", paced)):
        print(f"  raw ping-pong, {name}: one-way p50 {p(legs(r), 50):.3f} ms  "
              f"p99 {p(legs(r), 99):.3f} ms; round trip / 2 p50 {p(r[:, 1], 50):.3f} ms  "
              f"({len(r)} pings of 64 B" + (", every 2 ms, from processes of their own, "
                                             "beside the probed run)" if r is paced else ")"))
    print(f"  bus hop / paced ping-pong one-way p50 {bus['p50_ms'] / p(legs(paced), 50):.2f} "
          f"(the cost of the graph's load on a hop at the graph's busy moments)")
    busy = ", ".join(f"{n} {s:.2f}" for n, s in z["agent_busy_s"].items())
    print(f"  where the time goes (zenoh, s): agents busy {busy}; recorder process CPU "
          f"{z['recorder_cpu_s']:.2f}; agent start-up {z['startup_s']:.2f} (not in the RTF)")


def probed_run(duration: float | None, tmp: Path) -> tuple[dict, np.ndarray]:
    """The Zenoh run with probes, and the paced raw ping-pong rows taken beside it."""
    pings = tmp / "paced.npy"
    pinger = subprocess.Popen([sys.executable, __file__, "--paced-pings", str(pings)])
    begin = time.monotonic_ns()
    try:
        summary = graph_run("zenoh", duration, tmp / "probed", probe=True)
    finally:
        pinger.send_signal(signal.SIGINT)
        pinger.wait(30)
    start = begin + 1e9 * summary["startup_s"]  # the run phase, about
    rows = np.load(pings)
    window = (rows[:, 0] >= start) & (rows[:, 0] <= start + 1e9 * summary["wall_time_s"])
    return summary, rows[window]


def progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def legs(r: np.ndarray) -> np.ndarray:
    """Both one-way legs of ping-pong rows."""
    return r[:, 2:4].ravel()


def p(values: np.ndarray, q: float) -> float:
    """Percentile q in ms of ns values (nan when empty)."""
    return ms(np.percentile(values, q)) if values.size else float("nan")


if __name__ == "__main__":
    main()
