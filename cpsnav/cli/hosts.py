"""Runs over several hosts: `cpsnav router`, `cpsnav agent NAME` and `cpsnav credentials
FILE`, and the flags `cpsnav run` shares with them (README, "Deploying on several machines").

- `cpsnav router --listen tcp/ADDR:7447 [--config ZENOHD.json5]`: a Zenoh router in this
  process (what `zenohd` does; it reads zenohd's json5 config, with multicast scouting
  forced off), until SIGINT or SIGTERM;
- `cpsnav agent NAME --config SCENARIO --connect EP --run RUN_ID`: node NAME of the
  scenario as a client of the router, in the run RUN_ID (the same scenario, `--set`s and run
  fields as the launcher's: lockstep is then bit-identical to one machine);
- `cpsnav credentials FILE`: new usrpwd credentials (mode 0600) to copy to every host and
  give as `--auth FILE` (or in the environment, CPSNAV_ZENOH_AUTH).
`--certs DIR` (a folder made by `cpsnav certs DIR`) links every session by mutual TLS as its
certificate's name (the router as `router`, an agent as its node, the launcher's hub and
recorder as `launcher`); `cpsnav router --acl FILE` enforces a `cpsnav deploy acl` policy.
A plain link off loopback is refused (exit 2, cpsnav.deploy.tls.check_secure) unless
`--insecure`, and a tls/ endpoint without --certs.
"""

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from cpsnav import api
from cpsnav.cli.config import add_set
from cpsnav.deploy.tls import check_secure, load_policy, tls_settings
from cpsnav.errors import ConfigError
from cpsnav.zenoh_session import (
    AUTH_ENV,
    check_credentials,
    close_quietly,
    env_credentials,
    router_config,
    write_credentials,
)


def add_certs_flag(p: argparse.ArgumentParser) -> None:
    """--certs DIR."""
    p.add_argument("--certs", metavar="DIR", type=Path,
                   help="mutual TLS with the certificates in DIR (`cpsnav certs DIR`): its "
                        "ca.pem and this process's NAME.pem and NAME.key; needed for tls/ "
                        "endpoints")


def add_bus_flags(p: argparse.ArgumentParser, connect_help: str) -> None:
    """--connect, --certs, --auth and --insecure."""
    p.add_argument("--connect", metavar="EP", help=connect_help)
    add_certs_flag(p)
    p.add_argument("--auth", metavar="FILE", type=Path,
                   help=f"usrpwd credentials (`cpsnav credentials FILE`; default: the file "
                        f"${AUTH_ENV} names, else none)")
    p.add_argument("--insecure", action="store_true",
                   help="allow plain TCP off loopback (no TLS): only on a network you trust")


def credentials(args: argparse.Namespace) -> Path | None:
    """The credentials file of --auth or the environment, checked (None: none given)."""
    path = args.auth or env_credentials()
    return None if path is None else check_credentials(path)


def _router(args: argparse.Namespace) -> int:
    import zenoh

    from cpsnav.runtime import shm

    base = None
    if args.config:
        try:
            base = zenoh.Config.from_file(args.config)
        except Exception as e:  # noqa: BLE001 - zenoh raises ZError for a bad file
            raise ConfigError(f"--config {args.config}: {e}") from e
    if args.acl is not None and args.certs is None:
        raise ConfigError(f"--acl {args.acl}: its subjects are certificate names; give --certs "
                          f"DIR too")
    try:
        conf = router_config(args.listen or [], credentials(args), args.insecure, base,
                             args.certs, None if args.acl is None else load_policy(args.acl))
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(f"--listen: {e}") from e
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = shm.open_cleaned_at_exit(conf)
    try:
        print(f"cpsnav router: listening on {conf.get_json('listen/endpoints')} "
              f"(zid {session.info.zid()})", flush=True)
        stop.wait()
    finally:
        close_quietly(session)
    return 0


