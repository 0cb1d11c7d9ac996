"""sha256 digests of payloads, taken on a worker thread of lower priority (ours).

A node's bulk carries a depth frame that the recorder does not write as the digest of its
bytes, the one thing the content hash needs of it (cpsnav.runtime.outbox). hashlib releases
the GIL over a big buffer, so the digest is taken beside the node's own work, on a thread at
RECORDING_NICE: as in the recorder process, which took it before, recording yields to the
simulation. The node never waits for a digest while it runs (a bulk goes out without the
steps whose digests are still to come); only at its end, `finish()` waits for all of them.
"""

import hashlib
import os
import queue
import sys
import threading

RECORDING_NICE = 5  # the niceness increment of what records (the recorder process, digests)


class Digest:
    """The digest of `data` to come: `value` (32 bytes) is None until it is taken."""

    __slots__ = ("data", "value")

    def __init__(self, data: bytes):
        self.data: bytes | None = data
        self.value: bytes | None = None


def _lower_priority() -> None:
    """This thread at RECORDING_NICE more (Linux: the niceness is a thread's own)."""
    if sys.platform.startswith("linux"):
        tid = threading.get_native_id()
        try:
            os.setpriority(os.PRIO_PROCESS, tid,
                           os.getpriority(os.PRIO_PROCESS, tid) + RECORDING_NICE)
        except OSError:  # not allowed here: the digests are the same, only sooner
            pass


class Digests:
    """The worker thread, started at the first `submit` after a `finish`."""

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[Digest | None] = queue.SimpleQueue()
        self._worker: threading.Thread | None = None

    def submit(self, data: bytes) -> Digest:
        """The digest of `data` (bytes nobody modifies), to come."""
        if self._worker is None:
            self._worker = threading.Thread(target=self._work, name="digests", daemon=True)
            self._worker.start()
        digest = Digest(data)
        self._queue.put(digest)
        return digest

    def finish(self) -> None:
        """Wait until every digest submitted is taken; end the thread."""
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join()
            self._worker = None

    def _work(self) -> None:
        _lower_priority()
        while (digest := self._queue.get()) is not None:
            digest.value = hashlib.sha256(digest.data).digest()
            digest.data = None
