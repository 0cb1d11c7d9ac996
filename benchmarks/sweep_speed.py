"""Sweep throughput: the same small sweep (Fig. 20, 2 cells x 8 seeds, 20 s each, in-process)
with 1 and with 2 local workers, in fresh folders, in one benchmark run.

Prints runs per minute for each, the parallel efficiency (the 2-worker rate over twice the
1-worker rate; target >= 0.85) and the sweep's own overhead per worker count (its wall time
against the sum of its runs' own wall times, from their summaries, over the workers;
target <= 10 %), each with PASS/MISS. Under each overhead, where it goes (no target): the
runs' set-up and write-up (each task's wall time, from its outcome.json, beyond its run's:
the child's start and imports for a worker's first task, node construction, the content
hash's end and the summary), and the rest (planning, the pool's start, the wait for the
slowest worker, the shutdown), both as shares of the same denominator.

Run: .venv/bin/python benchmarks/sweep_speed.py [--repeat N] [--seeds N]
"""

import argparse
import json
import tempfile
from pathlib import Path

import yaml
from targets import target

ROOT = Path(__file__).resolve().parents[1]
SWEEP = {
    "scenario": str(ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"),
    "set": ["run.duration_s=20.0"],
    "grid": {"controller.k1": [4.0, 5.0]},
    "seeds": 8,
}
EFFICIENCY_TARGET, OVERHEAD_TARGET = 0.85, 0.10


def _wall_times(out: Path, name: str) -> float:
    """The sum of `wall_time_s` over the runs' `name` files (summaries or task outcomes)."""
    return sum(json.loads(p.read_text())["wall_time_s"] for p in out.glob(f"runs/*/{name}"))


def one_sweep(tmp: Path, workers: int, name: str) -> tuple[float, float, float]:
    """(runs per minute, overhead, its share inside the tasks) of the sweep with `workers`
    workers in a fresh folder."""
    # imported here: a spawned pool process imports this file again (as multiprocessing's
    # __mp_main__), and the `cpsnav` command's own script imports nearly nothing
    from cpsnav.sweep.run import run_sweep

    path = tmp / "sweep.yaml"
    path.write_text(yaml.safe_dump(SWEEP))
    out = tmp / name
    result = run_sweep(path, out, workers=workers, progress=False)
    runs_s, tasks_s = (_wall_times(out, name) for name in ("summary.json", "outcome.json"))
    return (60.0 * result.ran / result.wall_time_s, result.wall_time_s / (runs_s / workers) - 1.0,
            (tasks_s - runs_s) / runs_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=1, help="interleaved 1/2-worker pairs")
    parser.add_argument("--seeds", type=int, default=SWEEP["seeds"], help="seeds per cell")
    args = parser.parse_args()
    SWEEP["seeds"] = args.seeds
    with tempfile.TemporaryDirectory() as d:
        for k in range(args.repeat):
            one, over1, inside1 = one_sweep(Path(d), 1, f"one{k}")
            two, over2, inside2 = one_sweep(Path(d), 2, f"two{k}")
            eff = two / (2 * one)
            print(f"[{k}] 1 worker {one:6.1f} runs/min, 2 workers {two:6.1f} runs/min")
            print("    " + target(f"[{k}] sweep parallel efficiency, 2 workers", eff, ">=",
                                   EFFICIENCY_TARGET))
            for n, over, inside in ((1, over1, inside1), (2, over2, inside2)):
                print("    " + target(f"[{k}] sweep overhead, {n} worker(s)", 100 * over, "<=",
                                       100 * OVERHEAD_TARGET, fmt=".1f", unit=" %"))
                print(f"      of which the runs' set-up and write-up {100 * inside:.1f} %, "
                      f"the rest {100 * (over - inside):.1f} %")


if __name__ == "__main__":
    main()
