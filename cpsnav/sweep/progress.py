"""The sweep's progress on stderr: runs done of all, failed, runs per minute, ETA.

Redrawn in place on a terminal; elsewhere (a log, CI) one plain line at most every
LOG_EVERY_S and a last one at the end. The rate counts the runs of this invocation only
(a resume's skipped runs took no time).
"""

import sys
import time

LOG_EVERY_S = 5.0


def _clock(seconds: float) -> str:
    seconds = round(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class Progress:
    def __init__(self, total: int, already: int, enabled: bool = True, stream=None):
        self.total, self.already, self.enabled = total, already, enabled
        self.stream = stream or sys.stderr
        self._tty = bool(getattr(stream, "isatty", lambda: False)())
        self._start = time.monotonic()
        self._last = 0.0
        self.text = ""
        self.update(already, 0)

    def update(self, done: int, failed: int) -> None:
        now = time.monotonic()
        new = done - self.already
        minutes = (now - self._start) / 60
        rate = new / minutes if minutes > 0 and new else 0.0
        eta = _clock((self.total - done) / rate * 60) if rate else "?"
        self.text = (f"sweep: {done}/{self.total} runs, {failed} failed, "
                     f"{rate:.1f} runs/min, ETA {eta}")
        if self.enabled and (self._tty or now - self._last >= LOG_EVERY_S or done == self.total):
            end = "" if self._tty else "\n"
            print(("\r\033[K" if self._tty else "") + self.text, end=end, file=self.stream,
                  flush=True)
            self._last = now

    def close(self) -> None:
        if self.enabled and self._tty:
            print(file=self.stream, flush=True)
