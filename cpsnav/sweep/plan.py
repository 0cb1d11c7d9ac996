"""The plan of a sweep: its dims, cells and runs, each run with its scenario and its key.

Dims: each grid axis is one; the zip axes together are one more (labelled by the first).
Cells: the Cartesian product of the dims, row-major (the last dim moves fastest). A run is a
cell and a seed; its scenario is the sweep's scenario with `set`, then the cell's values,
then run.seed and run.transport applied, validated with its graph before anything runs.
Its key is the hash of that scenario without the transport (a run gives the same content
over Zenoh and in-process) and without recording.mode (what is written, not what is run),
and of the cpsnav version: the same key, the same result.
"""

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cpsnav.config import ScenarioConfig
from cpsnav.errors import ConfigError
from cpsnav.loss_holds import CHECKS
from cpsnav.nodes import resolve_graph
from cpsnav.overrides import load_config, parse_assignment
from cpsnav.record.summary_paths import check_path, template
from cpsnav.sweep.spec import SweepConfig, axis_values, load_sweep
from cpsnav.versions import version

BASE_METRICS = ("collided", "min_clearance_m", "monitor.loss_hold_count",
                *(f"monitor.failed.{c}" for c in CHECKS),
                *(f"monitor.shortest_first_fail_s.{c}" for c in CHECKS),
                "tracking.rms_xe", "tracking.rms_ye", "tracking.rms_te")


@dataclass(frozen=True)
class Dim:
    """One dimension of the sweep: its axes (paths) and, per position, one value per axis."""

    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]

    @property
    def label(self) -> str:
        return self.paths[0]


@dataclass(frozen=True)
class Run:
    key: str
    cell: int
    seed: int
    config: ScenarioConfig


@dataclass(frozen=True)
class Plan:
    name: str
    dims: list[Dim]
    cells: list[tuple[tuple[str, Any], ...]]  # per cell, its (path, value) assignments
    seeds: list[int]
    metrics: list[str]
    runs: list[Run]

    def cell_values(self, cell: int) -> dict[str, Any]:
        """The cell's value of each dim, by dim label."""
        values = dict(self.cells[cell])
        return {d.label: values[d.label] for d in self.dims}

    def describe(self) -> dict[str, Any]:
        """sweep.json: the name, dims (label and values), metrics and seeds."""
        return {"name": self.name, "dims": [{"label": d.label, "paths": list(d.paths),
                                             "values": [v[0] for v in d.values]}
                                            for d in self.dims],
                "metrics": self.metrics, "seeds": self.seeds,
                "cells": len(self.cells), "runs": len(self.runs)}


def _dims(sweep: SweepConfig) -> list[Dim]:
    dims = [Dim((path,), tuple((v,) for v in axis_values(a))) for path, a in sweep.grid.items()]
    if sweep.zip:
        columns = [axis_values(a) for a in sweep.zip.values()]
        dims.append(Dim(tuple(sweep.zip), tuple(zip(*columns, strict=True))))
    return dims


def _cells(dims: list[Dim]) -> list[tuple[tuple[str, Any], ...]]:
    return [tuple(pair for dim, row in zip(dims, rows, strict=True)
                  for pair in zip(dim.paths, row, strict=True))
            for rows in itertools.product(*(d.values for d in dims))]


def run_key(config: ScenarioConfig) -> str:
    """The hash of the scenario (its transport, recording mode and deployment, which change
    no result, left out) and the cpsnav version."""
    data = config.model_dump(mode="json", by_alias=True)
    data["run"].pop("transport")
    data["recording"].pop("mode")
    data.pop("deployment")
    text = json.dumps({"config": data, "cpsnav": version("cpsnav")}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _default_metrics(configs: list[ScenarioConfig]) -> list[str]:
    """BASE_METRICS and each lossy link's realized loss rate and longest burst."""
    lossy = sorted({e.label for c in configs for e in c.graph.edges
                    if e.channel is not None and e.channel.loss})
    return [*BASE_METRICS, *(f"links[{name}].{field}" for name in lossy
                             for field in ("loss_rate", "max_burst"))]


def plan_sweep(path: str | Path, transport: str = "inproc") -> Plan:
    """The plan of the sweep file at `path`; ConfigError naming the file, and the cell and
    the field path, for anything that would not run."""
    sweep, scenario = load_sweep(path)
    fixed = [parse_assignment(s) for s in sweep.set]
    dims = _dims(sweep)
    cells = _cells(dims)
    configs = []
    for i, cell in enumerate(cells):
        where = f"{path}: cell {i} ({', '.join(f'{k}={v!r}' for k, v in cell)})"
        try:
            config = load_config(scenario, [*fixed, *cell, ("run.transport", transport)])
            resolve_graph(config, str(scenario))
        except ConfigError as e:
            raise ConfigError(f"{where}:\n{e}") from e
        configs.append(config)
    metrics = sweep.metrics or _default_metrics(configs)
    shape = template(configs[0])
    for metric in metrics:
        try:
            check_path(metric, shape)
        except ConfigError as e:
            raise ConfigError(f"{path}: metrics: {e}") from e
    seeds = sweep.seed_list()
    runs = []
    for i, config in enumerate(configs):
        for seed in seeds:
            data = config.model_dump(by_alias=True)
            data["run"]["seed"] = seed
            seeded = ScenarioConfig.model_validate(data)
            runs.append(Run(run_key(seeded), i, seed, seeded))
    return Plan(sweep.name or Path(path).stem, dims, cells, seeds, metrics, runs)
