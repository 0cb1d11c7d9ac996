"""Where two recordings of a run part: the first differing message and field, per topic counts.

`compare_runs(dir_a, dir_b)` pairs the messages of each topic of the two run.mcap files in
log-time order (ties in recorded order) and compares each pair exactly: the canonical JSON
(sorted keys, compact, orjson) of both must be the same bytes, so floats compare bit for bit
(-0.0 is not 0.0, 1 is not 1.0) and a non-finite float, recorded as null, equals itself. A
pair with the same content but other log times differs in `<log_time>`.

`stream_digests(dir)` gives a short digest per message (its log time and canonical JSON),
compact enough for a golden file; `first_digest_divergence(golden, dir)` names where a run
leaves such a file.
"""

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson

from cpsnav.record.read import read_run
from cpsnav.record.recorder import FATES_TOPIC, MCAP_NAME

MISSING_IN_A, MISSING_IN_B = "<missing in A>", "<missing in B>"
LOG_TIME, CONTENT = "<log_time>", "<content>"
ABSENT = "<absent>"  # the value of a key (or list item) one side lacks
LONG = 64  # characters from which a value is shown shortened
SHOWN = 32  # characters shown of a shortened value
DIGEST_HEX = 12

Row = tuple[int, dict]  # (log time ns, message) as cpsnav.record.read gives them


@dataclass(frozen=True)
class Divergence:
    """One differing message: its topic, sim time (s), seq (index within the topic, or the
    FateRecord's seq on /channel/fates), first differing field (dotted path, `[i]` for list
    items, or a `<...>` marker) and the values of A and B there (long ones shortened)."""

    topic: str
    t_s: float
    seq: int
    field: str
    a: Any
    b: Any


@dataclass(frozen=True)
class RunDiff:
    """The earliest divergence (None if none) and per topic (n_a, n_b, n_differing)."""

    first: Divergence | None
    per_topic: dict[str, tuple[int, int, int]]

    @property
    def equal(self) -> bool:
        return all(n == 0 for _, _, n in self.per_topic.values())


def canonical(obj: Any) -> bytes:
    """The canonical JSON of `obj`: sorted keys, compact, floats as repr (non-finite: null)."""
    return orjson.dumps(obj, option=orjson.OPT_SORT_KEYS)


# --- showing values ---------------------------------------------------------------------------

def _common_prefix(a: str, b: str) -> int:
    """The length of the longest common prefix of `a` and `b` (C-speed slice compares)."""
    lo, hi = 0, min(len(a), len(b))
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if a[:mid] == b[:mid]:
            lo = mid
        else:
            hi = mid - 1
    return lo


def _text(value: Any) -> Any:
    """Scalars as they are; a mapping or list as its JSON text."""
    return canonical(value).decode() if isinstance(value, dict | list) else value


def _short(value: Any, start: int = 0) -> Any:
    """`value` (as `_text`), a long string as SHOWN characters from `start` and its length."""
    value = _text(value)
    if not isinstance(value, str) or len(value) <= LONG:
        return value
    where = f"from char {start}: " if start else ""
    return f"{where}{value[start:start + SHOWN]}... ({len(value)} chars)"


def _shown(a: Any, b: Any) -> tuple[Any, Any]:
    """`a` and `b` for a Divergence; two long strings from where they first differ."""
    a, b = _text(a), _text(b)
    start = _common_prefix(a, b) if isinstance(a, str) and isinstance(b, str) else 0
    return _short(a, start), _short(b, start)


# --- comparing messages -----------------------------------------------------------------------

def _join(path: tuple[str | int, ...]) -> str:
    text = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")
    return text or "<message>"


def _item(items: list, i: int) -> Any:
    return items[i] if i < len(items) else ABSENT


def first_field(a: Any, b: Any, path: tuple[str | int, ...] = ()) -> tuple[str, Any, Any] | None:
    """(path, value in a, value in b) of the first differing leaf of `a` and `b` (keys in a's
    order, then b's others; ABSENT for a key or item one lacks), or None if they are equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in [*a, *(k for k in b if k not in a)]:
            if key not in b or key not in a:
                return _join((*path, key)), a.get(key, ABSENT), b.get(key, ABSENT)
            if found := first_field(a[key], b[key], (*path, key)):
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i in range(max(len(a), len(b))):
            if i >= len(a) or i >= len(b):
                return _join((*path, i)), _item(a, i), _item(b, i)
            if found := first_field(a[i], b[i], (*path, i)):
                return found
        return None
    return None if canonical(a) == canonical(b) else (_join(path), a, b)


def _seq(topic: str, index: int, obj: dict) -> int:
    """The seq of a Divergence: the FateRecord's own on /channel/fates, else the index."""
    return obj.get("seq", index) if topic == FATES_TOPIC else index


