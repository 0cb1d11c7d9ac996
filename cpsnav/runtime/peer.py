"""One node's share of the lockstep semantics, for a node in its own process (Zenoh bus).

State: the node's step times, the next step to run, the progress of each upstream node (the
time of its first step not yet run, as its last batch said), the deliveries waiting for each
future step, and the seeded Links of the node's out-edges.
Inputs: the batches of the upstream nodes (`receive`; a batch its sender cannot have sent
is refused, cpsnav.runtime.inbound). Outputs: the steps the node may run
now (`runnable`) with their inboxes, and the fates of its emits (`route`); which stream of
its upstream nodes it reads (`stream`) and whether it publishes batches at all.

The semantics are the LockstepScheduler's (cpsnav.runtime.lockstep), decided where the data
is instead of in one place: a step t may run once every upstream node has run every step
before t (its progress >= t); a delivered message is seen at the first step t > t_send with
t >= t_deliver; an inbox is sorted by (t_deliver, t_send, edge, seq); each out-edge's Link
decides on the emits in step order. A batch of an upstream node holds everything it emitted
before its progress (batches of one publisher arrive in order), so the inboxes of runnable
steps are complete and the content is the in-process bus's, bit for bit.
"""

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass

from channel.link import Link
from cpsnav.errors import Rejected
from cpsnav.faults import CORRUPT, EdgeFaults, decide
from cpsnav.graph import Graph
from cpsnav.messages import Message
from cpsnav.node import NS_PER_S, Delivery, final_progress, next_step_time
from cpsnav.runtime import wire
from cpsnav.runtime.inbound import check_crc, reject_corrupted
from cpsnav.runtime.lockstep import StepInboxes


@dataclass(frozen=True, slots=True)
class _Route:
    edge: int  # index in the config's edge list
    link: Link
    faults: EdgeFaults | None


