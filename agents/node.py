"""One node of a Zenoh run, any kind: `python -m agents.node --name NAME --connect ENDPOINT
--prefix PREFIX --config FILE [--mode lockstep|realtime] [--probe] [--router [--insecure]
[--certs DIR]]`.

It loads the resolved scenario (JSON), builds node NAME from its kind (built-in or a user
`package.module:Class`) and binds it to the bus (cpsnav.runtime.agent). A user kind runs here
exactly like a built-in one. `--router`: ENDPOINT is the run's router (a run over several
hosts); `cpsnav agent` starts a node the same way on another host (`run_node`).
"""

import argparse
import logging
import sys
from pathlib import Path

from cpsnav.config import ScenarioConfig, digest
from cpsnav.errors import MessageError
from cpsnav.nodes import node_factory
from cpsnav.runtime.agent import serve
from cpsnav.runtime.lifeline import die_with_launcher
from cpsnav.zenoh_session import env_credentials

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
    p.add_argument("--router", action="store_true",
                   help="--connect is the run's router: join as its client")
    p.add_argument("--insecure", action="store_true",
                   help="with --router: allow plain TCP to a router off loopback")
    p.add_argument("--certs", type=Path, metavar="DIR",
                   help="with --router: mutual TLS with the certificate NAME of DIR")
    p.add_argument("--log-level", default="WARNING")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    die_with_launcher()
    args = _parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format=f"%(asctime)s {args.name} %(levelname)s %(message)s")
    config = ScenarioConfig.model_validate_json(Path(args.config).read_text())
    return run_node(config, args.name, args.connect, args.prefix, args.mode, args.probe,
                    env_credentials(), args.router, args.insecure, args.certs)


def run_node(config: ScenarioConfig, name: str, connect: str, prefix: str, mode: str,
             probe: bool = False, auth: Path | None = None, router: bool = False,
             insecure: bool = False, certs: Path | None = None) -> int:
    """Build node `name` of the scenario and serve it on the bus until the run ends, with
    the credentials file `auth` (and, through a router, the certificate folder `certs`);
    the exit status (2: no such node, 1: a malformed message
    stopped it)."""
    graph, make = node_factory(config)
    if name not in graph.nodes:
        log.error("no node %r in the scenario; nodes: %s", name, ", ".join(graph.nodes))
        return 2
    node = make(name)
    try:
        return serve(graph, name, node, connect, prefix, mode,
                     config.sensor.width * config.sensor.height, digest(config), probe, auth,
                     router, insecure, certs, config.recording)
    except MessageError as e:
        log.error("%s: malformed message on the bus: %s", name, e)
        return 1


if __name__ == "__main__":
    sys.exit(main())
