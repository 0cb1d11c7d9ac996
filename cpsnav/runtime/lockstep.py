"""The conservative lockstep scheduler: which node may run which steps, and where messages go.

The in-process bus runs on it; over Zenoh every agent keeps its own share of the same rules
(cpsnav.runtime.peer).
State: per node, its step times (cpsnav.node.step_time, <= end_ns), the first step
not yet granted, the first step not yet completed, busy or idle, and the deliveries waiting
for each of its future steps; one seeded channel Link per edge. Inputs: `complete(node,
emitted)`. Outputs: `grants()` and the (edge, FateRecord) of every (emit, edge) pair.
Parameters: the scenario's Graph (cpsnav.graph).

Semantics (issue 4, the same on every bus):
- a message emitted at t_send on an edge is offered to that edge's Link at t_send (seconds),
  in emission order; if delivered at t_deliver (rounded to integer ns) the receiver sees it
  at its first step t with t > t_send and t >= t_deliver. Late and dropped messages are
  recorded, never delivered; a delivery due after end_ns is never seen;
- a step's inbox is sorted by (t_deliver_ns, t_send_ns, edge name, seq);
- node n may run its steps t <= min(end_ns, horizon(n)), horizon(n) = min over upstream m
  of the time of m's first step not completed (in flight counts as not completed). Every
  message visible at those steps has then been routed, so results never depend on the
  order in which grants are processed. The node whose first uncompleted step is earliest
  can always run it, so cycles (plant <-> controller) never deadlock;
- step k of a node at rate f is at round(k / f) ns: clocks at multiples of each other tick
  together (the 30 Hz guidance and the 10 Hz controller every 100 ms), so a controller step
  sees the guidance output of the previous guidance step, not of one sent 1 ns before it.
Cost: grants() is O(nodes + edges + delivered messages granted), complete() O(emits x
fan-out); no scan of other nodes' queues.
"""

from bisect import bisect_left, bisect_right
from dataclasses import dataclass

from channel.link import Link
from channel.records import FateRecord
from cpsnav.faults import CORRUPT, EdgeFaults, decide
from cpsnav.graph import Graph
from cpsnav.node import NS_PER_S, Delivery, Emit, step_time, step_times
from cpsnav.runtime.inbound import corrupted_delivery


class StepInboxes:
    """A node's step times (and the first one after the end) and the deliveries waiting for
    its future steps: the visibility rule and the inbox order, for both schedulers."""

    def __init__(self, rate_hz: float, end_ns: int):
        self.times = step_times(rate_hz, end_ns)  # steps k = 0 .. n_steps-1 ...
        self.n_steps = len(self.times)
        self.times.append(step_time(rate_hz, self.n_steps))  # ... and the first after the end
        # step index -> [(t_deliver_ns, t_send_ns, edge, seq, Delivery)]
        self._waiting: dict[int, list[tuple]] = {}

    def add(self, first_open: int, edge: str, seq: int, t_send_ns: int, t_deliver_s: float,
            port: str, msg) -> None:
        """Queue a delivered message for the first step t with t > t_send and t >= t_deliver
        (none if that is after the run). RuntimeError if that step comes before
        `first_open`, the first step not handed out yet."""
        t_deliver_ns = round(t_deliver_s * NS_PER_S)
        k = max(bisect_right(self.times, t_send_ns), bisect_left(self.times, t_deliver_ns))
        if k >= self.n_steps:
            return
        if k < first_open:
            raise RuntimeError(f"lockstep invariant broken: {edge} seq {seq} is due at step "
                               f"{k}, which already ran")
        entry = (t_deliver_ns, t_send_ns, edge, seq, Delivery(port, t_send_ns, seq, msg))
        waiting = self._waiting.get(k)
        if waiting is None:
            self._waiting[k] = [entry]
        else:
            waiting.append(entry)

    def take(self, k: int) -> list[Delivery]:
        """Step k's inbox, sorted by (t_deliver, t_send, edge, seq)."""
        waiting = self._waiting.pop(k, None)
        if waiting is None:
            return []
        waiting.sort()  # (edge, seq) is unique, so the Delivery is never compared
        return [w[4] for w in waiting]


@dataclass(frozen=True, slots=True)
class Grant:
    """Steps (times in ns) a node may run now, with one inbox per step."""

    node: str
    steps: list[int]
    deliveries: list[list[Delivery]]


@dataclass(frozen=True, slots=True)
class _Route:
    edge: str
    link: Link
    faults: EdgeFaults | None
    dst: "_NodeState"
    dst_port: str


class _NodeState:
    __slots__ = ("name", "inboxes", "times", "n_steps", "next", "done", "busy", "upstream",
                 "routes", "outputs")

    def __init__(self, name: str, rate_hz: float, end_ns: int, outputs: frozenset[str]):
        self.name = name
        self.inboxes = StepInboxes(rate_hz, end_ns)
        self.times, self.n_steps = self.inboxes.times, self.inboxes.n_steps
        self.next = 0  # first step not granted
        self.done = 0  # first step not completed
        self.busy = False
        self.upstream: list[_NodeState] = []
        self.routes: dict[str, list[_Route]] = {}
        self.outputs = outputs


