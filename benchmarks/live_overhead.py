"""The live view's cost to the recorder (`cpsnav run --live`), against recording alone.

One run, the calls of an in-process lockstep run of Fig. 20 fed to three recorders in turn
(call i to each, the first rotating): `plain` (run.mcap only), `absent` (run.mcap and the live
server, no client), `reading` (a client in another process subscribed to every topic,
reading everything). What the live view adds is the time spent handing each message to the
server (LiveServer.log, timed around each call); the ratio is (plain's time in its Sink
calls + that) over plain's time. Targets (ours, set after a first measurement): <= 1.10
without a client (a log call that no client takes is well under a microsecond); <= 2.0 with
one reading everything (foxglove-sdk copies each message into the client's queue while the
caller waits, about 200 us for a 150 KB depth image, and its sending threads share the CPU).
The recorders' whole times are not compared: on a loaded 2-core machine their spread is far
larger than the live view's cost.

    .venv/bin/python benchmarks/live_overhead.py [--duration 10]
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from targets import target

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cpsnav  # noqa: E402
from cpsnav.nodes import node_factory  # noqa: E402
from cpsnav.record import Recorder, live  # noqa: E402
from cpsnav.runtime.inproc import run_inproc  # noqa: E402
from cpsnav.runtime.sink import ListSink  # noqa: E402
from cpsnav.zenoh_session import free_port  # noqa: E402

CONFIG = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
TARGETS = {"absent": 1.10, "reading": 2.0}
TIMING = {"mode": "lockstep", "transport": "inproc", "sim_time_s": 0.0, "wall_time_s": 0.0}
READER = """
import asyncio, json, sys, websockets
async def main():
    got = 0
    async with websockets.connect(sys.argv[1], subprotocols=["foxglove.sdk.v1"], proxy=None,
                                  max_size=None) as ws:
        print("connected", flush=True)
        try:
            async for frame in ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        subs = [{"id": c["id"], "channelId": c["id"]} for c in msg["channels"]]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    got += 1
        except websockets.ConnectionClosed:
            pass
    print(got, flush=True)
asyncio.run(main())
"""


def _timed(log, totals: dict, name: str):
    def timed(*args, **kwargs):
        t0 = time.perf_counter_ns()
        log(*args, **kwargs)
        totals[name] += time.perf_counter_ns() - t0
    return timed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=10.0)
    args = p.parse_args()
    config = cpsnav.load_scenario(CONFIG, run={"duration_s": args.duration})
    graph, factory = node_factory(config)
    calls = ListSink()
    run_inproc(graph, factory, calls)
    tmp = Path(tempfile.mkdtemp(prefix="live-overhead-"))
    ports = {"absent": free_port(), "reading": free_port()}
    recorders = {"plain": Recorder(tmp / "plain", config, {}),
                 **{name: Recorder(tmp / name, config, {}, port) for name, port in ports.items()}}
    handing = dict.fromkeys(ports, 0)  # ns in LiveServer.log per live recorder
    for name in ports:
        server = recorders[name]._out._server
        server.log = _timed(server.log, handing, name)
    reader = subprocess.Popen([sys.executable, "-c", READER, live.url(ports["reading"])],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert reader.stdout.readline() == "connected\n"
        time.sleep(0.5)  # its subscription to /scene
        spent = dict.fromkeys(recorders, 0)
        clock = time.perf_counter_ns
        names = list(recorders)
        for i, e in enumerate(calls.emits):
            for name in names[i % 3:] + names[:i % 3]:  # who goes first (cold caches) rotates
                t0 = clock()
                recorders[name].on_emit(e.node, e.port, e.t_ns, e.seq, e.msg, e.payload)
                spent[name] += clock() - t0
        for i, (edge, record) in enumerate(calls.fates):
            for name in names[i % 3:] + names[:i % 3]:
                t0 = clock()
                recorders[name].on_fate(edge, record)
                spent[name] += clock() - t0
        hashes = {rec.finish("completed", None, TIMING)["content_hash"]
                  for rec in recorders.values()}
        received = int(reader.communicate(timeout=60)[0].strip())
    finally:
        if reader.poll() is None:
            reader.kill()
            reader.wait()
    n = len(calls.emits) + len(calls.fates)
    print(f"{n} calls; the reading client received {received} messages; "
          f"one content hash: {len(hashes) == 1}")
    print(f"plain    {spent['plain'] / n / 1e3:7.2f} us per Sink call")
    for name, ns in handing.items():
        ratio = (spent["plain"] + ns) / spent["plain"]
        print(f"{name:8s} {ns / n / 1e3:7.2f} us per call to the live server")
        print(target(f"live view, {name} client: recorder time with / without", ratio, "<=",
                     TARGETS[name], fmt=".3f"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
