"""Losses scripted in time, and replay of a recorded loss trace.

Outages / time intervals: a message sent at t is lost iff start <= t < end for some window
(labels "clear", "in_outage"; windows are sorted and overlapping ones merged). Burst (ours): one
such window whose start is drawn once from the seed and the link (labels "clear", "in_burst").
Per-packet trace: message seq is lost iff trace[seq] == 1; past the end, "wrap" replays
trace[seq % len] and "deliver" loses nothing (labels "replay", "past_end"). Only Burst draws.
"""

import json
import math
from bisect import bisect_right
from pathlib import Path

import numpy as np

from channel.loss.base import LossDecision, LossModel, check_seq, check_seqs, check_times
from channel.seeding import DrawStream
from channel.specs import check_nonnegative, check_span, check_windows
from cpsnav.configbase import parse_yaml, read_text
from cpsnav.errors import ConfigError


def parse_binary_trace(text: str, source: str) -> np.ndarray:
    """Per-packet 0/1 from text: a JSON list, or tokens separated by whitespace or commas."""
    stripped = text.strip()
    if stripped.startswith("["):
        try:
            values = json.loads(stripped)
        except json.JSONDecodeError as e:
            raise ConfigError(f"{source}: not a valid JSON list: {e}") from e
    else:
        values = stripped.replace(",", " ").split()
    out = np.zeros(len(values), bool)
    for i, v in enumerate(values):
        if str(v) not in ("0", "1"):
            raise ConfigError(f"{source}: entry {i} must be 0 or 1, got {v!r}")
        out[i] = str(v) == "1"
    if out.size == 0:
        raise ConfigError(f"{source}: the trace is empty")
    return out


def read_binary_trace(path: str | Path) -> np.ndarray:
    """Read a per-packet 0/1 loss trace file (see `parse_binary_trace`)."""
    return parse_binary_trace(read_text(path), str(path))


def read_trace_spec_file(path: str | Path) -> tuple[np.ndarray | None, list | None]:
    """A trace file: (per-packet losses, None) or (None, intervals) for a mapping with either."""
    text = read_text(path)
    head = text.lstrip()[:1]
    if head == "[" or head.isdigit():
        return parse_binary_trace(text, str(path)), None
    data = parse_yaml(text, str(path))
    if not isinstance(data, dict) or len({"losses", "intervals"} & data.keys()) != 1:
        raise ConfigError(f"{path}: expected a mapping with exactly one of losses, intervals")
    if "losses" in data:
        return parse_binary_trace(json.dumps(data["losses"]), str(path)), None
    return None, check_windows("trace", "intervals", data["intervals"])


class Windows(LossModel):
    """Lost inside any window [start, end) in seconds."""

    kind = "outages"
    labels = ("clear", "in_outage")

    def __init__(self, windows, *, kind: str = "outages"):
        self.kind = kind
        merged: list[list[float]] = []
        for start, end in check_windows(kind, "windows" if kind == "outages" else "intervals",
                                        windows):
            if merged and start <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], end)
            else:
                merged.append([start, end])
        self.windows = [tuple(w) for w in merged]
        self._starts = np.array([w[0] for w in merged], dtype=np.float64)
        self._ends = np.array([w[1] for w in merged], dtype=np.float64)
        self._decisions = (LossDecision(False, self.labels[0]), LossDecision(True, self.labels[1]))

    def _inside(self, t: np.ndarray) -> np.ndarray:
        if self._starts.size == 0:
            return np.zeros(t.shape, bool)
        idx = np.searchsorted(self._starts, t, side="right") - 1
        return (idx >= 0) & (t < self._ends[np.maximum(idx, 0)])

    def decide(self, seq: int, t_send: float) -> LossDecision:
        """`_inside` for one time, in plain floats (a call per message: numpy's per-call
        cost was most of it)."""
        check_seq(seq)
        t = float(t_send)
        k = bisect_right(self.windows, (t, math.inf)) - 1  # the last window starting <= t
        return self._decisions[k >= 0 and t < self.windows[k][1]]

    def decide_batch(self, seqs, t_send=None):
        seqs = check_seqs(seqs)
        lost = self._inside(check_times(t_send, seqs.size, self.kind))
        return lost, lost.astype(np.int8)


class Burst(Windows):
    """Ours: the window [start, start + length_s), start = a + (b - a) u with u draw 0 of stream
    (link, "onsets"): a function of the seed and the link key only (the stack position is in
    the key, see `base.stream_key`), never of the send times. Empty when start + length_s
    rounds to start (length_s = 0)."""

    kind = "burst"
    labels = ("clear", "in_burst")

    def __init__(self, length_s: float, window, *, seed: int, link: str):
        self.length_s = check_nonnegative(self.kind, "length_s", length_s)
        self.window = check_span(self.kind, "window", window)
        a, b = self.window
        self.start_s = a + (b - a) * DrawStream(seed, link, "onsets").at(0)
        self.end_s = self.start_s + self.length_s
        super().__init__([(self.start_s, self.end_s)] if self.end_s > self.start_s else [],
                         kind=self.kind)


class PacketTrace(LossModel):
    """Replay of per-packet 0/1 losses indexed by seq."""

    kind = "trace"
    labels = ("replay", "past_end")

    def __init__(self, losses, beyond: str = "wrap"):
        self.trace = np.asarray(losses, dtype=bool)
        if self.trace.ndim != 1 or self.trace.size == 0:
            raise ConfigError("trace.losses must be a non-empty list of 0/1")
        if beyond not in ("wrap", "deliver"):
            raise ConfigError(f"trace.beyond must be 'wrap' or 'deliver', got {beyond!r}")
        self.beyond = beyond

    def decide_batch(self, seqs, t_send=None):
        seqs = check_seqs(seqs)
        n = self.trace.size
        if self.beyond == "wrap":
            return self.trace[seqs % n], np.zeros(seqs.shape, np.int8)
        past = seqs >= n
        return ~past & self.trace[np.minimum(seqs, n - 1)], past.astype(np.int8)

    def decide(self, seq: int, t_send: float) -> LossDecision:
        lost, code = self.decide_batch(np.array([check_seq(seq)]))
        return LossDecision(bool(lost[0]), self.labels[code[0]])

    def _circular_bursts(self) -> tuple[int, int]:
        lost = int(self.trace.sum())
        starts = int(np.sum(self.trace & ~np.roll(self.trace, 1)))
        return lost, starts

    @property
    def loss_rate(self) -> float | None:
        """The trace's loss fraction when it wraps (the long run); None for "deliver"."""
        return float(self.trace.mean()) if self.beyond == "wrap" else None

    @property
    def mean_burst(self) -> float | None:
        """Mean burst of the wrapped trace (bursts joined across the wrap); None otherwise."""
        lost, starts = self._circular_bursts()
        return lost / starts if self.beyond == "wrap" and starts else None
