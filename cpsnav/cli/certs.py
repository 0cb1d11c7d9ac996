"""`cpsnav certs DIR`: a certificate authority and one certificate per name for Zenoh's
mutual TLS (cpsnav.deploy.certs). `--config SCENARIO` names every node of its graph, the
router and the launcher; `--names` exactly the names given (e.g. one added later, signed by
the existing authority)."""

import argparse

from cpsnav.api import load_scenario
from cpsnav.deploy.tls import LAUNCHER, ROUTER
from cpsnav.errors import ConfigError, CpsnavError


def _names(args: argparse.Namespace) -> list[str]:
    if args.names:
        return args.names
    names = [*load_scenario(args.config).graph.nodes, ROUTER, LAUNCHER]
    if len(set(names)) < len(names):
        raise ConfigError(f"{args.config}: a node is named {ROUTER!r} or {LAUNCHER!r}, the "
                          f"names of the deployment's own certificates: rename it")
    return names


def _certs(args: argparse.Namespace) -> int:
    try:
        from cpsnav.deploy.certs import make_certs
    except ImportError as e:
        raise CpsnavError(f"cpsnav certs needs the cryptography package (pip install "
                          f"'cpsnav[deploy]'): {e}") from e
    names = _names(args)
    if args.router_san and ROUTER not in names:
        raise ConfigError(f"--router-san given, but no certificate for {ROUTER!r} is made")
    written = make_certs(args.dir, names, {ROUTER: args.router_san} if args.router_san else {},
                         overwrite=args.overwrite, days=args.days)
    for path in written:
        print(path)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("certs", help="a CA and one TLS certificate per node, router and "
                                     "launcher (for runs across machines)")
    p.add_argument("dir", help="certificate folder (created 0700; keys are 0600)")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--config", metavar="SCENARIO",
                       help="certificates for every node of this scenario, the router and the "
                            "launcher")
    which.add_argument("--names", nargs="+", metavar="NAME",
                       help="certificates for exactly these names")
    p.add_argument("--router-san", action="append", default=[], metavar="ADDR",
                   help="an IP address or DNS name the clients use to reach the router (its "
                        "certificate must name it; repeatable)")
    p.add_argument("--days", type=int, default=365, help="validity in days (default 365)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing certificates, and make a new authority")
    p.set_defaults(handler=_certs)
