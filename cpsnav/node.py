"""The node protocol: pure logic with explicit time, inputs and a seeded generator.

A node never reads a clock, never imports zenoh, never touches global random state. The
runtime calls `step(t_ns, inbox, rng)` at the node's step times (`step_time`); `inbox` holds
every delivery that became available since the previous step, in a deterministic order;
the node returns what it emits at t_ns. The same node with the same inputs and seed gives
the same outputs on every bus.

A node class declares, once, in the class itself:
- `INPUTS` and `OUTPUTS`: port name -> message type (a cpsnav.messages type);
- `ZERO_INPUTS`: the inputs whose missing data it can replace by zero (a receiver policy
  `zero` / `hold_then_zero` on an edge into any other input is a config error);
- its rate: `RATE_HZ`, in Hz, or the dotted path of the scenario field that holds it
  (the sensor's is "sensor.rate_hz"); a graph node's `rate_hz` overrides it;
- optionally `MAX_STEPS_PER_BATCH`: over Zenoh in lockstep, publish after at most this many
  steps (None: after every run of steps allowed). The sensor sets 1, so guidance works on
  frame k while the sensor renders k + 1. Results never depend on it.
`spec_of(cls)` reads and checks the ports; the graph and the buses use that NodeSpec.
`check(ctx)` (a classmethod) may refuse a context the kind cannot run with, at load time.
"""

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np

from cpsnav.errors import ConfigError, ContractError
from cpsnav.messages import TYPES, Message

NS_PER_S = 1_000_000_000
_MESSAGE_TYPES = frozenset(TYPES.values())


def period_ns(rate_hz: float) -> int:
    """The nominal step period of a node running at `rate_hz`, in integer nanoseconds."""
    return round(NS_PER_S / rate_hz)


def step_time(rate_hz: float, k: int) -> int:
    """The time (ns) of step k at `rate_hz`: k / rate_hz rounded to the nearest ns (halves
    up), with the rate's exact binary value. Not k times a rounded period, which drifts:
    3 x 33 333 333 ns is 1 ns before the 10 Hz step at 100 ms, whereas clocks whose rates
    are multiples of each other should tick together."""
    p, q = float(rate_hz).as_integer_ratio()
    return (2 * k * NS_PER_S * q + p) // (2 * p)


def step_times(rate_hz: float, end_ns: int) -> list[int]:
    """Every step time <= end_ns at `rate_hz`, in order (a list of the caller's own)."""
    return list(_step_times(rate_hz, end_ns))


@functools.lru_cache(maxsize=64)
def _step_times(rate_hz: float, end_ns: int) -> tuple[int, ...]:
    """step_times, kept: every run of a sweep's process asks for the same few (about 4 ms
    a run for the Fig. 20 nodes' 7 400 steps)."""
    p, q = float(rate_hz).as_integer_ratio()
    n = (end_ns * p) // (NS_PER_S * q) + 2  # a step or two more than fit
    return tuple(t for t in (step_time(rate_hz, k) for k in range(n)) if t <= end_ns)


def next_step_time(rate_hz: float, t_ns: int) -> int:
    """The time of the first step after t_ns of a node at `rate_hz`."""
    k = max(0, int(t_ns * rate_hz / NS_PER_S))  # within a step or so of the answer
    while k > 0 and step_time(rate_hz, k - 1) > t_ns:
        k -= 1
    while step_time(rate_hz, k) <= t_ns:
        k += 1
    return step_time(rate_hz, k)


def final_progress(rate_hz: float, end_ns: int) -> int:
    """The time of the first step after end_ns: the progress of a node that has finished."""
    return next_step_time(rate_hz, end_ns)


def seconds(t_ns: int) -> float:
    return t_ns / NS_PER_S


def to_ns(t_s: float) -> int:
    """A message time (seconds) back to the integer nanoseconds it was made from."""
    return round(t_s * NS_PER_S)


class Delivery(NamedTuple):
    """A message arriving on one of a node's input ports (a named tuple: one is made per
    delivered message, three times faster than a frozen dataclass)."""

    port: str
    t_send_ns: int
    seq: int  # per-edge sequence number of the message
    msg: Message


@dataclass(frozen=True)
class Emit:
    """A message a node sends on one of its output ports at its step time. Neither the
    message nor its arrays may change after the step returns: the in-process bus hands the
    same object to every receiver and to the recorder, which hashes a depth frame's array
    without copying it."""

    port: str
    msg: Message


