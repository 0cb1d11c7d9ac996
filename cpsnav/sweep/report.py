"""`write_sweep_report(DIR)`: the report of a finished loss sweep.

Input: DIR/sweep.json and DIR/results.csv (cpsnav.sweep.stats). Output: DIR/cells.csv (every
metric per cell), DIR/report/<figure>.png and DIR/report.md (the sweep, its failed runs, a
table per figure, the figure files).

The derived figures of a cell, from its completed runs (each only when its metrics are in
the results; intervals 95%):
- collision_probability: the proportion of runs with `collided`, Wilson interval;
- loss_hold_failure_signed, loss_hold_failure_paper: the loss holds that failed the check,
  pooled: sum of monitor.failed.<check> / sum of monitor.loss_hold_count, Wilson interval on
  those counts (ours: it takes the holds as independent trials; holds of one run are not, so
  the interval is narrower than a run-clustered one);
- first_fail_signed: the median of monitor.shortest_first_fail_s.signed over the runs that
  have one (no interval);
- rms_position_error: per run sqrt(rms_xe^2 + rms_ye^2), its mean with the t interval.

Figures by the dims (ours): one dim, a line over its values (numbers, or positions for other
values) with the interval as a band; two numeric dims, or two non-numeric ones, a heat map
(x: the second dim, y: the first, at evenly spaced positions labelled with the values);
a numeric and a non-numeric dim, a line over the numeric one per value of the other. No
dims, or three and more: tables only. Heat-map colours: probabilities on 0..1 (ours), other
figures over their range; a cell without a value grey, with why: "no data", "no loss hold"
or "no failure".
"""

import json
import math
import os
import re
import statistics
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cpsnav.atomic import write_bytes_atomic
from cpsnav.plotting import plt, save_figure
from cpsnav.sweep.stats import (
    COMPLETED,
    NAN,
    cells,
    completed,
    is_value,
    read_sweep_dir,
    runs_by_cell,
    t_interval,
    values_of,
    wilson,
    write_cells_csv,
)

REPORT_DIR, REPORT_NAME = "report", "report.md"
_SEGMENT = re.compile(r"[^.\[]+(?:\[[^\]]*\])*")
COLLIDED, HOLDS = "collided", "monitor.loss_hold_count"
ERROR_CHARS = 160  # ours: report.md cuts a failed run's error there (results.csv has it all)
FIRST_FAIL = "monitor.shortest_first_fail_s.signed"
RMS_XE, RMS_YE = "tracking.rms_xe", "tracking.rms_ye"


@dataclass(frozen=True)
class Estimate:
    """One derived figure of one cell: the value and its interval (nan: none), n (of what:
    the figure's `counts`), and the text shown for a nan value."""

    value: float
    lo: float = NAN
    hi: float = NAN
    n: int = 0
    missing: str = "no data"


@dataclass(frozen=True)
class Figure:
    """A derived figure: its file name, title, value label, what it is (for report.md), what
    n counts, the metrics it needs, its estimate from a cell's completed runs, whether it is
    a probability (colours on 0..1) and whether it has an interval."""

    name: str
    title: str
    axis: str
    about: str
    counts: str
    metrics: tuple[str, ...]
    estimate: Callable[[list[dict[str, Any]]], Estimate]
    probability: bool = False
    interval: bool = True



def short_label(path: str) -> str:
    """The last two segments of an axis path, for figure axes (report.md has it whole):
    `graph.edges[a.b->c.d].channel.loss[0].loss_rate` -> `loss[0].loss_rate`."""
    return ".".join(_SEGMENT.findall(path)[-2:])

def _collision(runs: list[dict[str, Any]]) -> Estimate:
    values = values_of(runs, COLLIDED)
    if not values:
        return Estimate(NAN)
    p, lo, hi = wilson(sum(bool(v) for v in values), len(values))
    return Estimate(p, lo, hi, len(values))


def _hold_failure(check: str) -> Callable[[list[dict[str, Any]]], Estimate]:
    """The pooled failure rate of `check` over the loss holds of a cell's runs."""
    failed = f"monitor.failed.{check}"

    def estimate(runs: list[dict[str, Any]]) -> Estimate:
        pairs = [(r[failed], r[HOLDS]) for r in runs if is_value(r[failed]) and is_value(r[HOLDS])]
        if not pairs:
            return Estimate(NAN)
        k, n = sum(int(f) for f, _ in pairs), sum(int(h) for _, h in pairs)
        if n == 0:
            return Estimate(NAN, missing="no loss hold")
        p, lo, hi = wilson(k, n)
        return Estimate(p, lo, hi, n)

    return estimate


def _first_fail(runs: list[dict[str, Any]]) -> Estimate:
    values = values_of(runs, FIRST_FAIL)
    if not values:
        return Estimate(NAN, missing="no failure" if runs else "no data")
    return Estimate(statistics.median(values), n=len(values))


