"""`cpsnav deploy acl CONFIG`: the Zenoh access-control policy of a scenario's graph
(cpsnav.runtime.acl), as a Zenoh config file `{"access_control": {...}}` that a router loads
(cpsnav.deploy.tls.apply_acl, or zenohd's own config)."""

import argparse
import json
import sys

from cpsnav.atomic import write_json_atomic
from cpsnav.nodes import resolve_graph
from cpsnav.overrides import load_config
from cpsnav.runtime.acl import ANY_RUN, acl_policy


def _acl(args: argparse.Namespace) -> int:
    graph = resolve_graph(load_config(args.config, []), args.config)
    policy = {"access_control": acl_policy(graph, args.prefix)}
    if args.out is None:
        json.dump(policy, sys.stdout, indent=2)
        print()
    else:
        print(write_json_atomic(args.out, policy))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    deploy = sub.add_parser("deploy", help="running across machines: access control")
    which = deploy.add_subparsers(dest="deploy_command", required=True)
    p = which.add_parser("acl", help="the Zenoh access-control policy of a scenario's graph")
    p.add_argument("config", help="scenario YAML file")
    p.add_argument("--prefix", default=ANY_RUN,
                   help=f"the run's key prefix, cpsnav/<run id> (default {ANY_RUN}: any run)")
    p.add_argument("--out", metavar="FILE", help="write the policy here (default: stdout)")
    p.set_defaults(handler=_acl)
