"""`cpsnav config schema|check`: scenario files from the command line.

Config errors (file, field path, value) raise ConfigError, which `cpsnav.cli.main` turns into
exit status 2. `check` validates the file, its overrides and its graph (every node kind, port
and message type), as `cpsnav run` does before it starts anything.
"""

import argparse
import json
from typing import Any

from channel.config import ChannelConfig
from cpsnav.api import load_scenario
from cpsnav.config import ScenarioConfig


def _compact(spec: Any) -> str:
    params = spec.model_dump(exclude={"kind"}, exclude_defaults=True)
    return f"{spec.kind}(" + ", ".join(f"{k}={v}" for k, v in params.items()) + ")"


def describe_channel(channel: ChannelConfig) -> str:
    """A short text for a channel: its loss stack and whatever differs from the defaults."""
    parts = [" + ".join(_compact(s) for s in channel.loss) or "no loss"]
    for name in ("delay", "rate", "receiver"):
        spec = getattr(channel, name)
        if spec != ChannelConfig.model_fields[name].default:
            parts.append(f"{name} {_compact(spec)}")
    if channel.deadline_s is not None:
        parts.append(f"deadline {channel.deadline_s} s")
    if channel.reorder:
        parts.append("reorder")
    return ", ".join(parts)


def describe(config: ScenarioConfig) -> str:
    """Name, duration, seed, mode, the nodes and the edges that pass a channel."""
    r = config.run
    nodes = [name if n.kind == name else f"{name} ({n.kind})"
             for name, n in config.graph.nodes.items()]
    channels = [f"{e.label} [{describe_channel(e.channel)}]"
                for e in config.graph.edges if e.channel is not None]
    return (f"{config.name}: {r.duration_s:g} s, seed {r.seed}, {r.mode}/{r.transport}, "
            f"nodes {', '.join(nodes)}; {len(config.graph.edges)} edges; channels: "
            f"{'; '.join(channels) or 'none'}")


def _schema(args: argparse.Namespace) -> int:
    model = ScenarioConfig
    if args.sweep:
        from cpsnav.sweep.spec import SweepConfig as model
    print(json.dumps(model.model_json_schema(by_alias=True), indent=2))
    return 0


def _check(args: argparse.Namespace) -> int:
    config = load_scenario(args.file, args.set or ())
    print(f"OK {args.file}: {describe(config)}")
    return 0


def add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a field before validation, e.g. run.seed=3 or "
                        "'graph.edges[controller.cmd->plant.cmd].channel.loss=[{kind: "
                        "bernoulli, p: 0.1}]' (an edge by name or index; repeatable)")


def register(sub: argparse._SubParsersAction) -> None:
    config = sub.add_parser("config", help="scenario files: JSON Schema and validation")
    which = config.add_subparsers(dest="config_command", required=True)
    p = which.add_parser("schema", help="print the JSON Schema of a scenario file")
    p.add_argument("--sweep", action="store_true", help="of a sweep file instead")
    p.set_defaults(handler=_schema)
    p = which.add_parser("check", help="validate a scenario file (exit 2 on errors)")
    p.add_argument("file", help="scenario YAML file")
    add_set(p)
    p.set_defaults(handler=_check)