def _rms_position(runs: list[dict[str, Any]]) -> Estimate:
    values = [math.hypot(r[RMS_XE], r[RMS_YE]) for r in runs
              if is_value(r[RMS_XE]) and is_value(r[RMS_YE])]
    mean, _, lo, hi = t_interval(values)
    return Estimate(mean, lo, hi, len(values))


def _hold_figure(check: str) -> Figure:
    return Figure(
        f"loss_hold_failure_{check}", f"Loss-hold failure rate ({check} check)",
        f"failure rate ({check})",
        f"Loss holds that failed the {check} check, pooled over the runs: sum of "
        f"`monitor.failed.{check}` / sum of `{HOLDS}`; Wilson interval on those counts (ours: "
        "the holds taken as independent trials, so the interval is optimistic).",
        "loss holds", (f"monitor.failed.{check}", HOLDS), _hold_failure(check), True)


FIGURES = (
    Figure("collision_probability", "Collision probability", "P(collision)",
           f"Proportion of the runs with `{COLLIDED}`; Wilson interval.", "runs", (COLLIDED,),
           _collision, True),
    _hold_figure("signed"),
    _hold_figure("paper"),
    Figure("first_fail_signed", "Shortest first failure (signed check), median",
           "median shortest first fail [s]",
           f"Median of `{FIRST_FAIL}` over the runs that have one (no interval).",
           "runs with a failure", (FIRST_FAIL,), _first_fail, interval=False),
    Figure("rms_position_error", "RMS position tracking error", "RMS position error [m]",
           f"Per run sqrt(`{RMS_XE}`^2 + `{RMS_YE}`^2); mean with the Student t interval.",
           "runs", (RMS_XE, RMS_YE), _rms_position),
)


def derived_estimates(sweep: dict[str, Any], rows: list[dict[str, Any]]
                      ) -> dict[str, list[Estimate]]:
    """Per derived figure whose metrics are in the sweep, its estimate of every cell, in
    cell order."""
    runs = [completed(r) for r in runs_by_cell(rows, sweep["dims"])]
    return {f.name: [f.estimate(r) for r in runs] for f in FIGURES
            if set(f.metrics) <= set(sweep["metrics"])}


# --- values as text ---------------------------------------------------------------------------


def show(value: Any) -> str:
    """A dim value for a person: a string as it is, anything else as compact JSON."""
    return value if isinstance(value, str) else json.dumps(value, separators=(",", ":"))


def _num(x: float, digits: int) -> str:
    return f"{x:.{digits}g}"


def _interval(e: Estimate, digits: int) -> str:
    return "" if math.isnan(e.lo) else f"[{_num(e.lo, digits)}, {_num(e.hi, digits)}]"


def _annotation(e: Estimate) -> str:
    """A heat-map cell's text: value, n and the interval, one line each."""
    if math.isnan(e.value):
        return e.missing
    return f"{_num(e.value, 3)}\nn={e.n}\n{_interval(e, 3)}".rstrip()


# --- figures ----------------------------------------------------------------------------------


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _numeric(dim: dict[str, Any]) -> bool:
    return all(_is_number(v) for v in dim["values"])


def layout(dims: list[dict[str, Any]]) -> str | None:
    """"lines" (one dim), "heatmap" (two dims, both numeric or both not), "grouped" (a
    numeric and a non-numeric dim), or None (no figures)."""
    if len(dims) == 1:
        return "lines"
    if len(dims) == 2:
        return "grouped" if _numeric(dims[0]) != _numeric(dims[1]) else "heatmap"
    return None


def _subtitle(fig: Figure) -> str:
    return "line: value, band: 95% interval" if fig.interval else "line: value"


def _text_colour(image: Any, value: float) -> str:
    """Black or white, whichever reads better on the colour of `value`."""
    if math.isnan(value):
        return "black"
    r, g, b, _ = image.cmap(image.norm(value))
    return "black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white"


def _colour_limits(fig: Figure, grid: np.ndarray) -> tuple[float, float]:
    """0..1 for a probability or an empty grid (ours), else the values' range."""
    if fig.probability or np.isnan(grid).all():
        return 0.0, 1.0
    return float(np.nanmin(grid)), float(np.nanmax(grid))


