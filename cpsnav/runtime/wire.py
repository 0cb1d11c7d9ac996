"""Envelopes of the Zenoh bus and its key layout.

A Zenoh sample of the bus carries the envelope header (struct-packed, little-endian) as its
attachment and message bytes (`cpsnav.messages.encode`) as its payload, so payloads are
relayed as they are, never re-encoded. Lockstep: a node publishes batches, each the emits
of its runs of steps since the last one (an index in the header, the messages' bytes
concatenated in the payload), its channel decisions on them (its out-edges' Links) and its
progress, the time of its first step not yet run; its downstream nodes subscribe to it
directly. It also publishes bulks, the same merged over longer spans, for the recorder and
for the nodes no other node waits on (the monitor), which so need not wake at every batch.
When each goes out: cpsnav.runtime.outbox. Per-message samples would cost more (thread
wake-ups and a GIL-bound callback each) than they would buy. Keys, under a run
prefix `cpsnav/<run id>`:
- `<prefix>/out/<node>/batch` and `.../bulk` (lockstep), `<prefix>/out/<node>/<port>`
  (realtime emits), `.../report` (measurements, JSON payload);
- `<prefix>/in/<node>/start`, `.../stop`: from the hub; realtime deliveries on
  `<prefix>/in/<node>/<port>` (the sender's emit, relayed by the channel). One wildcard
  subscriber per node sees them in the order sent;
- `<prefix>/alive/<name>`: liveliness tokens (every node, the hub and the recorder);
- `<prefix>/config/<node>/<digest>`: a liveliness token of every agent, declared before its
  `alive` one: the digest of the scenario it loaded (cpsnav.config.digest), which the hub
  checks against its own (a host with another scenario file would record another run);
- `<prefix>/probe/<node>/batch|bulk`: with `--probe` (lockstep), a raw 8-byte Zenoh sample
  (PROBE, the sender's stamp) sent just before each batch or bulk on the same sessions, so
  the bus hop can be compared with a raw Zenoh hop on the same link at the same moment.
Wall-clock stamps are `time.monotonic_ns()`, one clock for every process on a Linux host;
they feed measurements only, never the recorded content.
"""

import json
import math
import re
import struct
from dataclasses import dataclass
from typing import NamedTuple

from cpsnav.errors import ConfigError, MessageError
from cpsnav.payload_digest import DIGEST_BYTES

BATCH, EMIT, STOP, START, REPORT = range(1, 6)


class Item(NamedTuple):
    """One emit in a batch: port, the time of the step that emitted it, its seq (per (node,
    port)), its byte length in the batch payload and the CRC-32 of the message's bytes (the
    receiver's check against corruption, cpsnav.runtime.inbound). `digest`: the payload holds
    the message's digest (DIGEST_BYTES, cpsnav.payload_digest) instead of the message, which
    is all the content hash needs of it (ours: a bulk's depth frame the recorder does not
    write, cpsnav.runtime.outbox); its crc is still the message's. (Named tuples: thousands per run
    are built and re-pointed, several times cheaper than frozen dataclasses.)"""

    port: str
    t_ns: int
    seq: int
    length: int
    crc: int
    digest: bool = False


_ITEM = struct.Struct("<BBqqII")  # port: its position in the batch's port table; digest flag


def _pack_items(items: list[Item]) -> bytes:
    """The batch's port table (count, then each name's length and bytes), then the items."""
    ports = list(dict.fromkeys(i.port for i in items))
    ids = {port: k for k, port in enumerate(ports)}
    table = bytes([len(ports)]) + b"".join(bytes([len(p)]) + p.encode() for p in ports)
    return table + b"".join(_ITEM.pack(ids[i.port], i.digest, i.t_ns, i.seq, i.length, i.crc)
                            for i in items)