class PeerSchedule:
    """Lockstep bookkeeping of node `node`; `max_batch` limits the steps per `runnable()`."""

    def __init__(self, graph: Graph, node: str, max_batch: int | None = None):
        self.end_ns = graph.end_ns
        self._inboxes = StepInboxes(graph.nodes[node].rate_hz, self.end_ns)
        self.times, self.n_steps = self._inboxes.times, self._inboxes.n_steps
        self.next = 0
        self.last = self.n_steps  # the steps to run: every one, or those up to a stop time
        self.max_batch = max_batch
        edges = graph.edges
        self.edge_names = [e.name for e in edges]
        self.inputs = {e.index: e.dst_port for e in edges if e.dst_node == node}
        self.progress = {e.src_node: 0 for e in edges if e.dst_node == node}
        self.final = {src: final_progress(graph.nodes[src].rate_hz, self.end_ns)
                      for src in self.progress}
        self.edge_from = [(e.src_node, e.src_port) for e in edges]
        self.downstream = sorted({e.dst_node for e in edges if e.src_node == node})
        sinks = {e.dst_node for e in edges} - {e.src_node for e in edges}
        # A node no other node waits on (a sink: the monitor) needs no batch at once: it
        # reads its upstream nodes' bulk stream (the recorder's), the others their batches.
        self.stream = "bulk" if node in sinks or not self.downstream else "batch"
        self.publishes_batches = any(d not in sinks for d in self.downstream)
        self.bulk_read_ports = frozenset(e.src_port for e in edges
                                         if e.src_node == node and e.dst_node in sinks)
        self._reader_rates = sorted({graph.nodes[d].rate_hz for d in self.downstream
                                     if d not in sinks})
        links, faults = graph.links(), graph.edge_faults()
        self.seed = graph.seed
        self.in_faults = {e.index: faults[e.name] for e in edges
                          if e.dst_node == node and e.name in faults}
        self.rejected: dict[str, int] = {}  # corrupted messages rejected, by edge name
        self.routes: dict[str, list[_Route]] = {}
        for e in edges:
            if e.src_node == node:
                self.routes.setdefault(e.src_port, []).append(
                    _Route(e.index, links[e.name], faults.get(e.name)))

    @property
    def finished(self) -> bool:
        return self.next >= self.last

    def stop_at(self, t_ns: int) -> None:
        """Run no step after t_ns (an interrupt): the run ends there for this node."""
        self.last = min(self.last, bisect_right(self.times, t_ns, hi=self.n_steps))

    @property
    def progress_ns(self) -> int:
        """The time of the first step not run yet (beyond end_ns once finished)."""
        return self.times[self.next]

    def unblocks(self, since_ns: int, progress_ns: int) -> bool:
        """True if a progress of `progress_ns` (up from `since_ns`) lets a downstream node
        that reads batches run a step it could not run before: one at a time t with
        since_ns < t <= progress_ns, within the run (cpsnav.runtime.outbox)."""
        until = min(progress_ns, self.end_ns)
        return any(next_step_time(rate, since_ns) <= until for rate in self._reader_rates)

    def runnable(self) -> list[tuple[int, list[Delivery]]]:
        """The steps (time, inbox) to run now, in order; marks them run."""
        horizon = min(self.progress.values(), default=self.end_ns)
        out = []
        while (self.next < self.last and self.times[self.next] <= horizon
               and (self.max_batch is None or len(out) < self.max_batch)):
            out.append((self.times[self.next], self._inboxes.take(self.next)))
            self.next += 1
        return out

    def route(self, emits: list[wire.Item]) -> list[wire.FateItem]:
        """The out-edges' decisions on `emits` (the batch's emits, in step order)."""
        fates = []
        for index, item in enumerate(emits):
            t_s = item.t_ns / NS_PER_S
            for r in self.routes.get(item.port, ()):
                for rec in decide(r.link, r.faults, t_s):
                    fates.append(wire.FateItem(r.edge, index, rec.seq, rec.t_send, rec.fate,
                                               rec.state, rec.t_deliver))
        return fates

    def receive(self, src: str, head: wire.BatchHeader, payloads: list[bytes],
                read: Callable[[str, bytes, int], Message]) -> None:
        """An upstream node's batch (`payloads`: its emits' bytes): its progress, and the
        messages delivered to this node (`read(port, data, t_ns)`: the message, checked).
        Rejected, and nothing changed, if `src` cannot have sent it."""
        self._check(src, head)
        delivered = [(f, self.inputs[f.edge]) for f in head.fates
                     if f.edge in self.inputs and f.fate == "delivered"]
        corrupted, intact = [], []
        for f, port in delivered:
            bits = self._corrupt_bits(f, head.emits[f.emit].t_ns)
            if bits is None:
                check_crc(payloads[f.emit], head.emits[f.emit].crc)
                intact.append((f, port))
            else:
                corrupted.append((f, bits))
        msgs = [read(port, payloads[f.emit], head.emits[f.emit].t_ns) for f, port in intact]
        for f, bits in corrupted:  # what the link flipped: the check rejects it, per edge
            name = self.edge_names[f.edge]
            reject_corrupted(payloads[f.emit], head.emits[f.emit].crc, bits, self.seed, name,
                             f.seq)
            self.rejected[name] = self.rejected.get(name, 0) + 1
        for (f, port), msg in zip(intact, msgs, strict=True):
            self._inboxes.add(self.next, self.edge_names[f.edge], f.seq, head.emits[f.emit].t_ns,
                              f.t_deliver, port, msg)
        self.progress[src] = head.progress

    def _corrupt_bits(self, f: wire.FateItem, t_send_ns: int) -> int | None:
        """The bits a corrupt fault flips in this delivery; None if it is not corrupted."""
        faults = self.in_faults.get(f.edge)
        return None if f.state != CORRUPT or faults is None else faults.corrupt_bits(t_send_ns)

    def _check(self, src: str, head: wire.BatchHeader) -> None:
        """Rejected unless the batch's progress lies between src's last one and its end,
        its emits between the two, and its fates are on src's edges, delivered in time."""
        if src not in self.progress:
            raise Rejected("sender", f"a batch from {src}, which does not feed this node")
        last, final = self.progress[src], self.final[src]
        if not last <= head.progress <= final:
            raise Rejected("progress", f"{src}'s progress {head.progress} ns outside "
                                       f"[{last}, {final}]")
        if any(not last <= i.t_ns < head.progress for i in head.emits):
            raise Rejected("time", f"an emit outside [{last}, {head.progress}) ns")
        for f in head.fates:
            if (f.emit >= len(head.emits) or f.edge >= len(self.edge_from)
                    or self.edge_from[f.edge] != (src, head.emits[f.emit].port)):
                raise Rejected("sender", f"a fate on edge {f.edge}, emit {f.emit}")
            if f.edge in self.inputs and head.emits[f.emit].digest:
                raise Rejected("envelope", f"a digest where a message to this node is due "
                                           f"(edge {f.edge}, emit {f.emit})")
            if f.fate == "delivered" and not (f.t_deliver is not None and math.isfinite(
                    f.t_deliver) and f.t_deliver >= f.t_send):
                raise Rejected("time", f"delivered at {f.t_deliver}, sent at {f.t_send} s")
