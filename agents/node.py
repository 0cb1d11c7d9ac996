"""One node of a Zenoh run, any kind: `python -m agents.node --name NAME --connect ENDPOINT
--prefix PREFIX --config FILE [--mode lockstep|realtime] [--probe]`.

It loads the resolved scenario (JSON), builds node NAME from its kind (built-in or a user
`package.module:Class`) and binds it to the bus (cpsnav.runtime.agent). A user kind runs here
exactly like a built-in one.
"""

import argparse
import logging
import sys
from pathlib import Path

from cpsnav.config import ScenarioConfig
from cpsnav.errors import MessageError
from cpsnav.nodes import node_factory
from cpsnav.runtime.agent import serve
from cpsnav.runtime.lifeline import die_with_launcher

log = logging.getLogger("cpsnav.agent")


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m agents.node", description="one node of a run")
    p.add_argument("--name", required=True, help="the node's name in the scenario's graph")
    p.add_argument("--connect", required=True, help="the launcher's endpoint tcp/127.0.0.1:PORT")
    p.add_argument("--prefix", required=True, help="the run's key prefix, cpsnav/<run id>")
    p.add_argument("--config", required=True, help="the resolved scenario config (JSON)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--probe", action="store_true",
                   help="lockstep: send a raw Zenoh probe before each batch (cpsnav.runtime.wire)")
    p.add_argument("--log-level", default="WARNING")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    die_with_launcher()
    args = _parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format=f"%(asctime)s {args.name} %(levelname)s %(message)s")
    config = ScenarioConfig.model_validate_json(Path(args.config).read_text())
    graph, make = node_factory(config)
    if args.name not in graph.nodes:
        log.error("no node %r in the scenario; nodes: %s", args.name, ", ".join(graph.nodes))
        return 2
    node = make(args.name)
    try:
        return serve(graph, args.name, node, args.connect, args.prefix, args.mode,
                     config.sensor.width * config.sensor.height, args.probe)
    except MessageError as e:
        log.error("%s: malformed message on the bus: %s", args.name, e)
        return 1


if __name__ == "__main__":
    sys.exit(main())
