"""sha256 digests of payloads, taken on a worker thread of lower priority (ours).

A node's bulk carries a depth frame that the recorder does not write as the digest of its
bytes, the one thing the content hash needs of it (cpsnav.runtime.outbox). hashlib releases
the GIL over a big buffer, so the digest is taken beside the node's own work, on a thread at
RECORDING_NICE: as in the recorder process, which took it before, recording yields to the
simulation. `submit(data)` returns a Future of the digest's 32 bytes; `close()` ends the
thread.
"""

import hashlib
import os
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor

RECORDING_NICE = 5  # the niceness increment of what records (the recorder process, digests)


def _lower_priority() -> None:
    """This thread at RECORDING_NICE more (Linux: the niceness is a thread's own)."""
    if sys.platform.startswith("linux"):
        tid = threading.get_native_id()
        try:
            os.setpriority(os.PRIO_PROCESS, tid,
                           os.getpriority(os.PRIO_PROCESS, tid) + RECORDING_NICE)
        except OSError:  # not allowed here: the digests are the same, only sooner
            pass


def _sha256(data: bytes) -> bytes:
    return hashlib.sha256(data).digest()


class Digests:
    """The worker thread, started at the first `submit`."""

    def __init__(self) -> None:
        self._pool: ThreadPoolExecutor | None = None

    def submit(self, data: bytes) -> Future:
        """The digest of `data` (bytes nobody modifies), to come."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, "digests", initializer=_lower_priority)
        return self._pool.submit(_sha256, data)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
