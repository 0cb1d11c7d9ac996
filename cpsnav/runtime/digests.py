"""sha256 digests of payloads, taken piecewise in a node's idle time (ours).

A node's bulk carries a depth frame that the recorder does not write as the digest of its
bytes, the one thing the content hash needs of it (cpsnav.runtime.outbox). The agent takes
the digests on its own thread while it waits for its upstream nodes (`step`: CHUNK bytes at
a time, so an arriving batch waits for at most one chunk, ~50 us): no thread of its own to
wake, none to compete with the nodes downstream for the other core just when a frame has
gone out to them. `finish()` takes the rest at once (at the node's end).
"""

import hashlib
from collections import deque

CHUNK = 1 << 16  # bytes hashed per `step`


class Digest:
    """The digest of `data` to come: `value` (32 bytes) is None until it is taken."""

    __slots__ = ("_data", "_hash", "_at", "value")

    def __init__(self, data: bytes):
        self._data = memoryview(data)
        self._hash = hashlib.sha256()
        self._at = 0
        self.value: bytes | None = None

    def _advance(self, n: int) -> bool:
        """Hash up to n more bytes; True once the digest is taken."""
        self._hash.update(self._data[self._at:self._at + n])
        self._at += n
        if self._at >= len(self._data):
            self.value, self._data, self._hash = self._hash.digest(), None, None
            return True
        return False


class Digests:
    """The digests to come, in the order submitted."""

    def __init__(self) -> None:
        self._queue: deque[Digest] = deque()

    def __bool__(self) -> bool:
        """True while a digest is still to come."""
        return bool(self._queue)

    def submit(self, data: bytes) -> Digest:
        """The digest of `data` (bytes nobody modifies), to come."""
        digest = Digest(data)
        self._queue.append(digest)
        return digest

    def step(self) -> bool:
        """Hash the next CHUNK bytes; True if that completed a digest."""
        if not self._queue:
            return False
        if self._queue[0]._advance(CHUNK):
            self._queue.popleft()
            return True
        return False

    def finish(self) -> None:
        """Take every digest still to come."""
        while self._queue:
            self._queue.popleft()._advance(1 << 62)
