"""What every pure node shares: its context, validated inputs, the newest message,
increasing step times.

A node class is built as `cls(ctx)` from a NodeContext: its name and rate in the graph, the
scenario, its validated params and the receiver policy of each of its inputs. A delivery is
used only if it arrives on one of the node's input ports with that port's message type (the
class's INPUTS) and well-formed fields (finite numbers, real booleans, a
2-D uint16 depth image); anything else is ignored and counted in `dropped`, never raised.
"Newest" is the largest message time `t` (the later delivery on ties); a message older than
the one a node already holds (possible on a reordering channel) is ignored and counted in
`stale`.
"""

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from channel.specs import ReceiverSpec
from cpsnav.config import ScenarioConfig
from cpsnav.messages import LossHold, Message, MonitorSample, Truth
from cpsnav.node import Delivery, Node

_INFINITE_OK = {(Truth, "clearance")}  # +-inf: no obstacle in the world
_NAN_OK = (MonitorSample, LossHold)  # nan: a value that does not apply


@dataclass(frozen=True)
class NodeContext:
    """What a node is built from: its name and rate in the graph, the scenario, its params
    (the kind's `Params` model validated, or the mapping as given), the receiver policy of
    each of its inputs and the rate of the node feeding each connected input."""

    name: str
    rate_hz: float
    scenario: ScenarioConfig
    params: Any
    receivers: dict[str, ReceiverSpec]
    input_rates: dict[str, float]


def _number_ok(value: object, allow_inf: bool) -> bool:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        return False
    return math.isfinite(value) or (allow_inf and not math.isnan(value))


def _depth_ok(value: object) -> bool:
    return isinstance(value, np.ndarray) and value.ndim == 2 and value.dtype == np.uint16


def _bool_ok(value: object) -> bool:
    return isinstance(value, bool | np.bool_)


def _finite_ok(value: object) -> bool:
    if type(value) is float:  # the common case, decided as _number_ok decides it
        return math.isfinite(value)
    return _number_ok(value, False)


def _infinite_ok(value: object) -> bool:
    return _number_ok(value, True)


def _float_ok(value: object) -> bool:
    return isinstance(value, float | np.floating) or _number_ok(value, True)  # nan too


@functools.cache
def _checks(cls: type) -> tuple[tuple[str, Callable[[object], bool]], ...]:
    """(field name, its check) for every field of message type `cls`, made once per type."""
    out = []
    for f in fields(cls):
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        if kind == "ndarray":
            check = _depth_ok
        elif kind == "bool":
            check = _bool_ok
        elif cls in _NAN_OK and kind == "float":
            check = _float_ok
        else:
            check = _infinite_ok if (cls, f.name) in _INFINITE_OK else _finite_ok
        out.append((f.name, check))
    return tuple(out)


def well_formed(msg: object, expected: type) -> bool:
    """True when `msg` is an `expected` message whose every field has a usable value."""
    if type(msg) is not expected:
        return False
    for name, check in _checks(expected):
        if not check(getattr(msg, name)):
            return False
    return True


class PureNode(Node):
    """A Node with input validation (`dropped`), staleness (`stale`) and a step-time guard.

    Subclasses take `ctx` (call `super().__init__(ctx)`); a kind with parameters declares
    them as a pydantic model `Params` and finds them validated in `ctx.params`."""

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx.name, ctx.rate_hz)
        self.dropped = 0
        self.stale = 0
        self._t_step: int | None = None

    def advance(self, t_ns: int) -> int | None:
        """Record step time `t_ns`; return the previous one (None at the first step)."""
        previous = self._t_step
        if previous is not None and t_ns <= previous:
            raise ValueError(f"{self.name}: step times must increase ({t_ns} after {previous})")
        self._t_step = t_ns
        return previous

    def read(self, inbox: list[Delivery]) -> dict[str, list[Message]]:
        """The well-formed messages of `inbox` per input port, in inbox order."""
        by_port: dict[str, list[Message]] = {port: [] for port in self.INPUTS}
        for item in inbox:
            port = getattr(item, "port", None)
            msg = getattr(item, "msg", None)
            if (
                isinstance(item, Delivery)
                and port in by_port
                and well_formed(msg, self.INPUTS[port])
            ):
                by_port[port].append(msg)
            else:
                self.dropped += 1
        return by_port

    def newest(
        self, msgs: list[Message], held: Message | None, strict: bool = False
    ) -> Message | None:
        """The newest of `msgs` if it is not older than `held` (`strict`: if it is newer);
        None if none qualifies."""
        best = None
        for msg in msgs:
            if held is not None and (msg.t <= held.t if strict else msg.t < held.t):
                self.stale += 1
            elif best is None or msg.t >= best.t:
                best = msg
        return best
