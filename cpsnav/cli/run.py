"""`cpsnav run CONFIG`: run a scenario as a process graph and record it (cpsnav.api.run).

Everything is validated before anything starts: a config error, a malformed --expect, a
path no summary has or an --out that holds a run (without --overwrite) exits with status 2
and names the file, the field path and the value (or the folder and the flag); a run that
does not complete, or whose expectations fail (a table says which), exits 1. `--live` or
`--live-port N` also serve the run to Foxglove on 127.0.0.1 (cpsnav.record.live). A scenario
with a deployment over several hosts joins the router (--connect, --certs, --auth, --insecure,
--run: cpsnav.cli.hosts).
"""

import argparse
from pathlib import Path
from typing import Any

from cpsnav import api
from cpsnav.cli import out_folder
from cpsnav.cli.config import add_set
from cpsnav.cli.hosts import add_bus_flags, credentials
from cpsnav.config import RECORD_MODES
from cpsnav.errors import ConfigError
from cpsnav.record import expect, live

RUN_FIELDS = ("seed", "mode", "transport", "duration_s")  # flags applied after every --set


def _fmt(value: Any, spec: str = "") -> str:
    return "?" if value is None else format(value, spec)


def _monitor_line(mon: dict) -> str:
    """Loss holds, and per check how many failed and the shortest first failure."""
    failed = mon.get("failed") or {}
    first = mon.get("shortest_first_fail_s") or {}
    checks = ", ".join(f"{c} {_fmt(n)}" + (f" (first after {first[c]:.2f} s)"
                                           if first.get(c) is not None else "")
                       for c, n in failed.items())
    return f"monitor: {_fmt(mon.get('loss_hold_count'))} loss holds; failed: {checks or '?'}"


def format_summary(summary: dict, out_dir: Path | None) -> str:
    """The few lines `cpsnav run` prints at the end (missing fields show as `?`)."""
    mon = summary.get("monitor") or {}
    lines = [
        f"status {summary.get('status')}"
        + (f" ({summary['error']})" if summary.get("error") else "")
        + f", collided {summary.get('collided')}"
        + f", min clearance {_fmt(summary.get('min_clearance_m'), '.3f')} m"
        + f", real-time factor {_fmt(summary.get('real_time_factor'), '.2f')}",
        _monitor_line(mon),
    ]
    for name, link in (summary.get("links") or {}).items():
        lines.append(
            f"  {name}: {_fmt(link.get('dropped'))} of {_fmt(link.get('sent'))} lost"
            f" (rate {_fmt(link.get('loss_rate'), '.3f')}, max burst {_fmt(link.get('max_burst'))}"
            f", late {_fmt(link.get('late'))})"
        )
    lines.append(f"content_hash {summary.get('content_hash')}")
    lines.append(f"out {out_dir}" if out_dir is not None
                 else "out: none (recording.mode none: nothing written)")
    return "\n".join(lines)


def _port(text: str) -> int:
    port = int(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{text} is no port (1-65535)")
    return port


def _run(args: argparse.Namespace) -> int:
    fields = {field: getattr(args, field) for field in RUN_FIELDS}
    config = api.load_scenario(args.config, args.set or (), run=fields)
    texts = [*(args.expect or ()), *(expect.read_file(args.expect_file)
                                     if args.expect_file else ())]
    expectations = expect.parse_all(texts)
    expect.check(expectations, config)  # before anything starts: exit 2
    record = args.record or config.recording.mode
    if record == "none":
        if args.out:
            raise ConfigError(f"--out {args.out}: --record none writes nothing; give no --out")
        out_dir = None
    else:
        out_dir = out_folder(args.out) if args.out else out_folder(
            str(api.default_out(config)), "output folder")
    live_port = args.live_port if args.live_port is not None else (
        live.DEFAULT_PORT if args.live else None)
    if args.auth and config.deployment is None:
        raise ConfigError(f"--auth {args.auth}: a run on one host makes its own credentials; "
                          f"only a deployment over several hosts is given them")
    if args.certs and config.deployment is None:
        raise ConfigError(f"--certs {args.certs}: a run on one host stays on loopback; only a "
                          f"deployment over several hosts uses certificates")
    auth = None if config.deployment is None else credentials(args)
    hosts = api.Hosts(args.connect, args.run, auth, args.insecure, args.certs)
    summary = api.run(config, out_dir, record=args.record, status=True, overwrite=args.overwrite,
                      live_port=live_port, hosts=hosts)
    print(format_summary(summary.data, out_dir))
    if not expectations:
        return 0 if summary.completed else 1
    outcomes = expect.evaluate(expectations, summary.data)
    print(expect.table(outcomes))
    return 0 if summary.completed and all(o.ok for o in outcomes) else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run a scenario as a process graph and record it")
    p.add_argument("config", help="scenario YAML file, e.g. configs/paper/fig20_burst_loss.yaml")
    p.add_argument("--seed", type=int, help="override run.seed")
    p.add_argument("--mode", choices=["lockstep", "realtime"], help="override run.mode")
    p.add_argument("--transport", choices=["zenoh", "inproc"], help="override run.transport")
    p.add_argument("--duration", type=float, metavar="S", dest="duration_s",
                   help="override run.duration_s")
    p.add_argument("--out", help="output folder (default: out/runs/<name>-seed<seed>)")
    p.add_argument("--record", choices=RECORD_MODES,
                   help="override recording.mode: full (config.json, run.mcap, summary.json; "
                        "the default), summary (no run.mcap: no frame encoded for it), none "
                        "(nothing written; the summary printed). The summary and content "
                        "hash are the same in every mode")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run already in the output folder (once the new run is "
                        "written; without it, an occupied folder exits 2)")
    p.add_argument("--live", action="store_true",
                   help=f"serve the run live to Foxglove on ws://{live.HOST}:{live.DEFAULT_PORT} "
                        f"(layout {live.LAYOUT}; needs the live extra)")
    p.add_argument("--live-port", type=_port, metavar="N",
                   help="as --live, on port N of 127.0.0.1")
    add_set(p)
    add_bus_flags(p, "a deployment over several hosts: the router, tls/HOST:PORT or "
                     "tcp/HOST:PORT (default: deployment.router)")
    p.add_argument("--run", metavar="RUN_ID",
                   help="the run's id, given to every host's agents (default: a new one, "
                        "printed)")
    p.add_argument("--expect", action="append", metavar="EXPR",
                   help="what must hold, e.g. 'collided == false' or 'min_clearance_m > 0.1 "
                        "and monitor.failed.signed == 0' (repeatable; exit 1 if one fails)")
    p.add_argument("--expect-file", metavar="FILE", help="a YAML list of --expect expressions")
    p.set_defaults(handler=_run)
