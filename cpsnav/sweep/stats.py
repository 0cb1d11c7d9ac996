"""Statistics of a finished sweep: intervals, results.csv read with types, every metric per
cell (cells.csv).

Input: DIR/sweep.json ({"name", "dims": [{"label", "values"}], "metrics", "seeds"}) and
DIR/results.csv (one row per run: key, cell, seed, one JSON-encoded column per dim, status,
error, attempts, one column per metric, content_hash). The cells are the Cartesian product of
the dims' values, row-major (the last dim moves fastest).

Our conventions: intervals are two-sided at 95%; only completed runs count; a metric whose
every non-null value in the whole sweep is a bool is a proportion (Wilson interval), any
other metric a mean (Student t interval). Sums are math.fsum (exactly rounded), so no result
depends on the order of the rows.
"""

import csv
import io
import itertools
import json
import math
import os
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from cpsnav.atomic import write_bytes_atomic

COMPLETED = "completed"
Z95 = 1.959964  # the standard normal's 0.975 quantile
NAN = math.nan
_HEAD, _MIDDLE, _TAIL = ["key", "cell", "seed"], ["status", "error", "attempts"], ["content_hash"]
_STAT_COLUMNS = ["metric", "kind", "n", "mean", "std", "lo", "hi", "median", "failed_runs"]
_CF_EPS, _CF_TINY, _CF_MAX_TERMS = 1e-15, 1e-300, 100_000
_T_RTOL = 1e-13


# --- intervals --------------------------------------------------------------------------------


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float, float]:
    """(p_hat, lo, hi): the Wilson score interval of k successes in n trials.

    p_hat = k / n; lo, hi = (p_hat + z^2 / 2n  -/+  z sqrt(p_hat (1 - p_hat) / n + z^2 / 4n^2))
    / (1 + z^2 / n), exactly 0 at k = 0 and 1 at k = n. n = 0: (nan, nan, nan).
    """
    if not 0 <= k <= n:
        raise ValueError(f"wilson needs 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return NAN, NAN, NAN
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return p, 0.0 if k == 0 else centre - half, 1.0 if k == n else centre + half


def t_interval(values: Iterable[float], level: float = 0.95) -> tuple[float, float, float, float]:
    """(mean, std, lo, hi): the sample mean, the sample std s (ddof = 1) and the Student t
    interval mean -/+ t_{(1 + level) / 2, n - 1} s / sqrt(n).

    n = 1: (x, nan, nan, nan); n = 0: all nan.
    """
    xs = [float(v) for v in values]
    n = len(xs)
    if n == 0:
        return NAN, NAN, NAN, NAN
    mean = math.fsum(xs) / n
    if n == 1:
        return mean, NAN, NAN, NAN
    std = math.sqrt(math.fsum((x - mean) ** 2 for x in xs) / (n - 1))
    half = t_quantile((1 + level) / 2, n - 1) * std / math.sqrt(n)
    return mean, std, mean - half, mean + half


# --- the Student t quantile -------------------------------------------------------------------


def _beta_cf(a: float, b: float, x: float) -> float:
    """The continued fraction of I_x(a, b) (modified Lentz, Numerical Recipes 6.4): I_x(a, b) =
    x^a (1 - x)^b / (a B(a, b)) * cf; it converges fast for x < (a + 1) / (a + b + 2)."""

    def guard(v: float) -> float:
        return v if abs(v) > _CF_TINY else _CF_TINY

    c, d = 1.0, 1.0 / guard(1.0 - (a + b) * x / (a + 1.0))
    h = d
    for m in range(1, _CF_MAX_TERMS):
        even = m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m))
        odd = -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))
        for coef in (even, odd):
            d = 1.0 / guard(1.0 + coef * d)
            c = guard(1.0 + coef / c)
            h *= d * c
        if abs(d * c - 1.0) < _CF_EPS:
            return h
    raise ArithmeticError(f"incomplete beta did not converge: a={a}, b={b}, x={x}")