def _agent(args: argparse.Namespace) -> int:
    from agents.node import run_node
    from cpsnav.runtime import wire

    run = {"seed": args.seed, "duration_s": args.duration_s}
    config = api.load_scenario(args.config, args.set or (), run=run)
    if config.run.mode != "lockstep":
        raise ConfigError(f"{args.config}: run.mode {config.run.mode!r}: an agent on another "
                          f"host runs in lockstep only")
    deployment = config.deployment
    if args.name not in config.graph.nodes:
        raise ConfigError(f"{args.config}: no node {args.name!r}; nodes: "
                          f"{', '.join(config.graph.nodes)}")
    if deployment is not None and args.name in deployment.hosts[deployment.launcher]:
        raise ConfigError(f"{args.config}: node {args.name} is in the launcher's host group "
                          f"{deployment.launcher}: `cpsnav run` starts it")
    connect = args.connect or (deployment.router if deployment else None)
    if connect is None:
        raise ConfigError("no router: give --connect tcp/HOST:PORT (or deployment.router)")
    check_secure([connect], tls=args.certs is not None, insecure=args.insecure)
    if args.certs is not None:
        tls_settings(args.certs, args.name)  # its files are there (ConfigError otherwise)
    prefix = wire.run_prefix(args.run)
    auth = credentials(args)
    logging.basicConfig(level=args.log_level.upper(), stream=sys.stderr,
                        format=f"%(asctime)s {args.name} %(levelname)s %(message)s")
    print(f"cpsnav agent {args.name}: run {args.run} via {connect}", file=sys.stderr,
          flush=True)
    return run_node(config, args.name, connect, prefix, config.run.mode, auth=auth,
                    router=True, insecure=args.insecure, certs=args.certs)


def _credentials(args: argparse.Namespace) -> int:
    try:
        write_credentials(Path(args.file))
    except FileExistsError:
        raise ConfigError(f"{args.file} exists: credentials are never overwritten") from None
    except OSError as e:
        raise ConfigError(f"{args.file}: {e.strerror}") from e
    print(f"credentials in {args.file} (mode 600): copy it to every host of the run and give "
          f"--auth {args.file}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="a Zenoh router for a run over several hosts")
    p.add_argument("-l", "--listen", action="append", metavar="EP",
                   help="where to listen, tls/ADDR:PORT or tcp/ADDR:PORT (repeatable; replaces "
                        "the config's)")
    p.add_argument("-c", "--config", metavar="FILE",
                   help="a zenohd json5 config to start from (multicast scouting is off)")
    p.add_argument("--auth", metavar="FILE", type=Path,
                   help=f"admit only sessions with these usrpwd credentials (default: "
                        f"${AUTH_ENV}, else every session)")
    add_certs_flag(p)
    p.add_argument("--acl", metavar="FILE", type=Path,
                   help="enforce this access-control policy (`cpsnav deploy acl`; its "
                        "subjects are the certificates' names, so give --certs too)")
    p.add_argument("--insecure", action="store_true",
                   help="allow listening off loopback without TLS")
    p.set_defaults(handler=_router)

    p = sub.add_parser("agent", help="one node of a run over several hosts, on this host")
    p.add_argument("name", help="the node's name in the scenario's graph")
    p.add_argument("--config", required=True, help="the scenario, as the launcher's")
    p.add_argument("--run", required=True, metavar="RUN_ID",
                   help="the run's id (`cpsnav run --run RUN_ID`, or the one it prints)")
    add_bus_flags(p, "the router, tls/HOST:PORT or tcp/HOST:PORT (default: deployment.router)")
    p.add_argument("--seed", type=int, help="override run.seed (as the launcher's)")
    p.add_argument("--duration", type=float, metavar="S", dest="duration_s",
                   help="override run.duration_s (as the launcher's)")
    add_set(p)
    p.add_argument("--log-level", default="WARNING")
    p.set_defaults(handler=_agent)

    p = sub.add_parser("credentials", help="write new usrpwd credentials for a run's hosts")
    p.add_argument("file", help="the file to write (must not exist)")
    p.set_defaults(handler=_credentials)
