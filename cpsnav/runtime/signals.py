"""The launcher's signal handling: SIGINT and SIGTERM raise Interrupted during a run; during
shutdown and the final write they are held (ignored), then the previous handlers return."""

import signal
import threading

from cpsnav.errors import Interrupted

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _raise_interrupted(signum, _frame) -> None:
    raise Interrupted(f"interrupted ({signal.Signals(signum).name})")


def install() -> dict | None:
    """SIGINT and SIGTERM raise Interrupted from now on; the previous handlers (None off the
    main thread, where signals cannot be handled)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return {sig: signal.signal(sig, _raise_interrupted) for sig in _SIGNALS}


def hold() -> None:
    """Ignore SIGINT and SIGTERM from now on (shutdown and the final write must complete)."""
    if threading.current_thread() is threading.main_thread():
        for sig in _SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def restore(previous: dict | None) -> None:
    if previous is None:
        return
    for sig, handler in previous.items():
        signal.signal(sig, handler)
