"""`cpsnav report DIR`: figure panels of one recorded run."""

import argparse
from pathlib import Path

from cpsnav.cli import out_folder


def _report(args: argparse.Namespace) -> int:
    from cpsnav.record.report import write_report

    for path in write_report(Path(args.dir), args.out and out_folder(args.out)):
        print(path)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="figure panels (Fig. 18-20 style) of a recorded run",
                       description="Read DIR/run.mcap (also a cut-short one) and DIR/summary.json"
                       " and write PNG panels; prints their paths.")
    p.add_argument("dir", help="run folder holding run.mcap (the --out of `cpsnav run`)")
    p.add_argument("--out", help="folder for the PNGs (default: DIR/report)")
    p.set_defaults(handler=_report)
