"""`cpsnav diff DIR_A DIR_B`: where two recorded runs part (cpsnav.record.divergence)."""

import argparse
from pathlib import Path

from cpsnav.record.divergence import Divergence, RunDiff, compare_runs


def divergence_lines(d: Divergence, a: str = "A", b: str = "B") -> list[str]:
    """The first divergence as a few lines; `a`, `b`: what to call the two runs."""
    width = max(len(a), len(b)) + 1
    return [f"first divergence: {d.topic} at t = {d.t_s} s, seq {d.seq}, field {d.field}",
            f"  {a + ':':<{width}} {d.a!r}",
            f"  {b + ':':<{width}} {d.b!r}"]


def count_lines(diff: RunDiff, a: str = "A", b: str = "B") -> list[str]:
    """Per topic with differing messages: how many differ of how many in each run."""
    rows = [(t, n) for t, n in diff.per_topic.items() if n[2]]
    width = max((len(t) for t, _ in rows), default=0)
    return [f"differing messages (differing / in {a} / in {b}):"] + [
        f"  {t:<{width}}  {k} / {n_a} / {n_b}" for t, (n_a, n_b, k) in rows]


def _diff(args: argparse.Namespace) -> int:
    diff = compare_runs(Path(args.dir_a), Path(args.dir_b))
    if diff.equal:
        print("no difference")
        return 0
    print("\n".join(divergence_lines(diff.first) + count_lines(diff)))
    return 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("diff", help="the first divergence of two recorded runs",
                       description="Compare DIR_A/run.mcap and DIR_B/run.mcap message by"
                       " message (every topic, in log-time order, floats exactly); print the"
                       " first differing message and field and the per-topic counts. Exit 0"
                       " when equal, 1 when they differ.")
    p.add_argument("dir_a", help="run folder A (holding run.mcap)")
    p.add_argument("dir_b", help="run folder B (holding run.mcap)")
    p.set_defaults(handler=_diff)