def _heatmap(fig: Figure, dims: list[dict[str, Any]], estimates: list[Estimate]) -> Any:
    """Rows: the first dim's values (bottom to top), columns: the second's; the figure
    grows with the grid so the text of a cell keeps its size."""
    ys, xs = dims[0]["values"], dims[1]["values"]
    grid = np.array([e.value for e in estimates], dtype=float).reshape(len(ys), len(xs))
    figure, ax = plt.subplots(figsize=(2.5 + 1.4 * len(xs), 1.8 + 0.9 * len(ys)))
    vmin, vmax = _colour_limits(fig, grid)
    cmap = plt.get_cmap("viridis").with_extremes(bad="lightgrey")
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=vmin, vmax=vmax,
                      origin="lower", aspect="auto")
    for i, row in enumerate(grid):
        for j, value in enumerate(row):
            ax.text(j, i, _annotation(estimates[i * len(xs) + j]), ha="center", va="center",
                    fontsize=8, color=_text_colour(image, value))
    ax.set_xticks(range(len(xs)), [show(v) for v in xs])
    ax.set_yticks(range(len(ys)), [show(v) for v in ys])
    interval = ", 95% interval" if fig.interval else ""
    ax.set(xlabel=short_label(dims[1]["label"]), ylabel=short_label(dims[0]["label"]),
           title=f"{fig.title}\n(x: the second dim, y: the first; per cell: value, "
                 f"n = {fig.counts}{interval})")
    figure.colorbar(image, ax=ax, label=fig.axis)
    return figure


def _positions(dim: dict[str, Any]) -> tuple[list[float], list[str] | None]:
    """x of each value: the value itself when all are numbers, else its index (with labels)."""
    if _numeric(dim):
        return [float(v) for v in dim["values"]], None
    return [float(i) for i in range(len(dim["values"]))], [show(v) for v in dim["values"]]


def _draw_line(ax: Any, xs: list[float], estimates: list[Estimate], label: str | None = None
               ) -> None:
    """Markers and a line through the values in x order, the interval as a band; a nan value
    written at the bottom of the axes."""
    order = sorted(range(len(xs)), key=xs.__getitem__)
    x = np.array([xs[i] for i in order])
    v, lo, hi = (np.array([getattr(estimates[i], f) for i in order]) for f in ("value", "lo", "hi"))
    (line,) = ax.plot(x, v, marker="o", label=label)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    for xi, i in zip(x, order, strict=True):
        if math.isnan(estimates[i].value):
            ax.text(xi, 0.02, estimates[i].missing, transform=ax.get_xaxis_transform(),
                    rotation=90, ha="center", va="bottom", fontsize=7, color=line.get_color())


def _span(ax: Any, xs: list[float]) -> None:
    """x limits over every position, with or without a value, 5% to spare."""
    pad = 0.05 * (max(xs) - min(xs)) or 0.5
    ax.set_xlim(min(xs) - pad, max(xs) + pad)


def _lines(fig: Figure, dims: list[dict[str, Any]], estimates: list[Estimate]) -> Any:
    figure, ax = plt.subplots(figsize=(6.4, 4.2))
    xs, ticks = _positions(dims[0])
    _draw_line(ax, xs, estimates)
    _span(ax, xs)
    if ticks:
        ax.set_xticks(xs, ticks)
    ax.set(xlabel=short_label(dims[0]["label"]), ylabel=fig.axis,
           title=f"{fig.title}\n({_subtitle(fig)})")
    ax.grid(alpha=0.3)
    return figure


def _grouped(fig: Figure, dims: list[dict[str, Any]], estimates: list[Estimate]) -> Any:
    """x: the numeric dim; one line per value of the other."""
    k = 0 if not _numeric(dims[0]) else 1  # the non-numeric dim
    n1 = len(dims[1]["values"])
    grid = [estimates[i * n1:(i + 1) * n1] for i in range(len(dims[0]["values"]))]
    by_group = grid if k == 0 else [list(col) for col in zip(*grid, strict=True)]
    xs, _ = _positions(dims[1 - k])
    figure, ax = plt.subplots(figsize=(6.4, 4.2))
    for value, group in zip(dims[k]["values"], by_group, strict=True):
        _draw_line(ax, xs, group, label=show(value))
    _span(ax, xs)
    ax.legend(title=short_label(dims[k]["label"]), fontsize=8)
    ax.set(xlabel=short_label(dims[1 - k]["label"]), ylabel=fig.axis,
           title=f"{fig.title}\n({_subtitle(fig)})")
    ax.grid(alpha=0.3)
    return figure


_DRAW = {"heatmap": _heatmap, "lines": _lines, "grouped": _grouped}


def write_figures(out: Path, dims: list[dict[str, Any]], estimates: dict[str, list[Estimate]]
                  ) -> list[Path]:
    """out/<figure>.png for every derived figure the dims have a layout for; our own files
    of figures not drawn now are removed, so the folder matches report.md."""
    kind = layout(dims)
    paths = []
    for fig in FIGURES:
        path = out / f"{fig.name}.png"
        if kind is None or fig.name not in estimates:
            path.unlink(missing_ok=True)
            continue
        paths.append(save_figure(_DRAW[kind](fig, dims, estimates[fig.name]), path))
    return paths


# --- report.md --------------------------------------------------------------------------------


