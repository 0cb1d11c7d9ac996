"""Realtime mode over Zenoh: free-running agents, the channel relayed on the wall clock.

The agents step at t0 + step time on the shared monotonic clock (cpsnav.runtime.agent);
each emit goes out on `<prefix>/out/<node>/<port>`. The hub relays every edge through its
Link with a channel.shim.Shim (`graph_relay`): t_send is the emit's step time
(so seeded loss patterns and scripted windows fall on the same messages as in lockstep), and
a delivered message is published on `<prefix>/in/<dst>/<port>` at t0 + t_deliver, or at once
when that has passed. The recorder gets every emit (from the hub's `<prefix>/out/**`
subscriber) and every fate, on this thread. An interrupt (Ctrl-C, SIGTERM) stops every agent
at one step time T, STOP_MARGIN_S ahead of the run's clock rounded up to 100 ms: the agents
get T at once, run their steps up to T, and the recording ends at T. Each emit goes to the
recorder with its fates (cpsnav.runtime.emit_fates); when a run aborts, an emit the relay did
not decide and a fate whose emit the hub did not take are left out and counted (the summary's
left_out_at_abort, ours). At the end each agent
reports what it measured:
the latency of every delivery (publication by the sender to arrival at the receiver, the
channel's delay included) and the wall times of its steps; the summary gets per-link latency
p50/p99 and each node's step timing (period jitter included).
"""

import queue
import time
from typing import Any

import zenoh

from channel.config import ChannelConfig, LinkConfig, ShimConfig
from channel.shim import Shim
from cpsnav.errors import Interrupted, MessageError
from cpsnav.graph import Graph
from cpsnav.messages import decode
from cpsnav.node import NS_PER_S
from cpsnav.runtime import inbound, signals, wire
from cpsnav.runtime.emit_fates import EmitFates
from cpsnav.runtime.inbound import CLOCK_SLACK_NS
from cpsnav.runtime.stats import summarize_ns

START_MARGIN_S = 0.3  # every agent has `start` before step 0
GRACE_S = 0.2  # after the last step: in-flight messages land
STOP_MARGIN_S = 0.2  # an interrupt's stop time lies this far ahead of the run's clock...
STOP_GRID_NS = 100_000_000  # ... rounded up to a multiple of this (every rate's common step)
REPORT_TIMEOUT_S = 3.0
_POLL_S = 0.05


def _check_step(head: wire.EmitHeader, now_s: float, end_ns: int) -> None:
    """MessageError unless the emit's step time lies in the run and has come on the run's
    clock (`now_s`): a future-stamped emit would stall its link."""
    if not 0 <= head.t_ns <= min(end_ns, round(now_s * NS_PER_S) + CLOCK_SLACK_NS):
        raise MessageError(f"an emit of step {head.t_ns} ns at {now_s:.3f} s")


