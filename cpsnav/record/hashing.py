"""The content hash of a run: sha256 over its deterministic content only.

Content: every emit as (t_ns, node, port, seq, the digest of its encoded payload,
cpsnav.payload_digest) and every edge decision as its FateRecord.to_dict() (the ideal edges'
too, though run.mcap leaves those out). Both lists are sorted canonically before hashing, so
the order in which a bus delivers them to the recorder (which differs between buses) does
not matter. Wall-clock data never enters the hash. A payload comes as consecutive buffers
(messages.encoded_parts: a depth frame's array is not copied into one bytes object).
"""

import functools
import hashlib
import json
import math

from channel.records import FateRecord
from cpsnav.payload_digest import payload_digest

_CANONICAL = json.JSONEncoder(sort_keys=True, separators=(",", ":"))


@functools.lru_cache(maxsize=1024)  # one entry per (link, fate, state): a run has few
def _frame(link: str, fate: str, state: str) -> tuple[str, str]:
    """The canonical text of a fate record around its seq: what comes before it, and what
    comes between it and t_deliver."""
    quote = _CANONICAL.encode
    return (f'{{"fate":{quote(fate)},"link":{quote(link)},"seq":',
            f',"state":{quote(state)},"t_deliver":')


def fate_text(record: FateRecord) -> str:
    """The canonical JSON of a fate record: sorted keys, compact separators. A record whose
    every field has its declared type and whose times are finite (the usual case) is
    formatted directly, as the JSON encoder would write it (repr of floats and ints, the
    encoder's quoted strings); any other goes through the encoder."""
    link, seq, t_send, fate, state, t_deliver = record
    if (type(link) is str and type(seq) is int and type(t_send) is float
            and type(fate) is str and type(state) is str and math.isfinite(t_send)
            and (t_deliver is None or type(t_deliver) is float and math.isfinite(t_deliver))):
        head, middle = _frame(link, fate, state)
        deliver = "null" if t_deliver is None else repr(t_deliver)
        return f'{head}{seq!r}{middle}{deliver},"t_send":{t_send!r}}}'
    return _CANONICAL.encode(record.to_dict())


class ContentHash:
    """Accumulates emits and fates; `hexdigest()` hashes them in canonical order."""

    def __init__(self) -> None:
        self._emits: list[tuple[int, str, str, int, str]] = []
        self._fates: list[tuple[str, int, str]] = []

    def add_emit(self, t_ns: int, node: str, port: str, seq: int, parts: tuple) -> None:
        """Add an emit whose encoded payload is the concatenation of the buffers `parts`."""
        self._emits.append((t_ns, node, port, seq, payload_digest(parts).hex()))

    def add_digest(self, t_ns: int, node: str, port: str, seq: int, digest: str) -> None:
        """Add an emit by the hex `digest` of its encoded payload (taken elsewhere, by
        cpsnav.payload_digest)."""
        self._emits.append((t_ns, node, port, seq, digest))

    def add_fate(self, record: FateRecord) -> str:
        """Add `record`; return its canonical JSON text (sorted keys, compact)."""
        text = fate_text(record)
        self._fates.append((record.link, record.seq, text))
        return text

    def hexdigest(self) -> str:
        lines = [f"emit\t{t_ns}\t{node}\t{port}\t{seq}\t{digest}\n"
                 for t_ns, node, port, seq, digest in sorted(self._emits)]
        lines += [f"fate\t{text}\n" for _, _, text in sorted(self._fates)]
        return hashlib.sha256("".join(lines).encode()).hexdigest()
