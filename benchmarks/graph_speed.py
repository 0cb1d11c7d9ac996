"""Speed of the process graph against issues 4's and 15's targets, in one run.

The Fig. 20 scenario (configs/paper/fig20_burst_loss.yaml) at full Kinect resolution
(512 x 424) in lockstep, in-process and over Zenoh, each recorded as `cpsnav run` records it
(recording.mode full) and with recording off (mode none: the summary and content hash are
built, nothing is written). Each of these runs is launched from a fresh process of its own
(`--one`), so its launcher's peak RSS is its own.
- the runtime's own overhead: the sum of the nodes' step times (perf_counter around every
  node.step, in the run; the summary's step_time_s) against the wall time. Target:
  in-process with recording off, wall <= 1.3 x the sum of step times;
- real-time factor over Zenoh (target >= 10) and in-process, and their ratio (recorded
  runs: targets >= 0.67, issue 4, and >= 0.8, issue 15; recording off: >= 0.8, the harder
  one, since in-process the recorder's file costs the run's own thread);
- per process: CPU seconds and peak RSS (each agent's and the recorder's over its life, the
  launcher's over the run; the in-process run is one process), with each agent's step time;
- the recorder's share: in-process the wall time inside its calls (the summary's
  recorder_time_s) against the run's, over Zenoh the recorder process's CPU against all of
  the run's processes'; and 1 - wall(off) / wall(recorded), from two runs;
- per-hop latency of the bus against raw Zenoh measured in the same run. A bus hop is one
  way, on the monotonic clock all processes share: from an agent's stamp before it packs
  and publishes a batch to the downstream agent's subscriber callback. One more Zenoh run
  (not in the RTF figures) is made with probes: before each batch the agent sends a raw
  8-byte Zenoh sample on the same link (`cpsnav.runtime.wire` PROBE), so every bus hop has
  a raw Zenoh hop beside it, between the same processes at the same moment. Target: bus
  p50 within 2x of that raw p50. For scale it also prints a raw ping-pong (64 B, a callback
  echo in another process; one-way legs and round trip / 2) on the idle machine and paced
  every 2 ms from its own processes alongside the probed run: how far the graph's own load
  slows every hop, raw or not. Callbacks are called as the bus's are (on Zenoh's thread).
  From the probed run's timelines it also prints its critical path, split into the nodes'
  steps, publishing, the probes' puts, transport, hand-over and receipt
  (cpsnav.runtime.critical_path).
Runs of one kind are repeated `--repeat` times, interleaved (the order reversed every other
repeat): the RTF target takes the best run, the ratios the median over the repeats (each
zenoh / inproc pair from one repeat).

    .venv/bin/python benchmarks/graph_speed.py [--repeat N] [--duration S] [--pings N]
"""

import argparse
import json
import os
import queue
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh
from targets import target

from cpsnav.config import load_scenario
from cpsnav.launch import run
from cpsnav.zenoh_session import (
    AUTH_ENV,
    close_quietly,
    endpoint,
    env_credentials,
    free_port,
    loopback_config,
    run_credentials,
    wait_for_liveliness,
)

CONFIG = Path(__file__).resolve().parent.parent / "configs/paper/fig20_burst_loss.yaml"
RTF_TARGET, RATIO_TARGET, RATIO_TARGET_15, HOP_TARGET = 10.0, 0.67, 0.8, 2.0
STEP_TARGET = 1.3  # in-process, recording off: wall <= 1.3 x the sum of step times
KINECT = (512, 424)


_STAMPS = struct.Struct("<qq")  # the echo's (arrival of the ping, publication of the pong)


def _on_zenoh_thread(callback):
    """A subscriber handler called on Zenoh's receiving thread, as the agents' are."""
    return zenoh.handlers.Callback(callback, indirect=False)


def echo(ep: str, prefix: str) -> None:
    """The far end of the raw ping-pong: answer every ping from the callback with its
    arrival stamp and the pong's publication stamp."""
    session = zenoh.open(loopback_config(connect=[ep], auth=env_credentials()))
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
    raw Zenoh ping-pong: `n` pings (or until `stop` is set), `pause_s` between pings. Both
    sessions authenticate with credentials of their own, as a run's do."""
    with run_credentials() as auth:
        return _ping_pong(n, size, pause_s, stop, auth)


