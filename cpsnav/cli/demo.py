"""`cpsnav demo`: the paper reproductions, then the Fig. 20 scenario over Zenoh and its report."""

import argparse
import json
from pathlib import Path

from cpsnav import api
from cpsnav.cli import out_folder

HEADLINE = ("loss_hold_count", "failed", "shortest_first_fail_s", "worst_margin")
FIG20 = Path(__file__).resolve().parents[2] / "configs" / "paper" / "fig20_burst_loss.yaml"


def run_demo(out: Path, scenario: Path = FIG20) -> dict:
    """Write every reproduction under `out/paper`, the run under `out/fig20` (replacing an
    earlier demo's); return summaries."""
    from cpsnav.paper import fuzzy, sim, wall
    from cpsnav.record.report import write_report

    summary = {}
    for name, module in (("fuzzy", fuzzy), ("wall", wall), ("sim", sim)):
        print(f"[demo] paper {name} -> {out / 'paper'}", flush=True)
        summary[f"paper_{name}"] = module.run(out / "paper")
    run_dir = out / "fig20"
    print(f"[demo] {scenario.name} over Zenoh, lockstep -> {run_dir}", flush=True)
    summary["fig20"] = api.run(api.load_scenario(scenario), run_dir, status=True,
                              overwrite=True).data
    figures = write_report(run_dir)
    print(f"[demo] report: {len(figures)} figures in {figures[0].parent}", flush=True)
    return summary


def _handle(args: argparse.Namespace) -> int:
    result = run_demo(out_folder(args.out))["fig20"]
    keys = ("status", "collided", "min_clearance_m", "real_time_factor", "content_hash")
    shown = {k: result.get(k) for k in keys}
    monitor = result.get("monitor") or {}
    shown["monitor"] = {k: monitor.get(k) for k in HEADLINE}
    print(json.dumps(shown, indent=2))
    return 0 if result.get("status") == "completed" else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the paper reproductions and the Fig. 20 scenario")
    p.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    p.set_defaults(handler=_handle)
