"""Paths into summary.json, in the `--set` key syntax: `collided`, `monitor.failed.signed`,
`links[controller.cmd->plant.cmd].max_burst` (a link by its edge name in brackets).

`check_path(path, template(config))` refuses, before anything runs, a path that no summary
of that scenario has: it walks the summary an empty run of the scenario would have (every
key is there; its links are the scenario's edges). `value_at(summary, path)` reads one value.
"""

from typing import Any

from cpsnav.config import ScenarioConfig
from cpsnav.errors import ConfigError
from cpsnav.overrides import parse_key
from cpsnav.record.summary import LINK_FIELDS, SummaryBuilder

_TIMING = {"mode": "lockstep", "transport": "inproc", "sim_time_s": 0.0, "wall_time_s": 0.0}


def template(config: ScenarioConfig) -> dict[str, Any]:
    """The summary of an empty run of `config`: every key, its links the scenario's edges."""
    summary = SummaryBuilder().build(config, "completed", None, _TIMING, "")
    summary["links"] = {e.label: dict.fromkeys(LINK_FIELDS, 0) for e in config.graph.edges}
    return summary


def _walk(node: Any, path: str) -> Any:
    for part in parse_key(path):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            here = sorted(node) if isinstance(node, dict) else type(node).__name__
            raise KeyError(f"{path}: no {part!r} (there: {here})")
    return node


def check_path(path: str, shape: dict[str, Any]) -> Any:
    """The value at `path` in `shape` (a `template`); ConfigError unless there is one."""
    try:
        return _walk(shape, path)
    except (KeyError, ConfigError) as e:
        raise ConfigError(f"summary path {e.args[0]}") from e


def value_at(summary: dict[str, Any], path: str) -> Any:
    """The value at `path` in `summary`; KeyError naming the path if it has none."""
    return _walk(summary, path)