def _ping_pong(n: int, size: int, pause_s: float, stop: threading.Event | None,
               auth: Path) -> np.ndarray:
    ep, prefix = endpoint(free_port()), f"bench/{time.monotonic_ns()}"
    session = zenoh.open(loopback_config(listen=[ep], auth=auth))
    child = subprocess.Popen([sys.executable, __file__, "--echo", ep, prefix],
                             stdin=subprocess.PIPE, env={**os.environ, AUTH_ENV: str(auth)})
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


def scenario(transport: str, duration: float | None, record: str):
    config = load_scenario(CONFIG)
    data = config.model_dump(by_alias=True)
    data["run"].update(transport=transport, mode="lockstep")
    data["recording"]["mode"] = record
    if duration is not None:
        data["run"]["duration_s"] = duration
    config = type(config).model_validate(data)
    if (config.sensor.width, config.sensor.height) != KINECT:
        raise SystemExit(f"{CONFIG} is not at full Kinect resolution {KINECT}")
    return config


def graph_run(transport: str, duration: float | None, out: Path | None, probe: bool = False,
              record: str = "full") -> dict:
    """One run in this process; its summary."""
    summary = run(scenario(transport, duration, record), out, status=False, probe=probe)
    if summary["status"] != "completed":
        raise SystemExit(f"the {transport} run did not complete: {summary['error']}")
    return summary


def fresh_run(transport: str, record: str, duration: float | None, tmp: Path) -> dict:
    """One run launched from a fresh process (`--one`); its summary."""
    path = tmp / f"{transport}-{record}-{time.monotonic_ns()}.json"
    command = [sys.executable, __file__, "--one", transport, record, str(path)]
    if duration is not None:
        command += ["--duration", str(duration)]
    subprocess.run(command, check=True)
    return json.loads(path.read_text())


def one(transport: str, record: str, path: Path, duration: float | None) -> None:
    out = None if record == "none" else path.with_suffix("")
    path.write_text(json.dumps(graph_run(transport, duration, out, record=record)))


def ms(ns) -> float:
    return float(ns) / 1e6


