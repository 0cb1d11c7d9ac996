"""The in-process bus: every node in this process, driven by the lockstep scheduler.

State: the scheduler, one node and one generator per node (named_rng(seed, node name),
created once and passed to every step), a per-(node, port) emit counter, each node's step
time so far. Inputs: the scenario's Graph and a factory that builds each node by name.
Outputs: every emit (checked against its node's declared outputs) and edge fate to the
sink, a `RunOutcome`. The step time is the wall time inside `node.step` (perf_counter
around each call: about 0.1 us a step, under 1 ms for the Fig. 20 run's 8 000 steps); the
sink's time likewise, around each emit and each grant's fates.
"""

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from time import perf_counter
from typing import Literal

from cpsnav.faults import missed_steps
from cpsnav.graph import Graph
from cpsnav.node import NS_PER_S, Emit, Node, check_emit, drop_counts, node_drops
from cpsnav.runtime.lockstep import Grant, LockstepScheduler
from cpsnav.runtime.sink import Sink
from cpsnav.seeding import named_rng

PROGRESS_EVERY_NS = NS_PER_S // 2
_clock = time.monotonic  # module-level so tests can substitute a fake clock
_sleep = time.sleep


@dataclass
class RunOutcome:
    """How a run ended: status, error text (None when completed), times, steps per node,
    the seconds each node spent in its steps and the run in the sink's calls, what the
    nodes dropped themselves (cpsnav.node.node_drops); with faults (cpsnav.faults), the
    corrupted messages rejected per edge and the steps each faulty node missed."""

    status: Literal["completed", "aborted"]
    error: str | None
    sim_time_s: float
    wall_time_s: float
    steps: dict[str, int] = field(default_factory=dict)
    traceback: str | None = None
    node_drops: dict[str, dict[str, int]] = field(default_factory=dict)
    step_time_s: dict[str, float] = field(default_factory=dict)
    sink_time_s: float = 0.0
    fault_rejected: dict[str, int] = field(default_factory=dict)
    fault_missed_steps: dict[str, int] = field(default_factory=dict)


class _Run:
    def __init__(self, graph: Graph, factory: Callable[[str], Node], sink: Sink, on_progress,
                 realtime: bool):
        self.graph, self.factory = graph, factory
        self.sink = sink
        self.on_progress = on_progress
        self.realtime = realtime
        self.sched: LockstepScheduler | None = None
        self.nodes: dict[str, Node] = {}
        self.rngs = {}
        self.seq: dict[tuple[str, str], int] = {}
        self.step_s: dict[str, float] = {}
        self.sink_s = 0.0
        self.where: str | tuple[str, int] = "setup"  # a phase, or (node, t_ns) of a step
        self.next_progress_ns = PROGRESS_EVERY_NS
        self.reported_ns = -1

    def build(self) -> None:
        self.sched = LockstepScheduler(self.graph)
        for name in self.sched.nodes:
            self.where = f"building node {name}"
            self.nodes[name] = self.factory(name)
            self.rngs[name] = named_rng(self.graph.seed, name)
            self.step_s[name] = 0.0

    def loop(self, start: float) -> None:
        sched = self.sched
        while not sched.finished:
            until = None
            if self.realtime:
                until = sched.next_step_ns()
                if until is not None:
                    delay = start + until / NS_PER_S - _clock()
                    if delay > 0:
                        _sleep(delay)
            grants = sched.grants(until)
            if not grants:
                raise RuntimeError(f"lockstep stalled at sim time {sched.sim_time_ns} ns")
            for g in grants:
                self.run_grant(g)

    def run_grant(self, g: Grant) -> None:
        node, rng, sink = self.nodes[g.node], self.rngs[g.node], self.sink
        spec = self.graph.nodes[g.node].spec
        emitted: list[tuple[int, Emit]] = []
        busy = 0.0
        for t_ns, inbox in zip(g.steps, g.deliveries, strict=True):
            self.where = (g.node, t_ns)  # formatted only if needed (place)
            begin = perf_counter()
            emits = node.step(t_ns, inbox, rng)
            busy += perf_counter() - begin
            for e in emits:
                check_emit(g.node, spec, e)
                key = (g.node, e.port)
                seq = self.seq.get(key, 0)
                self.seq[key] = seq + 1
                begin = perf_counter()
                sink.on_emit(g.node, e.port, t_ns, seq, e.msg, None)
                self.sink_s += perf_counter() - begin
                emitted.append((t_ns, e))
        self.step_s[g.node] += busy
        self.where = f"routing the emits of {g.node}"
        routed = self.sched.complete(g.node, emitted)
        begin = perf_counter()
        sink.on_fates(routed)
        self.sink_s += perf_counter() - begin
        self.progress()

    def place(self) -> str:
        """Where the run is, in words."""
        if isinstance(self.where, str):
            return self.where
        node, t_ns = self.where
        return f"node {node} at t={t_ns / NS_PER_S:.3f} s"

    def progress(self) -> None:
        if self.on_progress is None:
            return
        now = self.sched.sim_time_ns
        if now > self.reported_ns and (now >= self.next_progress_ns or self.sched.finished):
            self.reported_ns = now
            self.where = "on_progress"
            self.on_progress(now / NS_PER_S)
            self.next_progress_ns = (now // PROGRESS_EVERY_NS + 1) * PROGRESS_EVERY_NS

    def outcome(self, status, error, tb, start: float) -> RunOutcome:
        sched = self.sched
        return RunOutcome(
            status=status,
            error=error,
            sim_time_s=0.0 if sched is None else sched.sim_time_ns / NS_PER_S,
            wall_time_s=_clock() - start,
            steps={} if sched is None else {n: sched.steps_done(n) for n in sched.nodes},
            traceback=tb,
            node_drops=node_drops({n: drop_counts(node) for n, node in self.nodes.items()}),
            step_time_s=dict(self.step_s),
            sink_time_s=self.sink_s,
            fault_rejected={} if sched is None else dict(sched.rejected),
            fault_missed_steps=missed_steps(self.nodes),
        )


def run_inproc(
    graph: Graph,
    factory: Callable[[str], Node],
    sink: Sink,
    on_progress: Callable[[float], None] | None = None,
    realtime: bool = False,
) -> RunOutcome:
    """Run `graph` in this process until its end, each node built by `factory(name)`.

    Every emit goes to `sink.on_emit` (payload None) and every edge decision to
    `sink.on_fates` (a grant's together). `on_progress(sim_time_s)` is called about every
    0.5 s of sim time and at the end. wall_time_s counts from the first step (node
    construction excluded). realtime=True paces the same lockstep schedule to the wall
    clock (steps at t start no earlier than start + t): the results are identical to
    lockstep, only the pacing is real. Ctrl-C gives status "aborted" with what ran so far
    delivered to the sink; any other exception also gives "aborted" with its text (and
    traceback) in the outcome; nothing is re-raised, the caller decides the exit code.
    """
    run = _Run(graph, factory, sink, on_progress, realtime)
    start = _clock()
    try:
        run.build()
        start = _clock()
        run.loop(start)
    except KeyboardInterrupt:
        return run.outcome("aborted", f"interrupted (Ctrl-C) during {run.place()}", None, start)
    except Exception as e:  # noqa: BLE001 - reported in the outcome, the launcher decides
        error = f"{run.place()}: {type(e).__name__}: {e}"
        return run.outcome("aborted", error, traceback.format_exc(), start)
    return run.outcome("completed", None, None, start)
