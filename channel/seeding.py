"""Deterministic random streams for links, keyed by name, indexed by sequence number.

One run seed feeds one `numpy.random.SeedSequence` family. A stream is named by a key (a link
or a radio) and a purpose ("transitions", "losses", "delays", ...). Its n-th draw is a pure
function of (seed, key, purpose, n): draws come in blocks of `BLOCK`, and block b has its own
`SeedSequence(seed, spawn_key=(key hash, purpose, b))`. So fates never depend on arrival order
or on which other links exist, and any process can recompute any draw.
"""

import numpy as np

from cpsnav.seeding import stable_hash

BLOCK = 4096
PURPOSES = {"transitions": 1, "losses": 2, "delays": 3, "sojourns": 5, "onsets": 6}


def seed_sequence(seed: int, key: str, purpose: str, block: int = 0) -> np.random.SeedSequence:
    """The SeedSequence of one block of one stream."""
    if purpose not in PURPOSES:
        raise ValueError(f"unknown stream purpose {purpose!r}; expected one of {sorted(PURPOSES)}")
    if seed < 0 or block < 0:
        raise ValueError("seed and block must be non-negative")
    return np.random.SeedSequence(seed, spawn_key=(*stable_hash(key), PURPOSES[purpose], block))


class DrawStream:
    """Uniform draws in [0, 1) indexed by sequence number: `at(n)` is the same in every process."""

    def __init__(self, seed: int, key: str, purpose: str):
        seed_sequence(seed, key, purpose)  # validates the arguments early
        self.seed, self.key, self.purpose = seed, key, purpose
        self._cache: dict[int, np.ndarray] = {}

    def _block(self, b: int) -> np.ndarray:
        block = self._cache.get(b)
        if block is None:
            seq = seed_sequence(self.seed, self.key, self.purpose, b)
            gen = np.random.Generator(np.random.PCG64(seq))
            block = gen.random(BLOCK)
            if len(self._cache) >= 4:
                self._cache.pop(next(iter(self._cache)))
            self._cache[b] = block
        return block

    def at(self, seq: int) -> float:
        """The draw for sequence number `seq` (>= 0)."""
        if seq < 0:
            raise ValueError(f"sequence number must be >= 0, got {seq}")
        return float(self._block(seq // BLOCK)[seq % BLOCK])

    def many(self, seqs: np.ndarray) -> np.ndarray:
        """The draws for an array of sequence numbers (any order, repeats allowed)."""
        seqs = np.asarray(seqs, dtype=np.int64)
        if seqs.size and seqs.min() < 0:
            raise ValueError("sequence numbers must be >= 0")
        out = np.empty(seqs.shape, dtype=np.float64)
        blocks = seqs // BLOCK
        for b in np.unique(blocks):
            mask = blocks == b
            out[mask] = self._block(int(b))[seqs[mask] % BLOCK]
        return out

    def range(self, start: int, count: int) -> np.ndarray:
        """The draws for sequence numbers start, start+1, ..., start+count-1 (fast path)."""
        if start < 0 or count < 0:
            raise ValueError("start and count must be >= 0")
        out = np.empty(count, dtype=np.float64)
        pos = 0
        while pos < count:
            seq = start + pos
            b, off = divmod(seq, BLOCK)
            take = min(BLOCK - off, count - pos)
            out[pos : pos + take] = self._block(b)[off : off + take]
            pos += take
        return out
