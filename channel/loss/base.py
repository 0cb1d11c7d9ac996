"""The loss-model interface: per-message decisions, a batch API, and the sequential Markov base.

A model decides the fate of message `seq` (0, 1, 2, ...) sent at `t_send` seconds. Its state
label says which model state the decision used. Every draw comes from `channel.seeding.DrawStream`
keyed by the link (or radio) and indexed by seq, so a fate is a pure function of (seed, link, seq,
and t_send for timed models).
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from channel.seeding import DrawStream

CHUNK = 1 << 20  # draws per vectorised step of a Markov chain


@dataclass(frozen=True, slots=True)
class LossDecision:
    """The fate of one message: lost or not, and the label of the model state that decided it."""

    lost: bool
    state: str


def check_seq(seq: int) -> int:
    if isinstance(seq, bool) or int(seq) != seq or seq < 0:
        raise ValueError(f"sequence number must be an integer >= 0, got {seq!r}")
    return int(seq)


def check_seqs(seqs: np.ndarray) -> np.ndarray:
    seqs = np.asarray(seqs)
    if seqs.ndim != 1 or (seqs.size and not np.issubdtype(seqs.dtype, np.integer)):
        raise ValueError("seqs must be a 1-D integer array")
    seqs = seqs.astype(np.int64, copy=False)
    if seqs.size and seqs.min() < 0:
        raise ValueError("sequence numbers must be >= 0")
    return seqs


def check_times(t_send: np.ndarray | None, n: int, kind: str) -> np.ndarray:
    if t_send is None:
        raise ValueError(f"{kind}: decide_batch needs t_send (send times in seconds)")
    t = np.asarray(t_send, dtype=np.float64)
    if t.shape != (n,):
        raise ValueError(f"{kind}: t_send must have the shape of seqs ({n},), got {t.shape}")
    return t


def draws(stream: DrawStream, seqs: np.ndarray) -> np.ndarray:
    """stream draws at `seqs`, reading one contiguous range when the seqs are dense."""
    if seqs.size == 0:
        return np.empty(0)
    lo, hi = int(seqs.min()), int(seqs.max()) + 1
    if hi - lo <= 4 * seqs.size:
        return stream.range(lo, hi - lo)[seqs - lo]
    return stream.many(seqs)


def stream_key(link: str, position: int) -> str:
    """The stream key of the model at `position` in a link's stack (the link name for the first)."""
    return link if position == 0 else f"{link}#{position}"


class LossModel(ABC):
    """A loss model. `labels[code]` names the state codes that `decide_batch` returns."""

    kind: str = "loss"
    labels: tuple[str, ...] = ()

    @abstractmethod
    def decide(self, seq: int, t_send: float) -> LossDecision:
        """The fate of message `seq` sent at `t_send` seconds."""

    @abstractmethod
    def decide_batch(
        self, seqs: np.ndarray, t_send: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fates of many messages: (lost: bool array, state codes: int8 array)."""

    @property
    def loss_rate(self) -> float | None:
        """Theoretical long-run loss rate (None where the model has none)."""
        return None

    @property
    def mean_burst(self) -> float | None:
        """Theoretical mean burst length in packets (None where the model has none)."""
        return None

    def burst_pmf(self, kmax: int) -> np.ndarray | None:
        """Theoretical P(burst length = k), k = 1..kmax, where the model gives one."""
        return None


_KEPT = LossDecision(False, "none")  # immutable: one for every message NoLoss keeps


class NoLoss(LossModel):
    """Never loses a message (an empty stack)."""

    kind = "none"
    labels = ("none",)

    def decide(self, seq: int, t_send: float) -> LossDecision:
        check_seq(seq)
        return _KEPT

    def decide_batch(self, seqs, t_send=None):
        seqs = check_seqs(seqs)
        return np.zeros(seqs.shape, bool), np.zeros(seqs.shape, np.int8)

    @property
    def loss_rate(self) -> float:
        return 0.0


class MarkovLoss(LossModel):
    """A chain over packets: decide() must see seq in increasing order (gaps are fast-forwarded).

    The state before packet n depends on the transition draws 0..n-1 only, so a fate is still a
    pure function of (seed, link, seq). decide() raises on a seq below the next expected one
    (the last decided seq may be asked again); decide_batch() accepts any seqs and recomputes
    the chain from seq 0 when asked for an earlier seq.
    """

    initial: int = 0

    def __init__(self, link: str):
        self.link = link
        self._pos, self._state = 0, self.initial
        self._last: tuple[int, LossDecision] | None = None

    @abstractmethod
    def _step(self, state: int, seq: int) -> tuple[bool, int, int]:
        """One packet: (lost, state code of the decision, next state)."""

    @abstractmethod
    def _run(self, state: int, start: int, count: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Packets start..start+count-1 from `state`: (lost, codes, state after the last)."""

    def decide(self, seq: int, t_send: float) -> LossDecision:
        seq = check_seq(seq)
        if self._last is not None and seq == self._last[0]:
            return self._last[1]
        if seq < self._pos:
            raise ValueError(
                f"{self.kind} on link {self.link!r}: decide() needs seq in increasing order "
                f"(next is {self._pos}, got {seq}); use decide_batch() to recompute earlier seqs"
            )
        while self._pos < seq:
            count = min(CHUNK, seq - self._pos)
            self._state = self._run(self._state, self._pos, count)[2]
            self._pos += count
        lost, code, self._state = self._step(self._state, seq)
        self._pos = seq + 1
        decision = LossDecision(bool(lost), self.labels[code])
        self._last = (seq, decision)
        return decision

    def decide_batch(self, seqs, t_send=None):
        seqs = check_seqs(seqs)
        lost = np.zeros(seqs.shape, bool)
        codes = np.zeros(seqs.shape, np.int8)
        if seqs.size == 0:
            return lost, codes
        if seqs.min() < self._pos:
            self._pos, self._state, self._last = 0, self.initial, None
        hi = int(seqs.max()) + 1
        while self._pos < hi:
            start, count = self._pos, min(CHUNK, hi - self._pos)
            chunk_lost, chunk_codes, self._state = self._run(self._state, start, count)
            self._pos += count
            inside = (seqs >= start) & (seqs < start + count)
            lost[inside] = chunk_lost[seqs[inside] - start]
            codes[inside] = chunk_codes[seqs[inside] - start]
            last = LossDecision(bool(chunk_lost[-1]), self.labels[chunk_codes[-1]])
            self._last = (start + count - 1, last)
        return lost, codes
