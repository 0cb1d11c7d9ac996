"""Where a bus reports what happened: every emitted message and every edge decision.

Both buses call the same `Sink` (cpsnav.record.Recorder is the real one). `ListSink` keeps
everything in memory for tests and gives a canonical, order-free view of its content.
"""

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Protocol

from channel.records import FateRecord
from cpsnav.messages import Message, encode
from cpsnav.payload_digest import payload_digest


class Sink(Protocol):
    def on_emit(
        self, node: str, port: str, t_ns: int, seq: int, msg: Message, payload: bytes | None
    ) -> None:
        """An emitted message, before the channel; seq counts per (node, port); payload is
        its encode() bytes when the bus already has them, else None."""

    def on_fate(self, edge: str, record: FateRecord) -> None:
        """One edge decision."""

    def on_fates(self, routed: Iterable[tuple[str, FateRecord]]) -> None:
        """Several edge decisions, (edge, record) in order: the same as on_fate on each."""


@dataclass(frozen=True, slots=True)
class EmitRecord:
    node: str
    port: str
    t_ns: int
    seq: int
    msg: Message
    payload: bytes | None


@dataclass
class ListSink:
    """A Sink that keeps every call in memory."""

    emits: list[EmitRecord] = field(default_factory=list)
    fates: list[tuple[str, FateRecord]] = field(default_factory=list)

    def on_emit(
        self, node: str, port: str, t_ns: int, seq: int, msg: Message, payload: bytes | None
    ) -> None:
        self.emits.append(EmitRecord(node, port, t_ns, seq, msg, payload))

    def on_fate(self, edge: str, record: FateRecord) -> None:
        self.fates.append((edge, record))

    def on_fates(self, routed: Iterable[tuple[str, FateRecord]]) -> None:
        self.fates.extend(routed)

    def content(self) -> tuple[list[tuple], list[tuple]]:
        """Emits as sorted (t_ns, node, port, seq, digest of the encoded message) and fates
        sorted by (edge, seq): equal for runs with equal content, whatever the call order."""
        emits = sorted(
            (e.t_ns, e.node, e.port, e.seq, payload_digest((encode(e.msg),)).hex())
            for e in self.emits
        )
        fates = sorted(((edge, r.seq, r) for edge, r in self.fates), key=lambda f: f[:2])
        return emits, fates
