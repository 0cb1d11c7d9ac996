"""The generic agent: one node bound to the Zenoh bus, one OS process.

`serve(graph, name, node, connect, prefix, mode, pixels, digest)` runs node `name` of
`graph` (the entry point is `python -m agents.node --name NAME ...`, which builds the node
from the scenario).

The agent opens a loopback peer session connected to the launcher, or a client session of
the run's router, with the run's credentials file; declares the token
`<prefix>/config/<name>/<digest>` (the scenario it loaded), one wildcard inbox subscriber
`<prefix>/in/<name>/**` (the hub's messages arrive in the order sent), in lockstep one
subscriber to the batches of each upstream node, its publishers, then the liveliness token
`<prefix>/alive/<name>` (ready).
- lockstep: after `start`, once it sees the tokens of its downstream nodes and the
  recorder (so its session knows their subscribers: a peer learns a peer's declarations on
  their direct link, the token last), the agent runs every step its upstream nodes'
  progress allows (cpsnav.runtime.peer) with the node's generator named_rng(seed, name),
  decides its out-edges' fates, and publishes its batches and bulks (cpsnav.runtime.wire)
  when cpsnav.runtime.outbox says they are due; then it waits for the next upstream batch
  (a node no other node waits on reads the bulks). A `stop` carrying a stop time T (an
  interrupt) makes T the run's end: it runs its steps up to T, publishes its last batch and
  bulk (also when it was already past T) and goes on as at the end. When it has run its
  last step it publishes a report (the one-way latency of every batch it received, its
  compute time, the time inside the node's steps (perf_counter around each), its CPU
  seconds (over its life, and since the start: cpu_run_s) and peak RSS).
- `--probe` (lockstep, for benchmarks/graph_speed.py): before each batch the agent also puts
  a raw 8-byte stamp on the same session (cpsnav.runtime.wire PROBE), and its report gives
  the one-way latency of its upstream nodes' probes beside that of their batches, and its
  timeline: its runs of steps, receipts and probes (cpsnav.runtime.critical_path).
- realtime: after `start` (t0 on the shared monotonic clock), step k runs at t0 plus its
  step time (cpsnav.node.step_time) with the arrivals since the previous step as
  its inbox; at `stop` it publishes a report (per-port latency, lateness and period jitter
  of its steps).
Every received message is checked (cpsnav.runtime.inbound): a bad one is dropped and counted
per key and reason in the report, never fatal; in realtime a delivery whose step time is
ahead of the run's clock is one. Every emit is checked against the node's declared outputs
(a wrong port or message type is a ContractError naming the node). It leaves on `stop`,
SIGINT or SIGTERM, or when the hub's token disappears, and always closes its session. An
exception in the node ends the process with status 1 and a traceback on stderr (the
launcher reports it with the node's name).
"""

import logging
import queue
import signal
import threading
import time
from pathlib import Path
from time import perf_counter

import numpy as np
import zenoh

from cpsnav.config import RecordingConfig
from cpsnav.errors import MessageError, ProtocolError, Rejected
from cpsnav.faults import crc, missed_steps
from cpsnav.graph import Graph
from cpsnav.messages import encode
from cpsnav.node import NS_PER_S, Delivery, Node, NodeSpec, check_emit, drop_counts, step_time
from cpsnav.runtime import inbound, shm, wire
from cpsnav.runtime.inbound import Drops, MessageCheck
from cpsnav.runtime.outbox import Outbox, Taken
from cpsnav.runtime.peer import PeerSchedule
from cpsnav.runtime.stats import cpu_s, process_usage
from cpsnav.seeding import named_rng
from cpsnav.zenoh_session import (
    SharedPayloads,
    TokenWatch,
    close_all_quietly,
    close_quietly,
    join_config,
    subscribe_queue,
)

