"""The mock bus: replay scripted inputs into one node, collect its emits; the node checker.

A script is a list of (t_ns, [Delivery]) in increasing time: the node steps at each t_ns with
that inbox and one Generator for the whole run, `named_rng(seed, node.name)` (the stream a
node gets from the run seed). Every emit is checked against the node's contract: an output
port its class declares, carrying that port's message type, encodable by cpsnav.messages.
"""

from collections.abc import Callable, Iterable

from cpsnav.errors import ContractError
from cpsnav.messages import Message, encode
from cpsnav.node import NS_PER_S, Delivery, Emit, Node, check_emit, spec_of, step_times
from cpsnav.seeding import named_rng

Script = Iterable[tuple[int, list[Delivery]]]
Emitted = list[tuple[int, Emit]]


def delivery(port: str, msg: Message, seq: int = 0) -> Delivery:
    """A Delivery of `msg` on `port`, sent at the message's own time."""
    return Delivery(port, round(msg.t * NS_PER_S), seq, msg)


def steps(
    node: Node, end_ns: int, inputs: dict[int, list[Delivery]] | None = None
) -> list[tuple[int, list[Delivery]]]:
    """A script of every step time of the node <= end_ns, with `inputs` at given times."""
    inputs = inputs or {}
    times = step_times(node.rate_hz, end_ns)
    unknown = set(inputs) - set(times)
    if unknown:
        raise ContractError(f"inputs at {sorted(unknown)} ns are not step times of {node.name}")
    return [(t, list(inputs.get(t, []))) for t in times]


class MockBus:
    """Drives one node through a script; `emits` holds (t_ns, Emit) in step order."""

    def __init__(self, node: Node, seed: int = 0):
        self.node = node
        self.spec = spec_of(type(node))
        self.rng = named_rng(seed, node.name)
        self.emits: Emitted = []
        self._t: int | None = None

    def step(self, t_ns: int, inbox: list[Delivery]) -> list[Emit]:
        """One step of the node at t_ns with `inbox`; its emits, checked."""
        if self._t is not None and t_ns <= self._t:
            raise ContractError(f"script times must increase ({t_ns} after {self._t})")
        self._t = t_ns
        out = self.node.step(t_ns, list(inbox), self.rng)
        for emit in out:
            self._check(emit)
            self.emits.append((t_ns, emit))
        return out

    def run(self, script: Script) -> Emitted:
        """Replay `script`; return every (t_ns, Emit) so far."""
        for t_ns, inbox in script:
            self.step(t_ns, inbox)
        return self.emits

    def messages(self, port: str) -> list[Message]:
        """The messages emitted on `port`, in order."""
        return [e.msg for _, e in self.emits if e.port == port]

    def _check(self, emit: Emit) -> None:
        encode(check_emit(self.node.name, self.spec, emit).msg)


def check_determinism(
    make: Callable[[], Node], script: Script, seed: int = 0
) -> Emitted:
    """Run two fresh nodes from `make` on `script` with `seed`; raise ContractError unless
    their emits are identical (same steps, ports and encoded bytes). Return the emits."""
    script = list(script)
    runs = [MockBus(make(), seed).run(script) for _ in range(2)]
    first, second = ([(t, e.port, encode(e.msg)) for t, e in run] for run in runs)
    if len(first) != len(second):
        raise ContractError(f"emit counts differ: {len(first)} and {len(second)}")
    for a, b in zip(first, second, strict=True):
        if a != b:
            raise ContractError(f"emits differ at t = {a[0]} ns, port {a[1]} / {b[1]}")
    return runs[0]
