"""The launcher's signal handling: SIGINT and SIGTERM raise Interrupted during a run; during
shutdown and the final write they are held (ignored), then the previous handlers return."""

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from cpsnav.errors import Interrupted

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _raise_interrupted(signum, _frame) -> None:
    raise Interrupted(f"interrupted ({signal.Signals(signum).name})")


@contextmanager
def handled() -> Iterator[None]:
    """SIGINT and SIGTERM raise Interrupted inside the block (on the main thread: signals
    cannot be handled off it); the previous handlers come back after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _raise_interrupted) for sig in _SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def hold() -> None:
    """Ignore SIGINT and SIGTERM from now on (shutdown and the final write must complete)."""
    if threading.current_thread() is threading.main_thread():
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
