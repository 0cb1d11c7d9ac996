"""The scenario's `faults:` list: faults as data, at simulated times (ours; cpsnav.faults
gives them their meaning on every bus).

Node faults name a node of the graph; edge faults name an edge by its link name (`name`, or
"<from>-><to>"), as `--set` does. Every fault acts during [at_s, at_s + for_s) of simulated
time (a crash until restart_s, or to the end of the run without one). An edge fault with
`p` < 1 picks the messages it hits with the run's generator of that fault, in send order.
Whether the named node or edge exists, and whether the fault lies within the run, is checked
with the whole scenario (cpsnav.config.ScenarioConfig).
"""

from typing import Annotated, Literal

from pydantic import Field, model_validator

from cpsnav.configbase import Strict

Seconds = Annotated[float, Field(ge=0)]
Duration = Annotated[float, Field(gt=0)]
Probability = Annotated[float, Field(gt=0, le=1)]


class CrashFault(Strict):
    """The node's process dies at at_s: its state is lost, it runs no step and emits nothing
    until restart_s, when it starts again from its initial state (never, without one). What
    was sent to it meanwhile is lost."""

    kind: Literal["crash"]
    node: str
    at_s: Seconds
    restart_s: Seconds | None = None

    @model_validator(mode="after")
    def _restart_after_crash(self) -> "CrashFault":
        if self.restart_s is not None and self.restart_s <= self.at_s:
            raise ValueError(f"restart_s ({self.restart_s}) must come after at_s ({self.at_s})")
        return self

    @property
    def until_s(self) -> float | None:
        return self.restart_s


class _Window(Strict):
    at_s: Seconds
    for_s: Duration

    @property
    def until_s(self) -> float:
        return self.at_s + self.for_s


class StallFault(_Window):
    """The node freezes for for_s: it runs no step and emits nothing, but keeps its state and
    what was sent to it, which its first step after the stall consumes."""

    kind: Literal["stall"]
    node: str


class _EdgeFault(_Window):
    edge: str


class PartitionFault(_EdgeFault):
    """Every message sent on the edge in the window is lost (fate dropped, state partition)."""

    kind: Literal["partition"]


class DuplicateFault(_EdgeFault):
    """A delivered message sent in the window arrives twice, the copy gap_s after it (a
    second fate record of the same seq, state duplicate)."""

    kind: Literal["duplicate"]
    p: Probability = 1.0
    gap_s: Seconds = 0.0


class ReorderFault(_EdgeFault):
    """A delivered message sent in the window arrives delay_s later than the channel said,
    behind the messages sent after it (state reorder)."""

    kind: Literal["reorder"]
    p: Probability = 1.0
    delay_s: Duration


class CorruptFault(_EdgeFault):
    """A delivered message sent in the window arrives with `bits` bits flipped within 32
    consecutive bits of its bytes (state corrupt); the receiver's CRC-32 check rejects it
    (a burst of up to 32 bits is always detected) and counts it."""

    kind: Literal["corrupt"]
    p: Probability = 1.0
    bits: Annotated[int, Field(ge=1, le=32)] = 1


NODE_FAULTS = ("crash", "stall")
FaultConfig = Annotated[
    CrashFault | StallFault | PartitionFault | DuplicateFault | ReorderFault | CorruptFault,
    Field(discriminator="kind"),
]