class LockstepScheduler:
    """Grants steps to idle nodes and routes their emits through the edges' Links."""

    def __init__(self, graph: Graph):
        self.end_ns = graph.end_ns
        self._nodes = {
            name: _NodeState(name, n.rate_hz, self.end_ns, frozenset(n.spec.outputs))
            for name, n in graph.nodes.items()
        }
        self.nodes: tuple[str, ...] = tuple(self._nodes)
        self.links = graph.links()
        faults = graph.edge_faults()
        self.seed = graph.seed
        self.rejected: dict[str, int] = {}  # corrupted messages the receivers rejected, by edge
        for e in graph.edges:
            src, dst = self._nodes[e.src_node], self._nodes[e.dst_node]
            src.routes.setdefault(e.src_port, []).append(
                _Route(e.name, self.links[e.name], faults.get(e.name), dst, e.dst_port)
            )
            if src not in dst.upstream:
                dst.upstream.append(src)
        self._unfinished = sum(1 for s in self._nodes.values() if s.n_steps > 0)

    @property
    def finished(self) -> bool:
        """True when every node completed every step <= end_ns."""
        return self._unfinished == 0

    @property
    def sim_time_ns(self) -> int:
        """Every step before this time is complete (end_ns once finished)."""
        return min(self.end_ns, min(s.times[s.done] for s in self._nodes.values()))

    def steps_done(self, node: str) -> int:
        """How many steps `node` has completed."""
        return self._nodes[node].done

    def _last_runnable(self, st: _NodeState, until_ns: int) -> int:
        """Index of the last step `st` may run now (< st.next when none)."""
        limit = until_ns
        for up in st.upstream:
            h = up.times[up.done]
            if h < limit:
                limit = h
        return bisect_right(st.times, limit, 0, st.n_steps) - 1

    def next_step_ns(self) -> int | None:
        """The earliest step time `grants()` would hand out now; None if none is runnable."""
        best = None
        for st in self._nodes.values():
            if not st.busy and st.next < st.n_steps:
                t = st.times[st.next]
                if (best is None or t < best) and self._last_runnable(st, self.end_ns) >= st.next:
                    best = t
        return best

    def grants(self, until_ns: int | None = None) -> list[Grant]:
        """A grant for every idle node with runnable steps (those <= until_ns if given)."""
        until = self.end_ns if until_ns is None else min(self.end_ns, until_ns)
        out = []
        for st in self._nodes.values():
            if st.busy or st.next >= st.n_steps:
                continue
            last = self._last_runnable(st, until)
            if last >= st.next:
                out.append(self._grant(st, last))
        return out

    @staticmethod
    def _grant(st: _NodeState, last: int) -> Grant:
        ks = range(st.next, last + 1)
        inboxes = [st.inboxes.take(k) for k in ks]
        st.next = last + 1
        st.busy = True
        return Grant(st.name, st.times[ks.start:ks.stop], inboxes)

    def complete(self, node: str, emitted: list[tuple[int, Emit]]
                 ) -> list[tuple[str, FateRecord]]:
        """Route the emits of `node`'s granted steps (in step order) and mark it idle; the
        (edge, fate record) of each (emit, edge) pair, in order."""
        st = self._nodes[node]
        if not st.busy:
            raise RuntimeError(f"complete({node!r}): the node has no grant in flight")
        granted = st.times[st.done:st.next]
        k = 0
        routed = []
        for t_ns, emit in emitted:
            while k < len(granted) and granted[k] < t_ns:
                k += 1
            if k == len(granted) or granted[k] != t_ns:
                raise ValueError(
                    f"{node}: emit at t_ns={t_ns} is not a granted step in order "
                    f"(granted {granted[0]}..{granted[-1]} ns, {len(granted)} steps)"
                )
            routes = st.routes.get(emit.port)
            if routes is None:
                if emit.port not in st.outputs:
                    raise ValueError(f"{node} has no output port {emit.port!r}")
                continue
            t_s = t_ns / NS_PER_S
            for r in routes:
                faulty = r.faults is not None
                for rec in decide(r.link, r.faults, t_s) if faulty else (r.link.send(t_s),):
                    routed.append((r.edge, rec))
                    if rec.fate != "delivered":
                        continue
                    if faulty and rec.state == CORRUPT:
                        bits = r.faults.corrupt_bits(t_ns)
                        corrupted_delivery(emit.msg, bits, self.seed, r.edge, rec.seq)
                        self.rejected[r.edge] = self.rejected.get(r.edge, 0) + 1
                        continue
                    r.dst.inboxes.add(r.dst.next, r.edge, rec.seq, t_ns, rec.t_deliver,
                                      r.dst_port, emit.msg)
        st.done = st.next
        st.busy = False
        if st.done == st.n_steps:
            self._unfinished -= 1
        return routed