log = logging.getLogger("cpsnav.agent")
_POLL_S = 0.2
_PEERS_TIMEOUT_S = 60.0
_HUB_GONE = ("", b"", b"", 0)  # inbox sentinel: the hub's liveliness token went away


class Agent:
    """A node on a session: inbox queue, publishers, token. `close()` when done."""

    def __init__(self, session: zenoh.Session, node: Node, name: str, spec: NodeSpec,
                 prefix: str, seed: int, check: MessageCheck, upstream: list[str] = (),
                 stream: str = "batch", probe: bool = False):
        self.node, self.name, self.spec, self.prefix = node, name, spec, prefix
        self.check = check
        self.drops = Drops(name)
        self.rng: np.random.Generator = named_rng(seed, name)
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.stop = threading.Event()
        self.seq = dict.fromkeys(spec.outputs, 0)
        self.step_s = 0.0  # seconds inside the node's steps
        self.payloads = SharedPayloads()
        block = zenoh.CongestionControl.BLOCK
        self.pubs = {
            leaf: session.declare_publisher(
                wire.out_key(prefix, name, leaf), congestion_control=block
            )
            for leaf in (*spec.outputs, "batch", "bulk", "report")
        }
        self._subs = [subscribe_queue(session, key, self.inbox.put) for key in (
            wire.in_key(prefix, name, "**"), *(wire.out_key(prefix, up, stream)
                                                for up in upstream)
        )]
        self.probe_ns: dict[str, list[int]] = {up: [] for up in upstream} if probe else {}
        # probing: its runs of steps, receipts and probes (cpsnav.runtime.critical_path)
        self.timeline = {"runs": [], "receipts": [], "probes": []} if probe else None
        self.probes_malformed = 0
        self.probes: dict[str, zenoh.Publisher] = {}
        if probe:
            on_probe = zenoh.handlers.Callback(self._on_probe, indirect=False)
            self._subs += [session.declare_subscriber(wire.probe_key(prefix, up, stream),
                                                      on_probe) for up in upstream]
            self.probes = {leaf: session.declare_publisher(wire.probe_key(prefix, name, leaf),
                                                           congestion_control=block)
                           for leaf in ("batch", "bulk")}
        self._hub = session.liveliness().declare_subscriber(
            wire.alive_key(prefix, "hub"), self._on_hub
        )
        self.peers = TokenWatch(session, wire.alive_key(prefix, "*"))
        self._token = session.liveliness().declare_token(wire.alive_key(prefix, name))

    def _on_probe(self, sample: zenoh.Sample) -> None:
        arrival = time.monotonic_ns()
        data = sample.payload.to_bytes()
        if len(data) != wire.PROBE.size:
            self.probes_malformed += 1  # dropped and counted, like any malformed message
            return
        (sent,) = wire.PROBE.unpack(data)
        self.probe_ns[wire.split_key(str(sample.key_expr))[0]].append(arrival - sent)

    def _on_hub(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            self.inbox.put(_HUB_GONE)

    def close(self) -> None:
        close_all_quietly(self._token.undeclare, self.peers.close, self._hub.undeclare,
                          *(sub.undeclare for sub in self._subs))

    def _next(self, timeout: float) -> tuple[str, wire.Header, bytes, int] | None:
        """The next inbox item (key, header, payload, arrival monotonic ns); None on timeout,
        when stopping or when the item was dropped (its envelope is not one of its key's)."""
        try:
            item = self.inbox.get(timeout=timeout)
        except queue.Empty:
            return None
        if item is _HUB_GONE:
            log.warning("%s: the hub went away; leaving", self.name)
            self.stop.set()
            return None
        key, att, payload, arrival = item
        try:
            return key, inbound.envelope(att, self._kinds(key)), payload, arrival
        except Rejected as e:
            self._drop(key, e)
            return None

    def _kinds(self, key: str) -> tuple[type, ...]:
        """The envelopes expected on `key`: the hub's start and stop, realtime deliveries on
        the other inbox keys, batches on the upstream nodes' keys."""
        leaf = wire.split_key(key)[1]
        if not key.startswith(wire.in_key(self.prefix, self.name, "")):
            return (wire.BatchHeader,)
        return {"start": (wire.StartHeader,), "stop": (wire.StopHeader,)}.get(
            leaf, (wire.EmitHeader,))

    def _drop(self, key: str, error: Rejected) -> None:
        """Count a dropped message under its key (below the run's prefix)."""
        self.drops.count(key.removeprefix(self.prefix + "/"), error)

    def _publish(self, port: str, t_ns: int, msg) -> None:
        """Publish one emit (realtime)."""
        seq = self.seq[port]
        self.seq[port] = seq + 1
        head = wire.EmitHeader(t_ns, seq, time.monotonic_ns()).pack()
        self.pubs[port].put(self.payloads.build([encode(msg)]), attachment=head)

    # --- lockstep ------------------------------------------------------------------------

    def run_lockstep(self, sched: PeerSchedule, recording: RecordingConfig | None = None
                     ) -> None:
        """Run the node's steps (`recording`: the run's, which says what its bulks may
        carry as digests, cpsnav.runtime.outbox; None: none)."""
        hops: dict[str, list[int]] = {up: [] for up in sched.progress}
        busy = 0
        cpu_start = cpu_s()
        outbox = Outbox(sched, self.spec.outputs, recording)
        started = False  # upstream batches may come before the start: they are kept
        while not self.stop.is_set() and not sched.finished:
            steps = sched.runnable() if started else []
            if steps:
                busy += self._run_batch(sched, steps, outbox)
                continue
            item = self._next(_POLL_S)
            if item is None:
                continue
            key, head, payload, arrival = item
            if isinstance(head, wire.BatchHeader):
                taken = time.monotonic_ns() if self.timeline is not None else 0
                if self._receive(sched, key, head, payload):
                    sender = wire.split_key(key)[0]
                    hops[sender].append(arrival - head.sent_ns)
                    if self.timeline is not None:
                        self.timeline["receipts"].append([sender, head.sent_ns, arrival, taken])
            elif isinstance(head, wire.StartHeader):
                started = self._wait_peers(sched.downstream)
                cpu_start = cpu_s()
            elif isinstance(head, wire.StopHeader):
                try:
                    stop_ns = inbound.stop_time(head, sched.end_ns)
                except Rejected as e:
                    self._drop(key, e)
                    continue
                if stop_ns is None:
                    return
                sched.stop_at(stop_ns)  # an interrupt: the run ends at stop_ns
            else:
                self._drop(key, Rejected("type", f"{type(head).__name__} in lockstep"))
        if started and sched.finished:
            for stream, progress, taken in outbox.rest():  # stopped ahead of the stop time
                self._send(stream, progress, taken)
        report = {"node": self.name, "steps": sched.next, "hop_ns": hops, "busy_ns": busy,
                  "step_s": self.step_s, "probe_ns": self.probe_ns,
                  "usage": {**process_usage(), "cpu_run_s": cpu_s() - cpu_start},
                  "probes_malformed": self.probes_malformed,
                  "malformed_dropped": self.drops.counts, "node_drops": drop_counts(self.node),
                  "fault_rejected": sched.rejected, "fault_missed_steps": missed_steps(
                      {self.name: self.node}),
                  **({} if self.timeline is None else {"timeline": self.timeline})}
        self.pubs["report"].put(wire.encode_report(report), attachment=wire.ReportHeader().pack())
        while not self.stop.is_set():  # until stop: late batches of upstream nodes are ignored
            item = self._next(_POLL_S)
            if item is not None and isinstance(item[1], wire.StopHeader) and item[1].t_ns == -1:
                return

    def _receive(self, sched: PeerSchedule, key: str, head: wire.BatchHeader,
                 payload: bytes) -> bool:
        """Hand the upstream batch on `key` to `sched`; False if it was dropped."""
        try:
            try:
                chunks = wire.split_payload(payload, head.emits)
            except MessageError as e:
                raise Rejected("envelope", str(e)) from e
            sched.receive(wire.split_key(key)[0], head, chunks, self.check)
        except Rejected as e:
            self._drop(key, e)
            return False
        return True

    def _wait_peers(self, downstream: list[str]) -> bool:
        """Wait until the tokens of the downstream nodes and the recorder are seen; False
        if stopping meanwhile."""
        needed = {wire.alive_key(self.prefix, name) for name in (*downstream, "recorder")}
        deadline = time.monotonic() + _PEERS_TIMEOUT_S
        while not needed <= self.peers.alive:
            if self.stop.is_set():
                return False
            if time.monotonic() > deadline:
                missing = sorted(needed - self.peers.alive)
                raise ProtocolError(f"{self.name}: no liveliness token {missing[0]} after "
                                    f"{_PEERS_TIMEOUT_S:g} s")
            self.peers.wait(0.05, count=len(self.peers.alive) + 1)
        return True

    def _run_batch(self, sched: PeerSchedule, steps: list[tuple[int, list[Delivery]]],
                   outbox: Outbox) -> int:
        """Run `steps` and publish what the outbox says is due; the compute time (ns)."""
        begin = time.monotonic_ns()
        items, chunks = [], []
        for t_ns, inbox in steps:
            start = perf_counter()
            emits = self.node.step(t_ns, inbox, self.rng)
            self.step_s += perf_counter() - start
            for e in emits:
                check_emit(self.name, self.spec, e)
                data = encode(e.msg)
                seq = self.seq[e.port]
                self.seq[e.port] = seq + 1
                items.append(wire.Item(e.port, t_ns, seq, len(data), crc(data)))
                chunks.append(data)
        if self.timeline is not None:
            self.timeline["runs"].append([begin, time.monotonic_ns()])
        due = outbox.add(items, chunks, sched.route(items))
        busy = time.monotonic_ns() - begin
        for stream, progress, taken in due:
            self._send(stream, progress, taken)
        return busy

    def _send(self, stream: str, progress_ns: int, taken: Taken) -> None:
        """Publish a batch (stamped before it is packed), after its probe if probing."""
        chunks, items, fates = taken
        if self.probes:
            before = time.monotonic_ns()
            self.probes[stream].put(wire.PROBE.pack(before))
        head = wire.BatchHeader(progress_ns, time.monotonic_ns(), items, fates)
        if self.probes:  # probing: the timeline has what the probe's put took
            self.timeline["probes"].append([head.sent_ns, head.sent_ns - before])
        self.pubs[stream].put(self.payloads.build(chunks), attachment=head.pack())

    # --- realtime ------------------------------------------------------------------------

    def run_realtime(self, end_ns: int) -> None:
        t0 = self._wait_start()
        if t0 is None:
            return
        rate, period = self.node.rate_hz, self.node.period_ns
        latency: dict[str, list[int]] = {}
        lateness: list[int] = []
        inbox: list[Delivery] = []
        k = 0
        while not self.stop.is_set():
            t_ns = step_time(rate, k)
            due = t0 + t_ns if t_ns <= end_ns else None
            now = time.monotonic_ns()
            if due is not None and now >= due:
                lateness.append(now - due)
                start = perf_counter()
                emits = self.node.step(t_ns, inbox, self.rng)
                self.step_s += perf_counter() - start
                for e in emits:
                    self._publish(e.port, t_ns, check_emit(self.name, self.spec, e).msg)
                inbox = []
                k += 1
                continue
            wait = _POLL_S if due is None else min(_POLL_S, (due - now) / NS_PER_S)
            item = self._next(wait)
            if item is None:
                continue
            key, head, payload, arrival = item
            if isinstance(head, wire.EmitHeader):  # a relayed emit of an upstream node
                port = wire.split_key(key)[1]
                try:
                    inbox.append(self._delivery(port, head, payload, arrival - t0))
                except Rejected as e:
                    self._drop(key, e)
                    continue
                latency.setdefault(port, []).append(arrival - head.wall_ns)
            elif isinstance(head, wire.StopHeader):
                try:
                    stop_ns = inbound.stop_time(head, end_ns)
                except Rejected as e:
                    self._drop(key, e)
                    continue
                if stop_ns is None:
                    break
                end_ns = min(end_ns, stop_ns)  # an interrupt: no step after stop_ns
            else:
                self._drop(key, Rejected("type", f"{type(head).__name__} after the start"))
        report = {"node": self.name, "steps": k, "latency_ns": latency, "lateness_ns": lateness,
                  "period_ns": period, "step_s": self.step_s, "usage": process_usage(),
                  "malformed_dropped": self.drops.counts, "node_drops": drop_counts(self.node)}
        self.pubs["report"].put(wire.encode_report(report), attachment=wire.ReportHeader().pack())

    def _delivery(self, port: str, head: wire.EmitHeader, payload: bytes,
                  clock_ns: int) -> Delivery:
        """A relayed emit, checked: its step time must have come on the run's clock
        (`clock_ns` since t0) when it arrives; Rejected otherwise."""
        if head.t_ns > clock_ns + inbound.CLOCK_SLACK_NS:
            raise Rejected("time", f"step time {head.t_ns} ns, ahead of the clock {clock_ns} ns")
        return Delivery(port, head.t_ns, head.seq, self.check(port, payload, head.t_ns))

    def _wait_start(self) -> int | None:
        while not self.stop.is_set():
            item = self._next(_POLL_S)
            if item is None:
                continue
            key, head, _, _ = item
            if isinstance(head, wire.StartHeader):
                return head.t0_ns
            if isinstance(head, wire.StopHeader):
                return None
            self._drop(key, Rejected("type", f"{type(head).__name__} before the start"))
        return None


def serve(graph: Graph, name: str, node: Node, connect: str, prefix: str, mode: str,
          pixels: int, digest: str, probe: bool = False, auth: Path | None = None,
          router: bool = False, insecure: bool = False, certs: Path | None = None,
          recording: RecordingConfig | None = None) -> int:
    """Bind node `name` of `graph` to the bus at `connect` under `prefix`; run until
    stopped. `pixels`: the size of the scenario's depth images (the bound of a frame).
    `auth`: the run's credentials file; `router`: `connect` is the run's router
    (cpsnav.zenoh_session.join_config), with `certs` by mutual TLS as `name`; `digest`:
    the scenario's (cpsnav.config.digest), said by a token before the agent's `alive` one;
    `recording`: the scenario's (what the recorder writes: its bulks carry the rest of the
    depth frames as digests; None: every frame in full)."""
    session = shm.open_cleaned_at_exit(join_config(connect, auth, router, insecure, certs, name))
    agent = None
    config_token = session.liveliness().declare_token(wire.config_key(prefix, name, digest))
    try:
        batch = node.MAX_STEPS_PER_BATCH
        sched = PeerSchedule(graph, name, batch) if mode == "lockstep" else None
        upstream = [] if sched is None else sorted(sched.progress)
        stream = "batch" if sched is None else sched.stream
        spec = graph.nodes[name].spec
        agent = Agent(session, node, name, spec, prefix, graph.seed,
                      MessageCheck(spec, graph.end_ns, pixels), upstream, stream,
                      probe and sched is not None)
        stop = agent.stop
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        if sched is not None:
            agent.run_lockstep(sched, recording)
        else:
            agent.run_realtime(graph.end_ns)
    finally:
        if agent is not None:
            agent.close()
        close_all_quietly(config_token.undeclare)
        close_quietly(session)
    return 0