@dataclass(frozen=True)
class NodeSpec:
    """What a node class declares about its ports: their message types and the inputs
    whose missing data it can replace by zero."""

    inputs: dict[str, type]
    outputs: dict[str, type]
    zero_inputs: frozenset[str]


class Node(ABC):
    """Base of every node; subclasses declare INPUTS, OUTPUTS, ZERO_INPUTS and a rate."""

    INPUTS: ClassVar[dict[str, type]] = {}
    OUTPUTS: ClassVar[dict[str, type]] = {}
    ZERO_INPUTS: ClassVar[frozenset[str]] = frozenset()
    RATE_HZ: ClassVar[float | str | None] = None
    MAX_STEPS_PER_BATCH: ClassVar[int | None] = None

    def __init__(self, name: str, rate_hz: float):
        self.name = name
        self.rate_hz = rate_hz
        self.period_ns = period_ns(rate_hz)

    @classmethod  # noqa: B027 - an optional hook, not abstract
    def check(cls, ctx: Any) -> None:
        """Raise ConfigError if this kind cannot run in `ctx` (its NodeContext); called when
        the scenario is loaded, before anything starts. By default it always can."""

    @abstractmethod
    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        """Consume `inbox` (deliveries since the last step) and emit at time t_ns."""


def drop_counts(node: Node) -> dict[str, int]:
    """What node dropped itself: `dropped` (unusable deliveries) and `stale` (older than the
    message it held), 0 for a kind that counts neither (cpsnav.nodes.base)."""
    return {"dropped": int(getattr(node, "dropped", 0)), "stale": int(getattr(node, "stale", 0))}


def node_drops(counts: dict[str, dict[str, int]]) -> dict[str, dict[str, int]]:
    """The summary's `node_drops`: {node: drop_counts} of the nodes that dropped any."""
    return {n: c for n, c in sorted(counts.items()) if any(c.values())}


def _ports(cls: type, attr: str) -> dict[str, type]:
    ports = getattr(cls, attr, None)
    if not isinstance(ports, dict):
        raise ConfigError(f"{cls.__qualname__}.{attr} must be a dict port -> message type, "
                          f"got {ports!r}")
    for port, kind in ports.items():
        if not (isinstance(port, str) and port.isidentifier()):
            raise ConfigError(f"{cls.__qualname__}.{attr}: port names are identifiers, "
                              f"got {port!r}")
        if kind not in _MESSAGE_TYPES:
            names = sorted(t.__name__ for t in _MESSAGE_TYPES)
            raise ConfigError(f"{cls.__qualname__}.{attr}[{port!r}] must be a message type of "
                              f"cpsnav.messages ({', '.join(names)}), got {kind!r}")
    return dict(ports)


def spec_of(cls: type) -> NodeSpec:
    """The NodeSpec a node class declares; ConfigError if it is not a valid node class."""
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise ConfigError(f"{cls!r} is not a node class (a subclass of cpsnav.node.Node)")
    inputs, outputs = _ports(cls, "INPUTS"), _ports(cls, "OUTPUTS")
    zero = frozenset(cls.ZERO_INPUTS)
    if not zero <= set(inputs):
        raise ConfigError(f"{cls.__qualname__}.ZERO_INPUTS names no input: "
                          f"{sorted(zero - set(inputs))}")
    return NodeSpec(inputs, outputs, zero)


def declared_rate_hz(cls: type[Node], scenario: Any) -> float | None:
    """The rate a node class declares (RATE_HZ: Hz, or a field path into `scenario`, the
    ScenarioConfig); None if it declares none. ConfigError if the path names no field."""
    rate = cls.RATE_HZ
    if not isinstance(rate, str):
        return rate
    value = scenario
    for part in rate.split("."):
        if not hasattr(value, part):
            raise ConfigError(f"{cls.__qualname__}.RATE_HZ {rate!r} names no scenario field")
        value = getattr(value, part)
    return value


def check_emit(name: str, spec: NodeSpec, emit: object) -> Emit:
    """`emit` if it is an Emit on an output port of node `name` with that port's message
    type; ContractError naming the node otherwise."""
    if not isinstance(emit, Emit):
        raise ContractError(f"node {name} returned {emit!r}, not an Emit")
    expected = spec.outputs.get(emit.port)
    if expected is None:
        raise ContractError(f"node {name} emitted on {emit.port!r}, which is not one of its "
                            f"outputs {sorted(spec.outputs)}")
    if type(emit.msg) is not expected:
        raise ContractError(f"node {name}: output {emit.port} carries {expected.__name__}, "
                            f"got {type(emit.msg).__name__}")
    return emit
