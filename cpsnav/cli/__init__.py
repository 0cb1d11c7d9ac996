"""The `cpsnav` command line: one module per command group, each registering its own
sub-commands. They call the Python API (cpsnav.api), as a script would."""

import argparse
import os
import sys
from pathlib import Path

from cpsnav.errors import ConfigError, CpsnavError


def out_folder(path: str, flag: str = "--out") -> Path:
    """The output folder `path`, created (with its parents) and writable; ConfigError if not."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{flag} {path}: cannot create the folder: {e.strerror}") from e
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: the folder is not writable")
    return folder


def build_parser() -> argparse.ArgumentParser:
    from cpsnav.cli import (
        certs,
        channel,
        config,
        demo,
        deploy,
        diff,
        hosts,
        paper,
        report,
        run,
        sweep,
        verify,
    )

    parser = argparse.ArgumentParser(prog="cpsnav", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (run, verify, diff, sweep, config, report, demo, paper, channel, certs, deploy,
                  hosts):
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)  # imports every command: a Ctrl-C may land here
        return int(args.handler(args) or 0)
    except ConfigError as e:
        print(f"cpsnav: config error:\n{e}", file=sys.stderr)
        return 2
    except CpsnavError as e:
        print(f"cpsnav: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("cpsnav: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that quit (`head`); results are written
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit
        return 1