def _md(text: Any) -> str:
    """Text safe in a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header: list[str], rows: list[list[Any]]) -> list[str]:
    lines = ["| " + " | ".join(_md(h) for h in header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(_md(c) for c in row) + " |" for row in rows]


def _overview(sweep: dict[str, Any], rows: list[dict[str, Any]], n_cells: int) -> list[str]:
    seeds, failed = sweep["seeds"], len(rows) - len(completed(rows))
    lines = ["Dims (the cells are their Cartesian product, row-major: the last dim moves "
             "fastest):", ""]
    lines += [f"- `{d['label']}`: {', '.join(show(v) for v in d['values'])}"
              for d in sweep["dims"]] or ["- none (one cell)"]
    return lines + [
        "", f"Seeds ({len(seeds)}): {', '.join(str(s) for s in seeds)}.", "",
        f"Cells: {n_cells}. Runs: {len(rows)} of {n_cells} cells x {len(seeds)} seeds = "
        f"{n_cells * len(seeds)}; completed {len(rows) - failed}, failed {failed}.", "",
        "Only completed runs count in the figures. Every metric per cell (n, mean, std, "
        "95% interval, median, failed runs): `cells.csv`."]


def _short(text: str | None) -> str:
    text = text or ""
    return text if len(text) <= ERROR_CHARS else text[:ERROR_CHARS - 3] + "..."


def _failed_runs(sweep: dict[str, Any], rows: list[dict[str, Any]]) -> list[str]:
    labels = [d["label"] for d in sweep["dims"]]
    bad = sorted((r for r in rows if r["status"] != COMPLETED),
                 key=lambda r: (r["cell"], r["seed"]))
    lines = [f"## Failed runs ({len(bad)})", ""]
    if not bad:
        return lines + ["None."]
    return lines + _table(["cell", *labels, "seed", "status", "error"],
                          [[r["cell"], *(show(r[lb]) for lb in labels), r["seed"], r["status"],
                            _short(r["error"])] for r in bad])


def _figure_table(fig: Figure, sweep: dict[str, Any], estimates: list[Estimate],
                  combos: list[tuple[Any, ...]]) -> list[str]:
    rows = [[i, *(show(v) for v in combo),
             e.missing if math.isnan(e.value) else _num(e.value, 4), _interval(e, 4), e.n]
            for i, (combo, e) in enumerate(zip(combos, estimates, strict=True))]
    header = ["cell", *(d["label"] for d in sweep["dims"]), "value", "95% interval",
              f"n ({fig.counts})"]
    return [f"## {fig.title}", "", fig.about, "", *_table(header, rows)]


def _not_computed(sweep: dict[str, Any], estimates: dict[str, list[Estimate]]) -> list[str]:
    """The derived figures left out and the metrics they lack; empty when none is."""
    missing = [f for f in FIGURES if f.name not in estimates]
    if not missing:
        return []
    return ["## Not computed", ""] + [
        f"- {f.title}: needs {', '.join(f'`{m}`' for m in f.metrics if m not in sweep['metrics'])}"
        for f in missing]


def _figure_list(sweep: dict[str, Any], figures: list[Path], root: Path) -> list[str]:
    lines = ["## Figures", ""]
    if layout(sweep["dims"]) is None:
        return lines + [f"None: a sweep of {len(sweep['dims'])} dims has tables only (figures "
                        "are drawn for one or two dims)."]
    if not figures:
        return lines + ["None: no derived figure's metrics are in the results."]
    return lines + [f"- [`{p.relative_to(root)}`]({p.relative_to(root)})" for p in figures]


def _markdown(sweep: dict[str, Any], rows: list[dict[str, Any]],
              estimates: dict[str, list[Estimate]], figures: list[Path], root: Path) -> str:
    combos = cells(sweep["dims"])
    sections = [[f"# Sweep `{sweep['name']}`", "", *_overview(sweep, rows, len(combos))],
                _failed_runs(sweep, rows)]
    sections += [_figure_table(f, sweep, estimates[f.name], combos) for f in FIGURES
                 if f.name in estimates]
    sections += [_not_computed(sweep, estimates), _figure_list(sweep, figures, root)]
    return "\n\n".join("\n".join(s) for s in sections if s) + "\n"


def write_sweep_report(sweep_dir: str | os.PathLike) -> list[Path]:
    """DIR/cells.csv, DIR/report/<figure>.png and DIR/report.md of a finished sweep; their
    paths, in that order."""
    root = Path(sweep_dir)
    cells_csv = write_cells_csv(root)
    sweep, rows = read_sweep_dir(root)
    estimates = derived_estimates(sweep, rows)
    figures = write_figures(root / REPORT_DIR, sweep["dims"], estimates)
    text = _markdown(sweep, rows, estimates, figures, root)
    return [cells_csv, *figures, write_bytes_atomic(root / REPORT_NAME, text.encode())]
