"""`cpsnav channel check SPEC` and `cpsnav channel fit TRACE`."""

import argparse
import json

from channel.specs import LossSpec, parse_loss_spec
from cpsnav.cli import out_folder
from cpsnav.configbase import parse_yaml, read_mapping
from cpsnav.errors import ConfigError


def load_spec(text: str) -> LossSpec:
    """A spec from inline JSON/YAML (starting with "{") or from a YAML/JSON file."""
    if text.lstrip().startswith("{"):
        source = "inline spec"
        data = parse_yaml(text, source)
    else:
        data, source = read_mapping(text), text
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping with a 'kind'")
    return parse_loss_spec(data, source)


def _check(args: argparse.Namespace) -> int:
    from channel.check import format_report, plot_histogram, run_check

    spec = load_spec(args.spec)
    summary, rows = run_check(spec, args.n, args.seed, args.rate_hz, args.link)
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_report(spec, args.seed, summary, rows))
    if args.out:
        path = out_folder(args.out) / f"check_{spec.kind}.png"
        plot_histogram(spec, rows, path)
        if not args.json:
            print(f"wrote {path}")
    return 0


def _fit(args: argparse.Namespace) -> int:
    from channel.fit import fit_all, format_fit
    from channel.loss.scripted import read_binary_trace

    result = fit_all(read_binary_trace(args.trace))
    print(json.dumps(result) if args.json else format_fit(result))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    channel = sub.add_parser("channel", help="loss-model self-check and trace fit")
    which = channel.add_subparsers(dest="channel_command", required=True)
    check = which.add_parser(
        "check", help="realize a loss model and compare with its theory",
        description="Decide seq 0..n-1 (sent at seq / rate) and compare loss rate, mean burst "
        "and the burst-length histogram with theory.",
    )
    check.add_argument("spec", help="loss spec: YAML/JSON file or inline JSON")
    check.add_argument("--n", type=int, default=100_000, help="messages (default 100000)")
    check.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    check.add_argument("--rate-hz", type=float, default=30.0,
                       help="send rate for time-based models (default 30)")
    check.add_argument("--link", default="check", help="link name keying the streams")
    check.add_argument("--json", action="store_true", help="print the summary as JSON")
    check.add_argument("--out", help="folder for a PNG of the burst-length histogram")
    check.set_defaults(handler=_check)
    fit = which.add_parser(
        "fit", help="fit Bernoulli, simple Gilbert and Gilbert-Elliott to a 0/1 trace",
        description="TRACE: per-packet 0/1 (one per line, whitespace/comma separated, or JSON).",
    )
    fit.add_argument("trace", help="loss trace file")
    fit.add_argument("--json", action="store_true", help="print the estimates as JSON")
    fit.set_defaults(handler=_fit)
