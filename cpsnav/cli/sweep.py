"""`cpsnav sweep FILE --out DIR` and `cpsnav sweep report DIR`: loss sweeps.

A bad sweep file exits 2 before any run starts. A sweep whose runs failed still writes
every row and the report, lists the failed runs and exits 1. Ctrl-C keeps every finished
run: the same command resumes.
"""

import argparse
import os
import sys
from pathlib import Path

from cpsnav.cli import out_folder


def _usage(message: str) -> int:
    print(f"cpsnav sweep: {message}", file=sys.stderr)
    return 2


def _report(directory: str) -> int:
    from cpsnav.sweep.report import write_sweep_report

    for path in write_sweep_report(Path(directory)):
        print(path)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    if args.file == "report":
        return _report(args.dir) if args.dir else _usage("report: give the sweep's folder")
    if not args.out:
        return _usage("--out DIR is required")
    from cpsnav.sweep.report import write_sweep_report
    from cpsnav.sweep.run import plan_sweep, print_failures, run_sweep

    plan = plan_sweep(args.file, args.transport)  # a bad sweep file creates no folder
    result = run_sweep(args.file, out_folder(args.out), workers=args.workers,
                       executor=args.executor, scheduler=args.scheduler,
                       transport=args.transport, keep=args.keep, timeout_s=args.timeout,
                       plan=plan)
    figures = write_sweep_report(result.root)
    runs = len(result.plan.runs)
    print(f"sweep {result.plan.name}: {runs} runs ({result.ran} run now, "
          f"{runs - result.ran} done before), {len(result.failed)} failed, "
          f"{result.wall_time_s:.1f} s; results {result.root / 'results.csv'}, "
          f"report {result.root / 'report.md'} and {len(figures)} files")
    if result.failed:
        print_failures(result)
        return 1
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep", help="run a loss sweep (grid x seeds), resumable; or `sweep report DIR`",
        description="Run every cell x seed of a sweep file into DIR (runs/<key>/, "
        "results.csv, cells.csv, report.md, report/*.png), skipping the runs done before. "
        "`cpsnav sweep report DIR` redraws the report of a sweep folder.")
    p.add_argument("file", help="sweep YAML file (or `report`)")
    p.add_argument("dir", nargs="?", help="with `report`: the sweep's folder")
    p.add_argument("--out", help="the sweep's folder (created; a sweep there is resumed)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="parallel runs (default: the core count)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local process pool (default) or Dask")
    p.add_argument("--scheduler", help="with --executor dask: tcp://HOST:8786 of a running "
                   "cluster sharing DIR's file system (default: a LocalCluster on 127.0.0.1)")
    p.add_argument("--transport", choices=("inproc", "zenoh"), default="inproc",
                   help="each run's transport (default inproc: the same content as zenoh)")
    p.add_argument("--keep", choices=("none", "failures", "all"), default="failures",
                   help="which runs keep run.mcap (default: the failed ones)")
    p.add_argument("--timeout", type=float, help="per run, wall seconds (default: 60 + 10 x "
                   "the simulated duration)")
    p.set_defaults(handler=_sweep)