def _unpack_items(data: bytes, offset: int, n: int) -> tuple[list[Item], int]:
    """The items (and the offset after them) of a batch envelope."""
    if offset >= len(data):
        raise MessageError(f"envelope of {len(data)} bytes has no port table")
    ports, offset = [], offset + 1
    for _ in range(data[offset - 1]):
        size = data[offset] if offset < len(data) else 0
        ports.append(data[offset + 1:offset + 1 + size].decode())
        offset += 1 + size
    end = offset + n * _ITEM.size
    if len(data) < end:
        raise MessageError(f"envelope of {len(data)} bytes for {n} items at offset {offset}")
    items = []
    for port, digest, t_ns, seq, length, crc in _ITEM.iter_unpack(data[offset:end]):
        if port >= len(ports):
            raise MessageError(f"unknown port id {port}")
        if digest > 1 or digest and length != DIGEST_BYTES:
            raise MessageError(f"digest flag {digest} on an item of {length} bytes")
        items.append(Item(ports[port], t_ns, seq, length, crc, bool(digest)))
    return items, end


def split_payload(payload: bytes, items: list[Item]) -> list[memoryview]:
    """The message bytes of each item, as slices of `payload` (not copied); MessageError if
    the lengths do not add up."""
    if sum(i.length for i in items) != len(payload):
        raise MessageError(f"batch payload of {len(payload)} bytes, items say "
                           f"{sum(i.length for i in items)}")
    view = memoryview(payload)
    out, at = [], 0
    for i in items:
        out.append(view[at:at + i.length])
        at += i.length
    return out


@dataclass(frozen=True)
class EmitHeader:
    """Node -> hub (realtime): one emitted message of step t_ns; seq counts per (node, port);
    the relay forwards it unchanged to the receiver."""

    t_ns: int
    seq: int
    wall_ns: int  # when it was published

    _S = struct.Struct("<Bqqq")

    def pack(self) -> bytes:
        return self._S.pack(EMIT, self.t_ns, self.seq, self.wall_ns)


class FateItem(NamedTuple):
    """One edge decision in a batch: the edge (its index in the config's edge list), the emit
    of the batch it decided on, and the FateRecord's fields (t_deliver None: NaN on the wire)."""

    edge: int
    emit: int
    seq: int
    t_send: float
    fate: str
    state: str
    t_deliver: float | None


_FATE = struct.Struct("<HIqdBdB")
FATES = ("delivered", "dropped", "late")


def _pack_fates(fates: list[FateItem]) -> bytes:
    out = []
    for f in fates:
        state = f.state.encode()
        t_deliver = math.nan if f.t_deliver is None else f.t_deliver
        out.append(_FATE.pack(f.edge, f.emit, f.seq, f.t_send, FATES.index(f.fate), t_deliver,
                              len(state)) + state)
    return b"".join(out)


def _unpack_fates(data: bytes, offset: int, n: int) -> tuple[list[FateItem], int]:
    fates = []
    for _ in range(n):
        edge, emit, seq, t_send, fate, t_deliver, n_state = _FATE.unpack_from(data, offset)
        offset += _FATE.size
        if fate >= len(FATES) or offset + n_state > len(data):
            raise MessageError(f"malformed fate item (fate {fate}, state of {n_state} bytes)")
        state = data[offset:offset + n_state].decode()
        offset += n_state
        fates.append(FateItem(edge, emit, seq, t_send, FATES[fate], state,
                              None if math.isnan(t_deliver) else t_deliver))
    return fates, offset


@dataclass(frozen=True)
class BatchHeader:
    """Node -> its downstream nodes and the recorder (lockstep): the emits of the steps it
    just ran (bytes in the payload, in step order) and its channel decisions on them (a bulk:
    those of several runs of steps); `progress` is the time of its first step not yet run
    (beyond the run's end once it has finished); when it was published (monotonic ns)."""

    progress: int
    sent_ns: int
    emits: list[Item]
    fates: list[FateItem]

    _S = struct.Struct("<BqqII")

    def pack(self) -> bytes:
        head = self._S.pack(BATCH, self.progress, self.sent_ns, len(self.emits),
                            len(self.fates))
        return head + _pack_items(self.emits) + _pack_fates(self.fates)


