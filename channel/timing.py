"""Multi-rate timing: the sender's down-sampler and the receiver's policy for missing data.

RateLimiter. State: messages seen, time of the last one let through. Input: t_send (s,
non-decreasing). Output: pass or skip. Parameters, by `kind`:
- none: every message passes.
- every_n: messages 0, n, 2n, ... of the link pass.
- max_hz: a message passes when at least 1/hz seconds (less 1 ns, for rounding of periodic
  send times) have elapsed since the last one that passed, measured on send time.

ReceiverPolicy. State: none (pure). Inputs: time t (ns), last delivered value and its time.
Output: the value the receiver uses. Parameters: a ReceiverSpec (`kind`, `timeout_s`):
- hold: the last delivered value, however old.
- zero (the last value while it is fresh, typically one receiver period) and
  hold_then_zero (e.g. the P3-DX driver's 0.6 s watchdog): the last value until
  t_last + timeout_s, the zero value from then on (`zero_from`). Both kinds behave alike;
  the names say what the timeout is for.
Before anything was delivered every policy gives the zero value. This is the one home of
hold-then-zero: the plant's watchdog and the controller's desired speeds both use it.
"""

from typing import Any

from channel.specs import EveryN, MaxHz, RateSpec, ReceiverSpec
from cpsnav.node import NS_PER_S

_TIME_SLACK_S = 1e-9


class RateLimiter:
    """Decides, message by message, whether the down-sampler lets a message through."""

    def __init__(self, spec: RateSpec):
        self.spec = spec
        self._count = 0
        self._t_last: float | None = None

    def accept(self, t_send: float) -> bool:
        seq, self._count = self._count, self._count + 1
        if isinstance(self.spec, EveryN):
            return seq % self.spec.n == 0
        if isinstance(self.spec, MaxHz):
            if (
                self._t_last is not None
                and t_send - self._t_last < 1 / self.spec.hz - _TIME_SLACK_S
            ):
                return False
            self._t_last = t_send
        return True


class ReceiverPolicy:
    """What a receiver uses when data is missing: `value(t_ns, last, t_last_ns)`."""

    def __init__(self, spec: ReceiverSpec, zero: Any = 0.0):
        self.spec = spec
        self.zero = zero
        self._timeout_ns = None if spec.kind == "hold" else round(spec.timeout_s * NS_PER_S)

    def zero_from(self, t_last_ns: int) -> int | None:
        """The time (ns) from which the zero value replaces a value delivered at
        `t_last_ns`; None for `hold`."""
        return None if self._timeout_ns is None else t_last_ns + self._timeout_ns

    def value(self, t_ns: int, last: Any, t_last_ns: int | None) -> Any:
        if last is None or t_last_ns is None:
            return self.zero
        off = self.zero_from(t_last_ns)
        return last if off is None or t_ns < off else self.zero
