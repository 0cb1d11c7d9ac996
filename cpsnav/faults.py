"""Faults as data in simulated time (ours): what the scenario's `faults:` list does, the same
on every bus.

- Node faults (crash, stall) act inside the node's process: `FaultyNode` wraps the node the
  kind's factory built. The node's steps still come at their times, so the lockstep
  schedule (and every other node's) is unchanged; a crashed or stalled node only skips them.
  A crash drops its inbox and, at the restart, builds the node anew (its state lost; its
  generator, the run's, goes on). A stall keeps the inbox for its first step after.
- Edge faults (partition, duplicate, reorder, corrupt) act on the edge's channel decisions
  where they are made, after the Link's own (`EdgeFaults.apply`): the Link draws exactly
  what it draws without faults, and a fault with p < 1 draws from its own generator,
  named_rng(seed, "fault<i>"), once per message in its window, in send order.
- A corrupted message is delivered with its bits flipped (`flip_bits`, at positions drawn
  from its edge, seq and the seed), and the receiver's CRC-32 check (cpsnav.runtime.inbound)
  rejects it; the receiver counts it per edge.
`events(faults)` lists every fault's start and end for the recording's /faults topic.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from channel.link import Link
from channel.records import COPY_STATE, FateRecord
from cpsnav.fault_config import NODE_FAULTS, FaultConfig
from cpsnav.node import NS_PER_S, Delivery, Emit, Node
from cpsnav.seeding import named_rng, stable_hash

try:  # the extra `fast`: zlib-ng's CRC-32, the same checksum, ~15x faster on a depth frame
    from zlib_ng.zlib_ng import crc32 as _crc32
except ImportError:
    from zlib import crc32 as _crc32

PARTITION, REORDER, CORRUPT = "partition", "reorder", "corrupt"
DUPLICATE = COPY_STATE
_BURST_BITS = 32  # CRC-32 detects every error burst of up to 32 bits


def _window_ns(f: FaultConfig) -> tuple[int, int | None]:
    until = f.until_s
    return round(f.at_s * NS_PER_S), None if until is None else round(until * NS_PER_S)


def _inside(t_ns: int, window: tuple[int, int | None]) -> bool:
    start, end = window
    return start <= t_ns and (end is None or t_ns < end)


# --- node faults -------------------------------------------------------------------------


class FaultyNode(Node):
    """Node `inner` with its crash and stall windows; `rebuild()` makes a fresh one."""

    def __init__(self, inner: Node, rebuild: Callable[[], Node], faults: list[FaultConfig]):
        super().__init__(inner.name, inner.rate_hz)
        self.inner, self._rebuild = inner, rebuild
        self.INPUTS, self.OUTPUTS = inner.INPUTS, inner.OUTPUTS
        self.MAX_STEPS_PER_BATCH = inner.MAX_STEPS_PER_BATCH
        self._crashes = [_window_ns(f) for f in faults if f.kind == "crash"]
        self._stalls = [_window_ns(f) for f in faults if f.kind == "stall"]
        self._down = False  # crashed, not restarted yet
        self._kept: list[Delivery] = []  # a stall's inbox, for its first step after
        self.missed = 0  # steps skipped by a crash or a stall

    @property
    def dropped(self) -> int:
        return int(getattr(self.inner, "dropped", 0))

    @property
    def stale(self) -> int:
        return int(getattr(self.inner, "stale", 0))

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        if any(_inside(t_ns, w) for w in self._crashes):
            self._down, self._kept = True, []
            self.missed += 1
            return []
        if self._down:  # the first step after a crash: the process starts again
            self.inner, self._down = self._rebuild(), False
        if any(_inside(t_ns, w) for w in self._stalls):
            self._kept.extend(inbox)
            self.missed += 1
            return []
        if self._kept:
            inbox, self._kept = self._kept + inbox, []
        return self.inner.step(t_ns, inbox, rng)


def missed_steps(nodes: dict[str, Node]) -> dict[str, int]:
    """The steps each faulty node (a FaultyNode) of `nodes` missed, by name."""
    return {name: n.missed for name, n in sorted(nodes.items()) if isinstance(n, FaultyNode)}


def with_node_faults(make: Callable[[str], Node],
                     faults: list[FaultConfig]) -> Callable[[str], Node]:
    """The factory `make`, wrapping each node that has crash or stall faults."""
    def build(name: str) -> Node:
        mine = [f for f in faults if f.kind in NODE_FAULTS and f.node == name]
        node = make(name)
        return FaultyNode(node, lambda: make(name), mine) if mine else node
    return build


# --- edge faults -------------------------------------------------------------------------


@dataclass
class _Active:
    fault: FaultConfig
    window: tuple[int, int | None]
    rng: np.random.Generator


class EdgeFaults:
    """The edge faults of one edge, applied to its Link's records in send order."""

    def __init__(self, seed: int, faults: list[tuple[int, FaultConfig]]):
        self._faults = [_Active(f, _window_ns(f), named_rng(seed, f"fault{i}"))
                        for i, f in faults]

    def _hits(self, a: _Active) -> bool:
        p = getattr(a.fault, "p", 1.0)
        return p >= 1.0 or a.rng.random() < p

    def apply(self, rec: FateRecord) -> list[FateRecord]:
        """The records of this message after the faults: itself (changed or not), and a
        duplicate's copy after it."""
        out = [rec]
        t_ns = round(rec.t_send * NS_PER_S)
        for a in self._faults:
            rec = out[0]
            if rec.fate != "delivered" or not _inside(t_ns, a.window) or not self._hits(a):
                continue
            f = a.fault
            if f.kind == PARTITION:
                out[0] = FateRecord(rec.link, rec.seq, rec.t_send, "dropped", PARTITION)
            elif f.kind == REORDER:
                out[0] = FateRecord(rec.link, rec.seq, rec.t_send, "delivered", REORDER,
                                    rec.t_deliver + f.delay_s)
            elif f.kind == CORRUPT:
                out[0] = FateRecord(rec.link, rec.seq, rec.t_send, "delivered", CORRUPT,
                                    rec.t_deliver)
            elif f.kind == DUPLICATE:
                out.append(FateRecord(rec.link, rec.seq, rec.t_send, "delivered", DUPLICATE,
                                      rec.t_deliver + f.gap_s))
        return out

    def corrupt_bits(self, t_send_ns: int) -> int | None:
        """How many bits a message sent at t_send_ns loses: those of the first corrupt fault
        whose window holds it; None if none does."""
        return next((a.fault.bits for a in self._faults
                     if a.fault.kind == CORRUPT and _inside(t_send_ns, a.window)), None)


