"""`cpsnav verify DIR`: rerun a recorded run and check it is reproduced (cpsnav.replay)."""

import argparse
from pathlib import Path

from cpsnav.cli.diff import count_lines, divergence_lines
from cpsnav.record.recorder import MCAP_NAME

UNRECORDED = ("run.mcap holds no differing message: the difference is in hashed content it"
              " leaves out (depth frames between the recorded ones, ideal edges' fates)")


def _verify(args: argparse.Namespace) -> int:
    from cpsnav.replay import verify

    result = verify(Path(args.dir), transport=args.transport, mode=args.mode, out=args.out,
                    warn=lambda line: print(f"warning: {line}", flush=True),
                    status=True)
    if result.equal:
        print(f"equal: content_hash {result.hash_stored}")
        return 0
    print(f"different: content_hash {result.hash_stored} recorded, {result.hash_rerun}"
          f" rerun ({result.out})")
    if not result.rerun.completed:
        print(f"the rerun did not complete: {result.rerun.error}")
    if result.diff is None:
        print(f"no {MCAP_NAME} in {args.dir} to compare the rerun with")
    elif result.diff.equal:
        print(UNRECORDED)
    else:
        labels = ("recorded", "rerun")
        print("\n".join(divergence_lines(result.diff.first, *labels)
                        + count_lines(result.diff, *labels)))
    return 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="rerun a recorded run and compare it with the recording",
                       description="Rerun DIR/config.json (the stored run's mode and transport"
                       " unless given) into DIR/verify and compare content hashes; on a"
                       " mismatch print the first divergence of the two run.mcap files. Warns"
                       " first about every version that differs from the recording's. Exit 0"
                       " when reproduced, 1 when not, 2 when DIR lacks a valid config.json or"
                       " summary.json.")
    p.add_argument("dir", help="run folder (the --out of `cpsnav run`)")
    p.add_argument("--transport", choices=["inproc", "zenoh"], help="rerun on this transport")
    p.add_argument("--mode", choices=["lockstep", "realtime"], help="rerun in this mode")
    p.add_argument("--out", help="folder of the rerun (default: DIR/verify, replaced)")
    p.set_defaults(handler=_verify)
