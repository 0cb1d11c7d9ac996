"""The sweep file: which scenario, which overrides, which axes, which seeds, which metrics.

    scenario: ../paper/fig20_burst_loss.yaml      # relative to the sweep file
    set: ["run.duration_s=20"]                    # fixed overrides, the --set syntax
    grid:                                         # the Cartesian product of these axes
      controller.kind: [switching_smc, kanayama]
      graph.edges[controller.cmd->plant.cmd].channel.loss[0].length_s:
        {start: 0, stop: 3, num: 7}               # a range: lin (default) or log
    zip: {}                                       # axes that move together (equal lengths)
    seeds: 20                                     # a count (seed, seed + 1, ...) or a list
    seed: 1
    metrics: null                                 # summary paths; null: the defaults

Every cell gets the same seeds (common random numbers). Consecutive seeds are independent:
every stream of a run is derived from its seed through a SeedSequence (cpsnav.seeding).
`load_sweep` validates the file (extra keys are errors); the plan (cpsnav.sweep.plan) then
validates every cell's scenario before anything runs.
"""

import os
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from cpsnav.configbase import Strict, read_mapping, validate
from cpsnav.overrides import parse_assignment, parse_key


class Range(Strict):
    """`num` values from `start` to `stop` (both included), evenly spaced or log-spaced."""

    start: float = Field(allow_inf_nan=False)
    stop: float = Field(allow_inf_nan=False)
    num: Annotated[int, Field(ge=1, le=10_000)]
    scale: Literal["lin", "log"] = "lin"

    @model_validator(mode="after")
    def _log_positive(self) -> "Range":
        if self.scale == "log" and not (self.start > 0 and self.stop > 0):
            raise ValueError("a log range needs start > 0 and stop > 0")
        return self

    def values(self) -> list[float]:
        space = np.geomspace if self.scale == "log" else np.linspace
        return [float(v) for v in space(self.start, self.stop, self.num)]


AxisValues = Annotated[list[Any], Field(min_length=1)] | Range


def axis_values(axis: AxisValues) -> list[Any]:
    """The values of an axis: its list, or its range expanded."""
    return axis.values() if isinstance(axis, Range) else list(axis)


class SweepConfig(Strict):
    """A loss sweep: a scenario, fixed overrides, grid and zip axes, seeds and metrics."""

    name: str | None = None  # default: the sweep file's stem
    scenario: str
    set: list[str] = []
    grid: dict[str, AxisValues] = {}
    zip: dict[str, AxisValues] = {}
    seeds: Annotated[int, Field(ge=1, le=100_000)] | Annotated[
        list[Annotated[int, Field(ge=0)]], Field(min_length=1)] = 1
    seed: Annotated[int, Field(ge=0)] = 0
    metrics: Annotated[list[str], Field(min_length=1)] | None = None

    @field_validator("set")
    @classmethod
    def _assignments(cls, v: list[str]) -> list[str]:
        for text in v:
            parse_key(parse_assignment(text)[0])
        return v

    @field_validator("grid", "zip")
    @classmethod
    def _axis_keys(cls, v: dict[str, AxisValues]) -> dict[str, AxisValues]:
        for key in v:
            parse_key(key)
        return v

    @field_validator("zip")
    @classmethod
    def _zip_lengths(cls, v: dict[str, AxisValues]) -> dict[str, AxisValues]:
        lengths = {k: len(axis_values(a)) for k, a in v.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"zip axes must have equal lengths, got {lengths}")
        return v

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, v: int | list[int]) -> int | list[int]:
        if isinstance(v, list) and len(set(v)) != len(v):
            raise ValueError(f"seeds repeat: {v}")
        return v

    @model_validator(mode="after")
    def _axes(self) -> "SweepConfig":
        both = sorted(set(self.grid) & set(self.zip))
        if both:
            raise ValueError(f"an axis is in grid and zip: {both}")
        fixed = {parse_assignment(s)[0] for s in self.set} & (set(self.grid) | set(self.zip))
        if fixed:
            raise ValueError(f"an axis is also fixed by set: {sorted(fixed)}")
        return self

    def seed_list(self) -> list[int]:
        """The seeds every cell runs: the list, or `seed` and the next seeds - 1."""
        if isinstance(self.seeds, list):
            return list(self.seeds)
        return [self.seed + i for i in range(self.seeds)]


def load_sweep(path: str | os.PathLike) -> tuple[SweepConfig, Path]:
    """The validated sweep file and its scenario's path (resolved against the file's folder);
    ConfigError naming the file, the field path and the value."""
    sweep = validate(SweepConfig, str(path), read_mapping(path))
    scenario = Path(sweep.scenario)
    if not scenario.is_absolute():
        scenario = Path(path).parent / scenario
    return sweep, scenario
