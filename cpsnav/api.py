"""The Python API: load a scenario, run it, get its summary. The CLI uses these functions.

    import cpsnav
    config = cpsnav.load_scenario("configs/paper/fig20_burst_loss.yaml",
                                  sets=["graph.edges[controller.cmd->plant.cmd].channel.loss="
                                        "[{kind: bernoulli, p: 0.2}]"])
    summary = cpsnav.run(config, transport="inproc", seed=3)
    print(summary.collided, summary.min_clearance_m, summary.links)
"""

import os
from pathlib import Path
from typing import Any, Literal

from cpsnav.config import ScenarioConfig, validate_scenario
from cpsnav.hosts import Hosts
from cpsnav.nodes import resolve_graph
from cpsnav.overrides import load_config, parse_assignment
from cpsnav.record.run_summary import Summary

RUNS_DIR = Path("out/runs")


def load_scenario(path: str | os.PathLike, sets: list[str] = (),
                  run: dict[str, Any] | None = None) -> ScenarioConfig:
    """Read a scenario file, apply `sets` ("key=value", as `--set`; edges by index or name)
    and then the `run` fields given (e.g. {"seed": 3}), validate it and its graph (every node
    kind, port and message type). ConfigError naming the file, field path and value."""
    assignments = [parse_assignment(s) for s in sets]
    assignments += [(f"run.{k}", v) for k, v in (run or {}).items() if v is not None]
    config = load_config(path, assignments)
    resolve_graph(config, str(path))
    return config


def default_out(config: ScenarioConfig) -> Path:
    """Where a run goes when no folder is given: out/runs/<name>-seed<seed>."""
    return RUNS_DIR / f"{config.name}-seed{config.run.seed}"


def run(config: ScenarioConfig, out: str | os.PathLike | None = None, *,
        seed: int | None = None, transport: Literal["zenoh", "inproc"] | None = None,
        mode: Literal["lockstep", "realtime"] | None = None, duration: float | None = None,
        record: Literal["full", "summary", "none"] | None = None,
        status: bool = False, overwrite: bool = False,
        live_port: int | None = None, hosts: Hosts | None = None) -> Summary:
    """Run `config` (with the run fields given replaced, and `record` as
    recording.mode) into `out` (default_out if None); the run's Summary. `record`: `full`
    (config.json, run.mcap, summary.json), `summary` (no run.mcap) or `none` (nothing
    written; `out` must be None). `status`: draw the live status line on stderr. A folder
    that holds a run is replaced, once the new run is written, only with `overwrite`
    (ConfigError before the run otherwise). `live_port` (record full): serve the run live
    to Foxglove on 127.0.0.1:live_port (the `live` extra; cpsnav.record.live). `hosts`: how
    to join a run whose scenario has a deployment over several hosts (router, run id,
    credentials, --insecure, certificates)."""
    from cpsnav import launch

    fields = {"seed": seed, "transport": transport, "mode": mode, "duration_s": duration}
    changes = {k: v for k, v in fields.items() if v is not None}
    if changes or record is not None:
        data = config.model_dump(by_alias=True)
        data["run"] = {**data["run"], **changes}
        if record is not None:
            data["recording"] = {**data["recording"], "mode": record}
        config = validate_scenario("<cpsnav.run arguments>", data)
    if config.recording.mode == "none":
        out_dir = None if out is None else Path(out)  # launch.run refuses a folder
    else:
        out_dir = Path(out) if out is not None else default_out(config)
    return Summary.from_dict(launch.run(config, out_dir, status=status, overwrite=overwrite,
                                        live_port=live_port, hosts=hosts),
                             out_dir)