def _pair_divergence(topic: str, index: int, row_a: Row | None,
                     row_b: Row | None) -> Divergence | None:
    """The Divergence of the index-th messages of `topic` (None: one side has none)."""
    if row_a is None or row_b is None:
        t_ns, obj = row_a or row_b
        field = MISSING_IN_B if row_b is None else MISSING_IN_A
        a, b = (_short(obj), None) if row_b is None else (None, _short(obj))
        return Divergence(topic, t_ns / 1e9, _seq(topic, index, obj), field, a, b)
    (t_a, obj_a), (t_b, obj_b) = row_a, row_b
    seq, t_s = _seq(topic, index, obj_a), min(t_a, t_b) / 1e9
    if canonical(obj_a) != canonical(obj_b):  # then some leaf differs
        field, a, b = first_field(obj_a, obj_b)
        return Divergence(topic, t_s, seq, field, *_shown(a, b))
    if t_a != t_b:
        return Divergence(topic, t_s, seq, LOG_TIME, t_a, t_b)
    return None


def _topic_diff(topic: str, rows_a: list[Row],
                rows_b: list[Row]) -> tuple[Divergence | None, int]:
    """The first Divergence of one topic and how many of its message pairs differ."""
    first, count = None, 0
    for i in range(max(len(rows_a), len(rows_b))):
        d = _pair_divergence(topic, i, rows_a[i] if i < len(rows_a) else None,
                             rows_b[i] if i < len(rows_b) else None)
        if d is not None:
            count += 1
            first = first or d
    return first, count


def earliest(divergences: list[Divergence]) -> Divergence | None:
    """The divergence of the least sim time (ties: the least topic name), or None."""
    return min(divergences, key=lambda d: (d.t_s, d.topic), default=None)


def compare_runs(dir_a: str | Path, dir_b: str | Path) -> RunDiff:
    """Compare DIR_A/run.mcap and DIR_B/run.mcap, every topic of either (RecordingError if
    one cannot be read)."""
    a = read_run(Path(dir_a) / MCAP_NAME).messages
    b = read_run(Path(dir_b) / MCAP_NAME).messages
    firsts, per_topic = [], {}
    for topic in sorted(a.keys() | b.keys()):
        rows_a, rows_b = a.get(topic, []), b.get(topic, [])
        first, count = _topic_diff(topic, rows_a, rows_b)
        per_topic[topic] = (len(rows_a), len(rows_b), count)
        if first is not None:
            firsts.append(first)
    return RunDiff(earliest(firsts), per_topic)


# --- digests ----------------------------------------------------------------------------------

def digest(t_ns: int, obj: dict) -> str:
    """DIGEST_HEX hex of the sha256 of a message's log time and canonical JSON."""
    return hashlib.sha256(b"%d\n%b" % (t_ns, canonical(obj))).hexdigest()[:DIGEST_HEX]


def stream_digests(run_dir: str | Path) -> dict[str, list[str]]:
    """Per topic of DIR/run.mcap, the digest of each message in log-time order."""
    messages = read_run(Path(run_dir) / MCAP_NAME).messages
    return {topic: [digest(t, obj) for t, obj in rows] for topic, rows in sorted(messages.items())}


def _digest_divergence(topic: str, golden: list[str],
                       rows: list[Row]) -> Divergence | None:
    """The first message of `topic` whose digest is not the golden one (A: golden, B: the
    current run). One the current run lacks gets the time of its last message (it is no
    earlier) and its index as seq."""
    for i in range(max(len(golden), len(rows))):
        if i >= len(rows):
            t_ns = rows[-1][0] if rows else 0
            return Divergence(topic, t_ns / 1e9, i, MISSING_IN_B, golden[i], None)
        t_ns, obj = rows[i]
        now = digest(t_ns, obj)
        if i >= len(golden) or now != golden[i]:
            field, was = (MISSING_IN_A, None) if i >= len(golden) else (CONTENT, golden[i])
            return Divergence(topic, t_ns / 1e9, _seq(topic, i, obj), field, was, now)
    return None


def first_digest_divergence(golden: dict[str, list[str]],
                            current_dir: str | Path) -> Divergence | None:
    """The earliest message of DIR/run.mcap whose digest differs from `golden` (as
    stream_digests gave it), or that one side lacks; None when every digest matches."""
    messages = read_run(Path(current_dir) / MCAP_NAME).messages
    found = [_digest_divergence(topic, golden.get(topic, []), messages.get(topic, []))
             for topic in sorted(golden.keys() | messages.keys())]
    return earliest([d for d in found if d is not None])