@dataclass(frozen=True)
class StartHeader:
    """Hub -> node (realtime): step k runs at monotonic time t0_ns + its step time."""

    t0_ns: int

    _S = struct.Struct("<Bq")

    def pack(self) -> bytes:
        return self._S.pack(START, self.t0_ns)


@dataclass(frozen=True)
class StopHeader:
    """Hub -> node: leave the loop and exit (t_ns = -1); in lockstep with t_ns >= 0 (an
    interrupt): run every step at or before t_ns, as if the run ended there, publish the
    last bulk, then wait for the stop to exit."""

    t_ns: int = -1

    _S = struct.Struct("<Bq")

    def pack(self) -> bytes:
        return self._S.pack(STOP, self.t_ns)


@dataclass(frozen=True)
class ReportHeader:
    """Node -> hub (realtime): measurements in the JSON payload."""

    def pack(self) -> bytes:
        return bytes([REPORT])


Header = BatchHeader | EmitHeader | StartHeader | StopHeader | ReportHeader


def unpack(data: bytes | None) -> Header:
    """The envelope header in `data`; MessageError if it is not one."""
    if not data:
        raise MessageError("sample without an envelope header")
    kind = data[0]
    try:
        if kind == BATCH:
            _, progress, sent, n_emits, n_fates = BatchHeader._S.unpack_from(data)
            at = BatchHeader._S.size
            emits, at = _unpack_items(data, at, n_emits)
            fates, end = _unpack_fates(data, at, n_fates)
            if end != len(data):
                raise MessageError(f"batch envelope of {len(data)} bytes, items end at {end}")
            return BatchHeader(progress, sent, emits, fates)
        if kind == EMIT:
            return EmitHeader(*EmitHeader._S.unpack(data)[1:])
        if kind == START:
            return StartHeader(*StartHeader._S.unpack(data)[1:])
        if kind == STOP:
            return StopHeader(*StopHeader._S.unpack(data)[1:])
        if kind == REPORT and len(data) == 1:
            return ReportHeader()
    except (struct.error, UnicodeDecodeError) as e:
        raise MessageError(f"malformed envelope (kind {kind}): {e}") from e
    raise MessageError(f"unknown envelope kind {kind} ({len(data)} bytes)")


def encode_report(report: dict) -> bytes:
    return json.dumps(report, sort_keys=True).encode()


def decode_report(payload: bytes) -> dict:
    try:
        return json.loads(payload)
    except ValueError as e:
        raise MessageError(f"malformed report: {e}") from e


RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")  # one key chunk: no '/', no wildcard


def run_prefix(run_id: str) -> str:
    """The key prefix `cpsnav/<run id>` of a run; ConfigError unless the id is 1 to 64
    letters, digits, '_' or '-' (a run's own id is 32 random hex digits)."""
    if not RUN_ID.match(run_id):
        raise ConfigError(f"--run {run_id!r}: a run id is 1 to 64 letters, digits, '_' or '-'")
    return f"cpsnav/{run_id}"


def in_key(prefix: str, node: str, leaf: str) -> str:
    return f"{prefix}/in/{node}/{leaf}"


def out_key(prefix: str, node: str, leaf: str) -> str:
    return f"{prefix}/out/{node}/{leaf}"


def probe_key(prefix: str, node: str, stream: str) -> str:
    return f"{prefix}/probe/{node}/{stream}"


PROBE = struct.Struct("<q")  # a probe's payload: the sender's monotonic ns before the put


def alive_key(prefix: str, name: str) -> str:
    return f"{prefix}/alive/{name}"


def config_key(prefix: str, node: str, digest: str) -> str:
    return f"{prefix}/config/{node}/{digest}"


def split_key(key: str) -> tuple[str, str]:
    """(node, leaf) of a key `<prefix>/<in|out|probe>/<node>/<leaf>`."""
    head, _, leaf = key.rpartition("/")
    return head.rpartition("/")[2], leaf
