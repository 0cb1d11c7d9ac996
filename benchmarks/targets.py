"""One format for a benchmark's targets, so that `make bench` (benchmarks/bench_all.py) can
gather them: a target line is `TARGET <name>: <value> (target <op> <bound>) PASS|MISS`.

    from targets import target
    print(target("zenoh / inproc RTF", ratio, ">=", 0.8))
"""

import operator

OPS = {">=": operator.ge, "<=": operator.le}
PREFIX = "TARGET "


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def target(name: str, value: float, op: str, bound: float, fmt: str = ".2f",
           unit: str = "") -> str:
    """The target line of `value` against `op bound` (op >= or <=)."""
    ok = OPS[op](value, bound)
    shown = f"{value:{fmt}}"
    if shown == f"{bound:{fmt}}" and value != bound:  # 0.846 against 0.85: say which side
        shown = f"{value:.4g}"
    return f"{PREFIX}{name}: {shown}{unit} (target {op} {bound:{fmt}}{unit}) {verdict(ok)}"