def decide(link: Link, faults: EdgeFaults | None, t_send_s: float) -> list[FateRecord]:
    """The records of one message sent on an edge: its Link's decision, then its faults'."""
    rec = link.send(t_send_s)
    return [rec] if faults is None else faults.apply(rec)


def edge_faults(seed: int, faults: list[FaultConfig]) -> dict[str, EdgeFaults]:
    """The EdgeFaults of every edge that has any, by link name."""
    by_edge: dict[str, list[tuple[int, FaultConfig]]] = {}
    for i, f in enumerate(faults):
        if hasattr(f, "edge"):
            by_edge.setdefault(f.edge, []).append((i, f))
    return {edge: EdgeFaults(seed, fs) for edge, fs in by_edge.items()}


def flip_bits(data: bytes, bits: int, seed: int, edge: str, seq: int) -> bytes:
    """`data` with `bits` distinct bits flipped within one run of 32 consecutive bits, at
    positions drawn from (seed, edge, seq): what a corrupting link delivers."""
    n = 8 * len(data)
    span = min(_BURST_BITS, n)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*stable_hash(edge), seq)))
    start = int(rng.integers(0, n - span + 1))
    flipped = bytearray(data)
    for bit in start + rng.choice(span, size=min(bits, span), replace=False):
        flipped[bit // 8] ^= 1 << (bit % 8)
    return bytes(flipped)


def crc(data: bytes) -> int:
    """The CRC-32 a sender stamps on a message's bytes (zlib's, by zlib-ng if installed)."""
    return _crc32(data)


# --- the record of the faults ------------------------------------------------------------


@dataclass(frozen=True)
class FaultEvent:
    """A fault's start or end, for the /faults topic."""

    t_ns: int
    index: int
    kind: str
    target: str
    phase: str  # "start" or "end"

    def to_dict(self) -> dict:
        return {"t": self.t_ns / NS_PER_S, "index": self.index, "kind": self.kind,
                "target": self.target, "phase": self.phase}


def target(f: FaultConfig) -> str:
    """What fault `f` acts on: its node or its edge."""
    return getattr(f, "node", None) or f.edge


def events(faults: list[FaultConfig]) -> list[FaultEvent]:
    """Every fault's start and end (a crash without restart has none), in time order."""
    out = []
    for i, f in enumerate(faults):
        start, end = _window_ns(f)
        out.append(FaultEvent(start, i, f.kind, target(f), "start"))
        if end is not None:
            out.append(FaultEvent(end, i, f.kind, target(f), "end"))
    return sorted(out, key=lambda e: (e.t_ns, e.index, e.phase != "end"))
