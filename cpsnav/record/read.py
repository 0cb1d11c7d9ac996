"""Read a run.mcap back, also one whose writer was killed (no summary section, no footer).

The file is read as a stream (never seeking to a footer or index): first the byte length of
its complete records is found by walking the record headers (opcode, length) from the start;
the stream reader then sees only that prefix, so a record cut by the kill (a half-written
chunk) is left out and every complete chunk before it is recovered.
"""

import base64
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from cpsnav.config import ScenarioConfig
from cpsnav.errors import RecordingError
from cpsnav.record.recorder import RUN_METADATA, SUMMARY_NAME

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
FOOTER_OPCODE = 0x02


def complete_prefix(f: BinaryIO) -> int:
    """Byte length of the leading magic and the complete records of `f`."""
    size = f.seek(0, 2)
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise RecordingError("not an MCAP file (bad or missing magic)")
    pos = len(MAGIC)
    while pos + _RECORD_HEAD.size <= size:
        f.seek(pos)
        opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
        end = pos + _RECORD_HEAD.size + length
        if end > size:
            break
        pos = end
        if opcode == FOOTER_OPCODE:
            return min(size, pos + len(MAGIC))
    return pos


class _Prefix:
    """A read-only view of the first `limit` bytes of a file."""

    def __init__(self, f: BinaryIO, limit: int):
        self._f, self._left = f, limit

    def read(self, n: int = -1) -> bytes:
        n = self._left if n < 0 else min(n, self._left)
        data = self._f.read(n)
        self._left -= len(data)
        return data


@dataclass
class Recording:
    """What a run.mcap holds: messages by topic (sorted by log time), schema names, metadata."""

    path: Path
    messages: dict[str, list[tuple[int, dict]]] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False  # the footer was there (the writer finished)

    @property
    def count(self) -> int:
        """How many messages were recovered."""
        return sum(len(v) for v in self.messages.values())

    def config(self) -> ScenarioConfig:
        """The run's scenario, from the run metadata."""
        try:
            return ScenarioConfig.model_validate_json(self.metadata[RUN_METADATA]["config"])
        except KeyError as e:
            raise RecordingError(f"{self.path}: no {RUN_METADATA} metadata record") from e

    def topics_of(self, schema: str) -> list[str]:
        """The topics whose schema is `schema`, sorted."""
        return sorted(t for t, s in self.schemas.items() if s == schema)

    def of_schema(self, schema: str) -> list[dict]:
        """The messages of every topic with `schema` (usually one), sorted by log time."""
        rows = [row for t in self.topics_of(schema) for row in self.messages.get(t, [])]
        return [obj for _, obj in sorted(rows, key=lambda r: r[0])]

    def table(self, schema: str, *names: str) -> dict[str, np.ndarray]:
        """Columns `names` of the messages with `schema` as float arrays (null -> nan)."""
        rows = self.of_schema(schema)
        return {n: np.array([np.nan if r.get(n) is None else r[n] for r in rows], dtype=float)
                for n in names}


def depth_image(obj: dict) -> np.ndarray:
    """The uint16 image of a recorded foxglove.RawImage (16UC1)."""
    if obj.get("encoding") != "16UC1":
        raise RecordingError(f"expected a 16UC1 image, got {obj.get('encoding')!r}")
    data = np.frombuffer(base64.b64decode(obj["data"]), dtype="<u2")
    return data.reshape(obj["height"], obj["width"])


def read_run(path: str | Path) -> Recording:
    """Every complete record of `path` (a run.mcap, finished or cut short)."""
    path = Path(path)
    rec = Recording(path)
    channels: dict[int, tuple[str, str]] = {}
    schema_names: dict[int, str] = {}
    rows: list[tuple[str, Message]] = []
    try:
        f = open(path, "rb")
    except OSError as e:
        raise RecordingError(f"{path}: cannot read: {e.strerror}") from e
    with f:
        limit = complete_prefix(f)
        f.seek(0)
        reader = StreamReader(_Prefix(f, limit), record_size_limit=None)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schema_names[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schema_names.get(record.schema_id, ""))
                    rec.schemas[record.topic] = channels[record.id][1]
                elif isinstance(record, Message):
                    rows.append((channels[record.channel_id][0], record))
                elif isinstance(record, Metadata):
                    rec.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    rec.complete = True
        except (EndOfFile, struct.error):
            pass  # the complete records of a cut file end here (or its closing magic is cut)
    for topic, msg in rows:
        rec.messages.setdefault(topic, []).append((msg.log_time, json.loads(msg.data)))
    for topic in rec.messages:
        rec.messages[topic].sort(key=lambda r: r[0])
    return rec


def summary_of(run_dir: str | Path) -> dict[str, Any] | None:
    """DIR/summary.json, or None when the run left none (killed before finishing)."""
    path = Path(run_dir) / SUMMARY_NAME
    return json.loads(path.read_text()) if path.exists() else None