KINDS = (("inproc", "none"), ("inproc", "full"), ("zenoh", "full"), ("zenoh", "none"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs of each kind, interleaved (best is kept)")
    parser.add_argument("--duration", type=float, help="override run.duration_s")
    parser.add_argument("--pings", type=int, default=2000)
    parser.add_argument("--echo", nargs=2, metavar=("ENDPOINT", "PREFIX"),
                        help=argparse.SUPPRESS)
    parser.add_argument("--paced-pings", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--one", nargs=3, metavar=("TRANSPORT", "RECORD", "JSON"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        echo(*args.echo)
        return
    if args.paced_pings:  # the raw ping-pong beside a graph run, in its own process
        stop = threading.Event()
        signal.signal(signal.SIGINT, lambda *_: stop.set())
        np.save(args.paced_pings, raw_ping_pong(10**7, pause_s=0.002, stop=stop))
        return
    if args.one:
        one(args.one[0], args.one[1], Path(args.one[2]), args.duration)
        return
    with tempfile.TemporaryDirectory() as tmp:
        progress(f"raw ping-pong on the idle machine ({args.pings} pings)")
        idle = raw_ping_pong(args.pings)
        runs: dict[tuple[str, str], list[dict]] = {kind: [] for kind in KINDS}
        for i in range(args.repeat):
            for kind in KINDS if i % 2 == 0 else KINDS[::-1]:  # no kind always first
                summary = fresh_run(*kind, args.duration, Path(tmp))
                runs[kind].append(summary)
                progress(f"run {i + 1}/{args.repeat} {kind[0]} recording {kind[1]}: RTF "
                         f"{summary['real_time_factor']:.2f}")
        probed, paced = probed_run(args.duration, Path(tmp))
        progress(f"probed zenoh run: RTF {probed['real_time_factor']:.2f}")
    best = {k: max(rs, key=lambda s: s["real_time_factor"]) for k, rs in runs.items()}
    hashes = {s["content_hash"] for rs in runs.values() for s in rs} | {probed["content_hash"]}
    if len(hashes) != 1:
        raise SystemExit("content hashes differ between the buses, recording modes or probes")
    z = best["zenoh", "full"]
    print(f"Fig. 20 scenario, {z['sim_time_s']:g} s sim, {KINECT[0]} x {KINECT[1]} depth, "
          f"lockstep; best of {args.repeat} per kind (2 shared cores)")
    for (t, record), rs in runs.items():
        rtfs = ", ".join(f"{s['real_time_factor']:.2f}" for s in rs)
        print(f"  RTF {t:6s} recording {record:4s} {best[t, record]['real_time_factor']:6.2f}  "
              f"(runs: {rtfs}; wall {best[t, record]['wall_time_s']:.2f} s)")
    print_overhead(best, runs)
    print_processes(best)
    print_recorder(best)
    ratio, off = (pair_ratio(runs, record) for record in ("full", "none"))
    print(target("RTF zenoh, recorded", z["real_time_factor"], ">=", RTF_TARGET))
    print(target("RTF zenoh / inproc, recorded (issue 4)", ratio, ">=", RATIO_TARGET))
    print(target("RTF zenoh / inproc, recorded (issue 15)", ratio, ">=", RATIO_TARGET_15))
    print(target("RTF zenoh / inproc, recording off (issue 15; in-process pays no recorder)",
                 off, ">=", RATIO_TARGET_15))
    print_hops(probed, idle, paced)
    print_critical_path(probed)


def pair_ratio(runs: dict, record: str) -> float:
    """The median over the repeats of zenoh RTF / inproc RTF, each pair from one repeat (the
    runs next to each other in time, so under the same load); printed with every pair's."""
    pairs = [z["real_time_factor"] / i["real_time_factor"]
             for i, z in zip(runs["inproc", record], runs["zenoh", record], strict=True)]
    value = statistics.median(pairs)
    print(f"  zenoh / inproc RTF, recording {record}: median {value:.2f} of the repeats' "
          f"pairs ({', '.join(f'{r:.2f}' for r in pairs)})")
    return value


def print_overhead(best: dict, runs: dict) -> None:
    """The sum of the nodes' step times against the wall time, per kind of run."""
    print("  the runtime's own overhead: wall time against the sum of the nodes' step times")
    for (t, record), s in best.items():
        steps = sum(s["step_time_s"].values())
        wall = s["wall_time_s"]
        print(f"    {t:6s} recording {record:4s}: steps {steps:5.2f} s, wall {wall:5.2f} s, "
              f"wall / steps {wall / steps:4.2f}" + (
                  f", the runtime's share {1 - steps / wall:4.0%}" if t == "inproc" else
                  " (the agents step in parallel)"))
    ratios = [s["wall_time_s"] / sum(s["step_time_s"].values()) for s in runs["inproc", "none"]]
    print(f"    inproc recording none, wall / steps in each run: "
          f"{', '.join(f'{r:.2f}' for r in ratios)}")
    print(target("inproc, recording off: wall / sum of step times (median of the runs)",
                 statistics.median(ratios), "<=", STEP_TARGET))


def print_processes(best: dict) -> None:
    """Per process: CPU seconds, step seconds, peak RSS."""
    for kind in (("inproc", "full"), ("zenoh", "full"), ("zenoh", "none")):
        s = best[kind]
        usage, steps = s["process_usage"], s["step_time_s"]
        total = sum(u["cpu_s"] for u in usage.values())
        recorded = "recorded" if kind[1] == "full" else "recording off"
        print(f"  processes of the {kind[0]} run, {recorded} (CPU {total:.2f} s in all, "
              f"wall {s['wall_time_s']:.2f} s):")
        for name, u in usage.items():
            step = f", steps {steps[name]:5.2f} s" if name in steps else (
                f", steps {sum(steps.values()):5.2f} s (every node)" if kind[0] == "inproc"
                else "")
            run = f" ({u['cpu_run_s']:4.2f} s after the start)" if "cpu_run_s" in u else ""
            print(f"    {name:10s} CPU {u['cpu_s']:5.2f} s{run}{step}, peak RSS "
                  f"{u['max_rss_mb']:6.1f} MiB")


def print_recorder(best: dict) -> None:
    """The recorder's share of each transport's run: within one run (the time in its calls
    in-process, its process's CPU over Zenoh), and between the recorded run and the one with
    recording off (two runs: noisier)."""
    full, off = best["inproc", "full"], best["inproc", "none"]
    print(f"  the recorder's share, inproc: its calls {full['recorder_time_s']:.2f} s, "
          f"{full['recorder_time_s'] / full['wall_time_s']:4.0%} of the wall time recorded; "
          f"{off['recorder_time_s']:.2f} s, "
          f"{off['recorder_time_s'] / off['wall_time_s']:4.0%} recording off (hash, summary)")
    full, off = best["zenoh", "full"], best["zenoh", "none"]
    usage = full["process_usage"]
    cpu = usage["recorder"]["cpu_s"] / sum(u["cpu_s"] for u in usage.values())
    print(f"  the recorder's share, zenoh: its process {usage['recorder']['cpu_s']:.2f} s CPU, "
          f"{cpu:4.0%} of the run's processes' CPU recorded; "
          f"{off['process_usage']['recorder']['cpu_s']:.2f} s recording off")
    for t in ("inproc", "zenoh"):
        share = 1 - best[t, "none"]["wall_time_s"] / best[t, "full"]["wall_time_s"]
        print(f"  1 - wall(recording off) / wall(recorded), {t}: {share:4.0%} (two runs)")


def print_hops(probed: dict, idle: np.ndarray, paced: np.ndarray) -> None:
    bus, raw = probed["bus_hop_ms"], probed["raw_hop_ms"]
    hop_ratio = bus["p50_ms"] / raw["p50_ms"]
    print(f"  hops, one way, in the probed Zenoh run (RTF {probed['real_time_factor']:.2f}):")
    print(f"    bus hop            p50 {bus['p50_ms']:.3f} ms  p99 {bus['p99_ms']:.3f} ms  "
          f"({bus['n']}: each batch to each downstream agent)")
    print(f"    raw Zenoh probe    p50 {raw['p50_ms']:.3f} ms  p99 {raw['p99_ms']:.3f} ms  "
          f"({raw['n']}: 8 B just before each batch, same processes and links)")
    by_link = probed["raw_hop_ms_by_link"]
    per_link = ", ".join(f"{link} {h['p50_ms']:.3f}/{by_link[link]['p50_ms']:.3f}"
                         for link, h in probed["bus_hop_ms_by_link"].items())
    print(f"    p50 per link, bus/raw (ms): {per_link}")
    for name, r in (("idle machine", idle), ("paced in run", paced)):
        print(f"  raw ping-pong, {name}: one-way p50 {p(legs(r), 50):.3f} ms  "
              f"p99 {p(legs(r), 99):.3f} ms; round trip / 2 p50 {p(r[:, 1], 50):.3f} ms  "
              f"({len(r)} pings of 64 B" + (", every 2 ms, from processes of their own, "
                                             "beside the probed run)" if r is paced else ")"))
    print(f"  bus hop / paced ping-pong one-way p50 {bus['p50_ms'] / p(legs(paced), 50):.2f} "
          f"(the cost of the graph's load on a hop at the graph's busy moments)")
    print(target("bus / raw Zenoh hop p50, same run", hop_ratio, "<=", HOP_TARGET))


def print_critical_path(probed: dict) -> None:
    path = probed["critical_path"]
    span = path["span_s"]
    parts = ", ".join(f"{part} {s:.3f} s ({s / span:.0%})" for part, s in path["parts_s"].items())
    steps = ", ".join(f"{node} {s:.3f}" for node, s in path["steps_s"].items())
    print(f"  the probed run's critical path (cpsnav.runtime.critical_path): {span:.3f} s of its "
          f"{probed['wall_time_s']:.3f} s, {path['hops']} hops: {parts}; steps by node (s): "
          f"{steps}")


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