def _betainc(a: float, b: float, x: float, y: float) -> float:
    """The regularized incomplete beta I_x(a, b), with y = 1 - x given (computed by the caller
    without cancellation); I_x(a, b) = 1 - I_y(b, a) on the side where the fraction is slow."""
    if x <= 0.0:
        return 0.0
    if y <= 0.0:
        return 1.0
    log_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                 + a * math.log(x) + b * math.log(y))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_cf(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_cf(b, a, y) / b


def _below_quantile(t: float, df: float, tail: float) -> bool:
    """Whether t >= 0 is below the quantile with upper tail `tail` < 1/2: P(T > t) > tail, with
    P(T > t) = I_{df / (df + t^2)}(df / 2, 1 / 2) / 2; nearer the centre (tail >= 1/4) judged on
    P(|T| < t) = I_{t^2 / (df + t^2)}(1 / 2, df / 2) < 1 - 2 tail instead, which keeps the
    relative precision there."""
    t2 = t * t
    x, y = df / (df + t2), t2 / (df + t2)
    if tail < 0.25:
        return 0.5 * _betainc(df / 2, 0.5, x, y) > tail
    return _betainc(0.5, df / 2, y, x) < 1.0 - 2.0 * tail  # exact: 2 tail in [1/2, 1]


def t_quantile(p: float, df: float) -> float:
    """The Student t quantile t_{p, df}: the t with P(T <= t) = p, for 0 < p < 1 and df > 0.

    P(T > t) = I_{df / (df + t^2)}(df / 2, 1 / 2) / 2 (the regularized incomplete beta by its
    continued fraction), inverted by bisection on t to a relative 1e-13. Accuracy (ours,
    against the closed forms of df = 1, 2 and, at large df, the Cornish-Fisher expansion): a
    relative error below 1e-11 for df <= 1e5 and 1e-12 <= p <= 1 - 1e-12, about 1e-10 at
    df = 1e6 (lgamma's cancellation); t_{1 - p} = -t_p exactly where 1 - p is exact.
    """
    if not (0.0 < p < 1.0 and df > 0):
        raise ValueError(f"t_quantile needs 0 < p < 1 and df > 0, got p={p}, df={df}")
    tail = min(p, 1.0 - p)  # exact for p >= 1/2 (Sterbenz)
    if tail == 0.5:
        return 0.0
    hi = 1.0
    while _below_quantile(hi, df, tail):
        hi *= 2.0
    lo = 0.0
    while hi - lo > _T_RTOL * hi:
        mid = 0.5 * (lo + hi)
        if _below_quantile(mid, df, tail):
            lo = mid
        else:
            hi = mid
    t = 0.5 * (lo + hi)
    return t if p > 0.5 else -t


# --- reading a sweep --------------------------------------------------------------------------


def read_sweep(path: str | os.PathLike) -> dict[str, Any]:
    """sweep.json as a mapping: name, dims [{label, values}], metrics, seeds."""
    return json.loads(Path(path).read_text())


def _columns(header: list[str], path: Path) -> tuple[list[str], list[str]]:
    """(dim labels, metric paths) of a results.csv header."""
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: repeated column names in {header}")
    if _MIDDLE[0] not in header:
        raise ValueError(f"{path}: no column {_MIDDLE[0]!r}")
    mid = header.index(_MIDDLE[0])
    if header[:3] != _HEAD or header[mid:mid + 3] != _MIDDLE or header[-1:] != _TAIL:
        raise ValueError(f"{path}: the header is not key,cell,seed,<dims>,status,error,attempts,"
                         f"<metrics>,content_hash: {header}")
    return header[3:mid], header[mid + 3:-1]


def _metric_value(text: str) -> bool | float | str | None:
    """A metric cell: empty -> None, true/false -> bool, a number -> float, other text kept
    as it is (no statistic counts it)."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return float(text)
    except ValueError:
        return text


def _typed(raw: dict[str, str], dims: list[str], metrics: list[str]) -> dict[str, Any]:
    row: dict[str, Any] = {"key": raw["key"], "cell": int(raw["cell"]), "seed": int(raw["seed"])}
    row.update({d: json.loads(raw[d]) for d in dims})
    row.update(status=raw["status"], error=raw["error"] or None, attempts=int(raw["attempts"]))
    row.update({m: _metric_value(raw[m]) for m in metrics})
    row["content_hash"] = raw["content_hash"] or None
    return row


def read_results(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of results.csv, in file order, keyed by column: int cell, seed and attempts;
    the dims' values JSON-decoded; metrics bool, float or None (empty), text that is not a
    number kept as str; error and content_hash None when empty. A (cell, seed) that repeats is
    an error (a run key may repeat: two cells can resolve to the same scenario)."""
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        dims, metrics = _columns(list(reader.fieldnames or []), path)
        rows = [_typed(raw, dims, metrics) for raw in reader]
    runs = [(r["cell"], r["seed"]) for r in rows]
    if len(set(runs)) != len(runs):
        raise ValueError(f"{path}: a (cell, seed) has more than one row")
    return rows


def read_sweep_dir(sweep_dir: str | os.PathLike) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(sweep.json, results.csv's rows) of a sweep directory, their columns checked to agree."""
    sweep_dir = Path(sweep_dir)
    sweep = read_sweep(sweep_dir / "sweep.json")
    rows = read_results(sweep_dir / "results.csv")
    expected = {*_HEAD, *(d["label"] for d in sweep["dims"]), *_MIDDLE, *sweep["metrics"], *_TAIL}
    if rows and set(rows[0]) != expected:
        raise ValueError(f"{sweep_dir}: results.csv's columns do not match sweep.json's dims "
                         f"and metrics: {sorted(set(rows[0]) ^ expected)}")
    return sweep, rows


# --- per cell ---------------------------------------------------------------------------------


def cells(dims: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """The dims' value combinations in cell order (row-major: the last dim moves fastest)."""
    return list(itertools.product(*(d["values"] for d in dims)))


def runs_by_cell(rows: list[dict[str, Any]], dims: list[dict[str, Any]]) -> list[list[dict]]:
    """The rows of each cell, by cell index, sorted by seed and key; a row's cell index and dim
    values must agree with the grid."""
    combos, labels = cells(dims), [d["label"] for d in dims]
    groups: list[list[dict]] = [[] for _ in combos]
    for row in rows:
        if not 0 <= row["cell"] < len(combos):
            raise ValueError(f"run {row['key']}: cell {row['cell']} is not in the grid")
        if tuple(row[label] for label in labels) != combos[row["cell"]]:
            raise ValueError(f"run {row['key']}: its dim values are not cell {row['cell']}'s")
        groups[row["cell"]].append(row)
    return [sorted(g, key=lambda r: (r["seed"], r["key"])) for g in groups]


def completed(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The completed runs among `runs`."""
    return [r for r in runs if r["status"] == COMPLETED]


def is_value(v: Any) -> bool:
    """Whether a metric's value counts: a bool or a number (not None, not text)."""
    return isinstance(v, bool | int | float)


def values_of(runs: list[dict[str, Any]], metric: str) -> list[bool | float]:
    """The metric's non-null values (bools and numbers) over `runs`, in their order."""
    return [r[metric] for r in runs if is_value(r[metric])]


def metric_kind(rows: list[dict[str, Any]], metric: str) -> str:
    """"proportion" if the metric has values and every non-null one (any status) is a bool,
    else "mean"."""
    values = values_of(rows, metric)
    return "proportion" if values and all(isinstance(v, bool) for v in values) else "mean"


def _summary(values: list[bool | float], kind: str) -> dict[str, Any]:
    """n, mean, std, lo, hi, median of one metric's values in one cell."""
    median = statistics.median(float(v) for v in values) if values else NAN
    if kind == "proportion":
        p, lo, hi = wilson(sum(values), len(values))
        return {"n": len(values), "mean": p, "std": None, "lo": lo, "hi": hi, "median": median}
    mean, std, lo, hi = t_interval(values)
    return {"n": len(values), "mean": mean, "std": std, "lo": lo, "hi": hi, "median": median}


def cell_stats(rows: list[dict[str, Any]], dims: list[dict[str, Any]],
               metrics: list[str]) -> list[dict[str, Any]]:
    """One record per (cell, metric), cells in order, then metrics in order: cell, the dims'
    values by label, metric, kind, n (non-null values of the completed runs), mean, std, lo,
    hi, median, failed_runs (the cell's runs not completed). A proportion's mean is k / n with
    its Wilson interval and no std; a mean has its t interval."""
    labels = [d["label"] for d in dims]
    clash = set(labels) & {"cell", *_STAT_COLUMNS}
    if clash:
        raise ValueError(f"dim labels clash with cells.csv's columns: {sorted(clash)}")
    kinds = {m: metric_kind(rows, m) for m in metrics}
    out = []
    for index, (combo, runs) in enumerate(zip(cells(dims), runs_by_cell(rows, dims), strict=True)):
        failed = len(runs) - len(completed(runs))
        for m in metrics:
            values = values_of(completed(runs), m)
            out.append({"cell": index, **dict(zip(labels, combo, strict=True)), "metric": m,
                        "kind": kinds[m], **_summary(values, kinds[m]), "failed_runs": failed})
    return out


# --- cells.csv --------------------------------------------------------------------------------


def csv_number(v: Any) -> str:
    """A number as cells.csv writes it: repr (exact for floats), empty for None and nan."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return repr(v)


def json_value(v: Any) -> str:
    """A dim value as compact JSON (strings quoted), as results.csv holds it."""
    return json.dumps(v, separators=(",", ":"))


def write_cells_csv(sweep_dir: str | os.PathLike) -> Path:
    """DIR/cells.csv, atomically: cell_stats of the sweep, dim values JSON-encoded."""
    sweep_dir = Path(sweep_dir)
    sweep, rows = read_sweep_dir(sweep_dir)
    labels = [d["label"] for d in sweep["dims"]]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["cell", *labels, *_STAT_COLUMNS])
    for rec in cell_stats(rows, sweep["dims"], sweep["metrics"]):
        writer.writerow([rec["cell"], *(json_value(rec[label]) for label in labels),
                         rec["metric"], rec["kind"],
                         *(csv_number(rec[c]) for c in _STAT_COLUMNS[2:])])
    return write_bytes_atomic(sweep_dir / "cells.csv", buf.getvalue().encode())