def stop_time(clock_ns: int, end_ns: int) -> int:
    """The step time at which an interrupt at `clock_ns` (since t0) stops the run."""
    ahead = clock_ns + round(STOP_MARGIN_S * NS_PER_S)
    return min(end_ns, -(-ahead // STOP_GRID_NS) * STOP_GRID_NS)


def graph_relay(graph: Graph, session: zenoh.Session, prefix: str, t0_ns: int,
                fates: queue.SimpleQueue) -> Shim:
    """The channel of a realtime run: every edge from its sender's out key to its receiver's
    in key through its Link, decided at the emit's step time on the run's clock (seconds
    since t0_ns, monotonic); fates to `fates`."""
    links = [
        LinkConfig(**(e.channel or ChannelConfig()).model_dump(), name=e.name,
                   source=wire.out_key(prefix, e.src_node, e.src_port),
                   destination=wire.in_key(prefix, e.dst_node, e.dst_port))
        for e in graph.edges
    ]
    shim_config = ShimConfig(seed=graph.seed, prefix=prefix, name="relay", links=links)

    def emit_time(sample: zenoh.Sample, now: float) -> float:
        """t_send of a relayed emit: its step time (s), from its envelope."""
        att = b"" if sample.attachment is None else sample.attachment.to_bytes()
        head = inbound.envelope(att, (wire.EmitHeader,))
        _check_step(head, now, graph.end_ns)
        return head.t_ns / NS_PER_S

    return Shim(shim_config, session, on_fate=lambda link, record: fates.put((link, record)),
                send_time=emit_time, t0=t0_ns / NS_PER_S)


def run_realtime(graph: Graph, session: zenoh.Session, prefix: str, recorder,
                 inbox, pubs, agents, line, timing: dict) -> None:
    """Start the agents' clocks, relay and record until the end, collect their reports."""
    end_s = graph.end_ns / NS_PER_S
    fates: queue.SimpleQueue = queue.SimpleQueue()
    t0 = time.monotonic_ns() + round(START_MARGIN_S * NS_PER_S)
    relay = graph_relay(graph, session, prefix, t0, fates)
    relay.start()
    recording = _Recording(recorder, fates, t0, graph)
    completed = False

    def follow(until_ns: int) -> None:
        while time.monotonic_ns() < until_ns:
            recording.take(inbox.get(_POLL_S))
            recording.fates()
            agents.check()
            recorder.check()
            line.update()

    try:
        pubs.start_all(t0)
        line.start = t0 / NS_PER_S
        try:
            follow(t0 + round((end_s + GRACE_S) * NS_PER_S))
        except Interrupted:
            signals.hold()  # a second signal must not break the stop
            stop_ns = stop_time(time.monotonic_ns() - t0, graph.end_ns)
            recording.stop_ns = stop_ns
            for node in graph.nodes:
                pubs.put(node, "stop", b"", wire.StopHeader(stop_ns).pack())
            timing["stop_time_s"] = stop_ns / NS_PER_S
            follow(t0 + stop_ns + round(GRACE_S * NS_PER_S))
            raise
        completed = True
    finally:
        line.stop()
        relayed_until = time.monotonic_ns()
        relay.stop()
        timing["wall_time_s"] = max(0.0, time.monotonic_ns() - t0) / NS_PER_S
        if not completed:
            timing["left_out_at_abort"] = recording.leave_out(inbox, relayed_until)
        # an aborted run reached the last emit it recorded, not the wall clock's time
        reached = end_s if completed else max(recording.last_t_ns, 0) / NS_PER_S
        timing["sim_time_s"] = min(end_s, timing["wall_time_s"], reached)
        if "stop_time_s" in timing:
            timing["emits_after_stop"] = recording.after_stop
    agents.running = False  # stopping: tokens go away now
    pubs.stop_all()
    wait_until = time.monotonic() + REPORT_TIMEOUT_S
    while len(recording.reports) < len(graph.nodes) and time.monotonic() < wait_until:
        recording.take(inbox.get(_POLL_S))
    recording.fates()
    recording.flush()
    timing.update(_figures(graph, recording.reports))
    relayed = relay.summary()
    timing["relay"] = {"malformed": relayed["malformed"] + recording.malformed,
                       "abandoned": relayed["abandoned"]}
    missing = sorted(set(graph.nodes) - set(recording.reports))
    if missing:
        timing["reports_missing"] = missing


class _Recording:
    """Feeds the recorder from the hub's out subscriber and the relay's fates, each emit
    with its fates (cpsnav.runtime.emit_fates)."""

    def __init__(self, recorder, fates: queue.SimpleQueue, t0_ns: int, graph: Graph):
        self.recorder = recorder
        self._fates = fates
        self.t0_ns, self.end_ns = t0_ns, graph.end_ns
        self.reports: dict[str, dict] = {}
        self.malformed = 0
        self.last_t_ns = -1  # of the emits recorded
        self.stop_ns = graph.end_ns  # an interrupt's stop time: later emits are not recorded
        self.after_stop = 0
        edges_from: dict[tuple[str, str], list[str]] = {}
        for e in graph.edges:
            edges_from.setdefault((e.src_node, e.src_port), []).append(e.name)
        self.paired = EmitFates(edges_from, self._record_emit, recorder.on_fate)

    def _record_emit(self, emit: tuple) -> None:
        self.recorder.on_emit(*emit)
        self.last_t_ns = max(self.last_t_ns, emit[2])

    def take(self, item) -> None:
        if item is None:
            return
        key, att, payload, arrival = item
        node, leaf = wire.split_key(key)
        try:
            head = wire.unpack(att)
            if isinstance(head, wire.EmitHeader):
                _check_step(head, (arrival - self.t0_ns) / NS_PER_S, self.end_ns)
                if head.t_ns > self.stop_ns:
                    self.after_stop += 1
                    return
                msg = decode(payload)
                self.paired.emit((node, leaf), head.t_ns,
                                 (node, leaf, head.t_ns, head.seq, msg, payload))
            elif isinstance(head, wire.ReportHeader):
                self.reports[node] = wire.decode_report(payload)
            else:
                raise MessageError(f"unexpected {type(head).__name__}")
        except MessageError:
            self.malformed += 1  # counted in the summary, never fatal

    def fates(self) -> None:
        while True:
            try:
                edge, record = self._fates.get(False)
            except queue.Empty:
                return
            self.paired.fate(edge, round(record.t_send * NS_PER_S), record)

    def flush(self) -> None:
        """At the end of a completed run: everything that waits for a partner goes in."""
        self.paired.flush()

    def leave_out(self, inbox, relayed_until_ns: int) -> dict[str, int]:
        """After an abort (ours): take the emits that came in while the relay still ran and
        the fates it decided, then leave out what has no partner (emits and fates, counted):
        the recording ends with whole emits."""
        while (item := inbox.get(0)) is not None and item[3] <= relayed_until_ns:
            self.take(item)
        self.fates()
        return self.paired.leave_out()


def _figures(graph: Graph, reports: dict[str, dict]) -> dict[str, Any]:
    """Per-link latency, per-node step timing, step time and process usage from the agents'
    reports."""
    latency = {}
    for e in graph.edges:
        samples = reports.get(e.dst_node, {}).get("latency_ns", {}).get(e.dst_port, [])
        latency[e.name] = summarize_ns(samples)
    steps = {}
    for node, r in sorted(reports.items()):
        lateness = r.get("lateness_ns", [])
        period = r.get("period_ns", 0)
        # |interval between consecutive steps - period| = change of lateness
        jitter = [abs(b - a) for a, b in zip(lateness[:-1], lateness[1:], strict=True)]
        steps[node] = {"steps": r.get("steps"), "lateness": summarize_ns(lateness),
                       "period_jitter": summarize_ns(jitter), "period_ms": period / 1e6,
                       "malformed_dropped": sum(n for counts in r.get(
                           "malformed_dropped", {}).values() for n in counts.values())}
    return {"link_latency_ms": latency, "step_timing_ms": steps,
            **inbound.report_figures(reports)}
