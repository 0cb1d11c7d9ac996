"""The `cpsnav` command line. Each command group registers its own sub-commands."""

import argparse
import os
import sys

from cpsnav.errors import ConfigError, CpsnavError


def build_parser() -> argparse.ArgumentParser:
    from channel import cli as channel_cli
    from cpsnav import config_cli, demo
    from cpsnav.paper import cli as paper_cli
    from cpsnav.record import cli as record_cli

    parser = argparse.ArgumentParser(prog="cpsnav", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    paper_cli.register(sub)
    channel_cli.register(sub)
    demo.register(sub)
    config_cli.register(sub)
    record_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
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


if __name__ == "__main__":
    sys.exit(main())
