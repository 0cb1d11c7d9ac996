"""The content hash of a run: sha256 over its deterministic content only.

Content: every emit as (t_ns, node, port, seq, sha256 of its encoded payload) and every edge
decision as its FateRecord.to_dict() (the ideal edges' too, though run.mcap leaves those
out). Both lists are sorted canonically before hashing, so the order in which a bus delivers
them to the recorder (which differs between buses) does not matter. Wall-clock data never
enters the hash. A payload comes as consecutive buffers (messages.encoded_parts: a depth
frame's array is not copied into one bytes object); large ones (depth frames) are queued to
a worker thread that digests them (hashlib releases the GIL), so the caller goes on
meanwhile; `hexdigest()` waits for them.
"""

import functools
import hashlib
import json
import math
import queue
import threading

from channel.records import FateRecord

_CANONICAL = json.JSONEncoder(sort_keys=True, separators=(",", ":"))
_quoted = functools.lru_cache(maxsize=1024)(_CANONICAL.encode)  # few distinct strings
BIG_PAYLOAD = 1 << 16  # bytes from which a payload is digested on the worker thread


def _plain(record: FateRecord) -> bool:
    """Every field of `record` has its declared type and both times are finite."""
    t_send, t_deliver = record.t_send, record.t_deliver
    return (type(record.link) is str and type(record.seq) is int and type(t_send) is float
            and type(record.fate) is str and type(record.state) is str
            and math.isfinite(t_send)
            and (t_deliver is None or type(t_deliver) is float and math.isfinite(t_deliver)))


def fate_text(record: FateRecord) -> str:
    """The canonical JSON of a fate record: sorted keys, compact separators. A plain record
    (the usual case) is formatted directly, as the JSON encoder would write it (repr of
    floats and ints, the encoder's quoted strings); any other goes through the encoder."""
    if not _plain(record):
        return _CANONICAL.encode(record.to_dict())
    t_deliver = "null" if record.t_deliver is None else repr(record.t_deliver)
    return (f'{{"fate":{_quoted(record.fate)},"link":{_quoted(record.link)},'
            f'"seq":{record.seq!r},"state":{_quoted(record.state)},'
            f'"t_deliver":{t_deliver},"t_send":{record.t_send!r}}}')


def _digest(parts: tuple) -> str:
    """sha256 hex of the concatenation of `parts`."""
    h = hashlib.sha256(parts[0])
    for part in parts[1:]:
        h.update(part)
    return h.hexdigest()


class ContentHash:
    """Accumulates emits and fates; `hexdigest()` hashes them in canonical order. `close()`
    ends the worker thread."""

    def __init__(self) -> None:
        self._emits: list[tuple[int, str, str, int, str]] = []
        self._fates: list[tuple[str, int, str]] = []
        self._waiting: list[tuple[int, str, str, int]] = []  # big emits, in queue order
        self._digests: list[str] = []  # the worker's digests of them, in the same order
        self._queue: queue.SimpleQueue[tuple | None] = queue.SimpleQueue()
        self._worker: threading.Thread | None = None

    def add_emit(self, t_ns: int, node: str, port: str, seq: int, parts: tuple) -> None:
        """Add an emit whose encoded payload is the concatenation of the buffers `parts`
        (bytes, or a C-contiguous array that nobody modifies any more)."""
        if len(parts) == 1 and len(parts[0]) < BIG_PAYLOAD:
            self._emits.append((t_ns, node, port, seq, hashlib.sha256(parts[0]).hexdigest()))
            return
        if self._worker is None:
            self._worker = threading.Thread(target=self._work, name="content-hash", daemon=True)
            self._worker.start()
        self._queue.put(parts)
        self._waiting.append((t_ns, node, port, seq))

    def add_digest(self, t_ns: int, node: str, port: str, seq: int, digest: str) -> None:
        """Add an emit by the sha256 hex `digest` of its encoded payload (taken elsewhere)."""
        self._emits.append((t_ns, node, port, seq, digest))

    def add_fate(self, record: FateRecord) -> str:
        """Add `record`; return its canonical JSON text (sorted keys, compact)."""
        text = fate_text(record)
        self._fates.append((record.link, record.seq, text))
        return text

    def hexdigest(self) -> str:
        self.close()
        self._emits += [(*e, d) for e, d in zip(self._waiting, self._digests, strict=True)]
        self._waiting, self._digests = [], []
        lines = [f"emit\t{t_ns}\t{node}\t{port}\t{seq}\t{digest}\n"
                 for t_ns, node, port, seq, digest in sorted(self._emits)]
        lines += [f"fate\t{text}\n" for _, _, text in sorted(self._fates)]
        return hashlib.sha256("".join(lines).encode()).hexdigest()

    def close(self) -> None:
        """Wait for the worker's digests and end it (the next big payload starts another)."""
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join()
            self._worker = None

    def _work(self) -> None:
        while (payload := self._queue.get()) is not None:
            self._digests.append(_digest(payload))
