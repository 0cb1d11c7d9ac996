"""The sweep's statistics and report: Wilson and t intervals by hand, the t quantile against
tables and closed forms, cells.csv and the derived figures of hand-written sweep folders, the
figures of each layout, and outputs that do not depend on the order of results.csv's rows."""

import csv
import json
import math
import random
from pathlib import Path

import pytest

from cpsnav.sweep.report import derived_estimates, layout, write_sweep_report
from cpsnav.sweep.stats import (
    cell_stats,
    read_results,
    read_sweep_dir,
    t_interval,
    t_quantile,
    wilson,
)

PNG = b"\x89PNG\r\n\x1a\n"
LINK = "links[controller.cmd->plant.cmd].max_burst"
METRICS = ["collided", "min_clearance_m", "monitor.loss_hold_count", "monitor.failed.paper",
           "monitor.failed.signed", "monitor.shortest_first_fail_s.signed", "tracking.rms_xe",
           "tracking.rms_ye", LINK]
FIGURES = ["collision_probability", "loss_hold_failure_signed", "loss_hold_failure_paper",
           "first_fail_signed", "rms_position_error"]
T_975 = {1: 12.706, 2: 4.303, 4: 2.776, 10: 2.228, 30: 2.042, 100: 1.984}  # printed tables


# --- intervals by hand ------------------------------------------------------------------------


def test_wilson_by_hand():
    # (p + z^2/2n -/+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), z = 1.959964, z^2 = 3.841459.
    # k=3, n=10: p = 0.3, 1 + z^2/n = 1.3841459, centre = (0.3 + 0.1920730) / 1.3841459
    # = 0.355507; half = (1.959964 / 1.3841459) sqrt(0.021 + 0.0096036) = 1.416009 * 0.174939
    # = 0.247717; [0.107790, 0.603224].
    assert wilson(3, 10) == pytest.approx((0.3, 0.1078, 0.6032), abs=1e-4)
    # k=0: centre = half, so lo = 0 and hi = 2 centre = (z^2/n) / (1 + z^2/n) = z^2 / (n + z^2)
    # = 3.841459 / 23.841459 = 0.161125; k=n by symmetry: lo = n / (n + z^2) = 0.838875.
    assert wilson(0, 20) == pytest.approx((0.0, 0.0, 0.161125), abs=1e-6)
    assert wilson(20, 20) == pytest.approx((1.0, 0.838875, 1.0), abs=1e-6)
    assert all(math.isnan(x) for x in wilson(0, 0))
    with pytest.raises(ValueError):
        wilson(3, 2)


def test_t_interval_by_hand():
    # mean 2.5; s^2 = (2.25 + 0.25 + 0.25 + 2.25) / 3 = 5/3, s = 1.290994; half-width
    # t_{0.975,3} s / sqrt(4) = 3.182446 * 1.290994 / 2 = 2.054260.
    mean, std, lo, hi = t_interval([1, 2, 3, 4])
    assert (mean, std) == pytest.approx((2.5, 1.2910), abs=1e-4)
    assert (lo, hi) == pytest.approx((2.5 - 2.054260, 2.5 + 2.054260), abs=1e-6)
    one = t_interval([7.0])
    assert one[0] == 7.0 and all(math.isnan(x) for x in one[1:])
    assert all(math.isnan(x) for x in t_interval([]))


@pytest.mark.parametrize("df", sorted(T_975))
def test_t_quantile_against_the_tables(df):
    assert t_quantile(0.975, df) == pytest.approx(T_975[df], abs=1e-3)


def test_t_quantile_against_closed_forms():
    assert t_quantile(0.975, 3) == pytest.approx(3.182446, abs=1e-6)

    def cauchy(p):  # df = 1: tan(pi (p - 1/2)), written where it is well conditioned
        if abs(p - 0.5) < 0.25:
            return math.tan(math.pi * (p - 0.5))
        return 1 / math.tan(math.pi * (1 - p)) if p > 0.5 else -1 / math.tan(math.pi * p)

    for p in (1e-12, 0.01, 0.3, 0.5 + 1e-9, 0.6, 0.75, 0.9, 0.975, 0.9999, 1 - 1e-12):
        assert t_quantile(p, 1) == pytest.approx(cauchy(p), rel=1e-12)
        assert t_quantile(p, 2) == pytest.approx((2 * p - 1) / math.sqrt(2 * p * (1 - p)),
                                                 rel=1e-12)
        if p > 0.5:  # where 1 - p is exact
            assert t_quantile(1 - p, 7) == -t_quantile(p, 7)
    assert t_quantile(0.5, 5) == 0.0
    # large df: the Cornish-Fisher expansion z + (z^3 + z) / 4df + (5z^5 + 16z^3 + 3z) / 96df^2
    z, df = 1.959963984540054, 1e4
    assert t_quantile(0.975, df) == pytest.approx(
        z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2), rel=1e-11)
    for p, df in ((0.0, 3), (1.0, 3), (0.9, 0)):
        with pytest.raises(ValueError):
            t_quantile(p, df)


# --- hand-written sweep folders ---------------------------------------------------------------


def write_dir(root: Path, dims: list[dict], metrics: list[str], seeds: list[int],
              runs: list[tuple]) -> Path:
    """sweep.json and results.csv; a run is (cell, seed, status, error, *metric texts), its
    dim values those of its cell."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "sweep.json").write_text(json.dumps(
        {"name": root.name, "dims": dims, "metrics": metrics, "seeds": seeds}))
    sizes = [len(d["values"]) for d in dims]
    with (root / "results.csv").open("w", newline="") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow(["key", "cell", "seed", *(d["label"] for d in dims), "status", "error",
                      "attempts", *metrics, "content_hash"])
        for cell, seed, status, error, *values in runs:
            index, rest = [], cell
            for size in reversed(sizes):  # row-major: the last dim moves fastest
                index.insert(0, rest % size)
                rest //= size
            done = status == "completed"
            out.writerow([f"k{cell}-{seed}", cell, seed,
                          *(json.dumps(d["values"][i]) for d, i in zip(dims, index, strict=True)),
                          status, error, 1 if done else 2, *values,
                          f"hash{cell}{seed}" if done else ""])
    return root


GRID = [{"label": "loss.p", "values": [0.0, 0.2]}, {"label": "loss.burst", "values": [1, 4]}]
# cell, seed, status, error, then METRICS: collided, min_clearance_m, loss holds, failed.paper,
# failed.signed, shortest first fail (signed), rms_xe, rms_ye, max_burst
GRID_RUNS = [
    (0, 1, "completed", "", "false", "0.5", "0", "0", "0", "", "0.3", "0.4", "0"),
    (0, 2, "completed", "", "false", "0.7", "0", "0", "0", "", "0.6", "0.8", "0"),
    (0, 3, "completed", "", "false", "0.9", "0", "0", "0", "", "0.9", "1.2", "0"),
    (1, 1, "completed", "", "true", "0.0", "4", "0", "1", "0.6", "0.1", "0.1", "4"),
    (1, 2, "completed", "", "false", "0.2", "2", "1", "1", "0.5", "0.1", "0.2", "3"),
    (1, 3, "completed", "", "false", "0.3", "0", "0", "0", "", "0.2", "0.1", "0"),
    (2, 1, "completed", "", "true", "0.0", "3", "0", "3", "0.4", "0.2", "0.2", "2"),
    (2, 2, "completed", "", "false", "0.4", "3", "0", "0", "", "0.2", "0.3", "1"),
    (2, 3, "completed", "", "true", "0.0", "3", "0", "3", "0.2", "0.3", "0.2", "2"),
    (3, 1, "completed", "", "true", "0.0", "5", "2", "5", "0.1", "0.5", "0.5", "6"),
    (3, 2, "timeout", "wall clock | exceeded 60 s", "", "", "", "", "", "", "", "", ""),
    (3, 3, "completed", "", "true", "0.0", "5", "1", "4", "0.3", "0.4", "0.6", "5"),
]


@pytest.fixture
def grid_dir(tmp_path) -> Path:
    return write_dir(tmp_path / "grid", GRID, METRICS, [1, 2, 3], GRID_RUNS)


def cells_csv(root: Path) -> dict[tuple[int, str], dict[str, str]]:
    with (root / "cells.csv").open(newline="") as f:
        return {(int(r["cell"]), r["metric"]): r for r in csv.DictReader(f)}


def test_results_are_read_with_types(grid_dir):
    rows = read_results(grid_dir / "results.csv")
    first, failed = rows[0], rows[10]
    assert (first["cell"], first["seed"], first["attempts"]) == (0, 1, 1)
    assert (first["loss.p"], first["loss.burst"]) == (0.0, 1)
    assert first["collided"] is False and first["monitor.loss_hold_count"] == 0.0
    assert first["monitor.shortest_first_fail_s.signed"] is None and first["error"] is None
    assert failed["status"] == "timeout" and failed["error"] == "wall clock | exceeded 60 s"
    assert failed["collided"] is None and failed["content_hash"] is None


def test_cells_csv_by_hand(grid_dir):
    write_sweep_report(grid_dir)
    cells = cells_csv(grid_dir)
    assert len(cells) == 4 * len(METRICS)
    # cell 0, clearance 0.5, 0.7, 0.9: mean 0.7, s = 0.2, half = t_{0.975,2} 0.2 / sqrt(3)
    # = 4.302653 * 0.2 / 1.732051 = 0.496828
    c = cells[0, "min_clearance_m"]
    assert (c["kind"], c["n"], c["loss.p"], c["loss.burst"]) == ("mean", "3", "0.0", "1")
    assert [float(c[k]) for k in ("mean", "std", "lo", "hi", "median")] == pytest.approx(
        [0.7, 0.2, 0.203172, 1.196828, 0.7], abs=1e-6)
    # cell 2 collided 2 of 3: 1 + z^2/3 = 2.280486, centre = (2/3 + 0.640243) / 2.280486
    # = 0.573084, half = (1.959964 / 2.280486) sqrt(2/27 + 0.106707) = 0.859450 * 0.425184
    # = 0.365424: [0.207660, 0.938508]
    c = cells[2, "collided"]
    assert (c["kind"], c["n"], c["std"], c["median"]) == ("proportion", "3", "", "1.0")
    assert [float(c[k]) for k in ("mean", "lo", "hi")] == pytest.approx(
        [2 / 3, 0.207660, 0.938508], abs=1e-6)
    # cell 3: seed 2 timed out, so two values, one failed run
    c = cells[3, "min_clearance_m"]
    assert (c["n"], c["failed_runs"], c["mean"], c["lo"]) == ("2", "1", "0.0", "0.0")
    assert cells[2, "min_clearance_m"]["failed_runs"] == "0"
    assert cells[0, "monitor.shortest_first_fail_s.signed"]["n"] == "0"
    assert cells[0, "monitor.shortest_first_fail_s.signed"]["mean"] == ""


def test_derived_figures_by_hand(grid_dir):
    sweep, rows = read_sweep_dir(grid_dir)
    est = derived_estimates(sweep, rows)
    assert list(est) == FIGURES
    # cell 1, signed: holds 4 + 2 + 0 = 6, failed 1 + 1 + 0 = 2: 1/3; Wilson: 1 + z^2/6
    # = 1.640243, centre = (1/3 + 0.320122) / 1.640243 = 0.398389, half = (1.959964 /
    # 1.640243) sqrt(1/27 + 0.026677) = 1.194923 * 0.252416 = 0.301618: [0.096771, 0.700007]
    signed = est["loss_hold_failure_signed"][1]
    assert (signed.value, signed.lo, signed.hi, signed.n) == pytest.approx(
        (1 / 3, 0.096771, 0.700007, 6), abs=1e-6)
    assert est["loss_hold_failure_paper"][1].value == pytest.approx(1 / 6)
    # cell 3 pools its two completed runs only: (5 + 4) / (5 + 5), paper (2 + 1) / 10
    assert est["loss_hold_failure_signed"][3].value == pytest.approx(0.9)
    assert est["loss_hold_failure_signed"][3].n == 10
    assert est["loss_hold_failure_paper"][3].value == pytest.approx(0.3)
    assert math.isnan(est["loss_hold_failure_signed"][0].value)
    assert est["loss_hold_failure_signed"][0].missing == "no loss hold"
    first = est["first_fail_signed"]
    assert (first[2].value, first[2].n) == (pytest.approx(0.3), 2)  # median of 0.4, 0.2
    assert first[0].missing == "no failure"
    # cell 0: sqrt(xe^2 + ye^2) = 0.5, 1.0, 1.5: mean 1, s = 0.5, half = 4.302653 * 0.5 / sqrt 3
    rms = est["rms_position_error"][0]
    assert (rms.value, rms.lo, rms.hi, rms.n) == pytest.approx(
        (1.0, 1 - 1.242068, 1 + 1.242068, 3), abs=1e-6)
    assert est["collision_probability"][3].value == 1.0


def test_grid_report(grid_dir):
    paths = write_sweep_report(grid_dir)
    report = grid_dir / "report"
    assert paths == [grid_dir / "cells.csv", *(report / f"{f}.png" for f in FIGURES),
                     grid_dir / "report.md"]
    assert layout(GRID) == "heatmap"
    assert all(p.read_bytes().startswith(PNG) for p in paths[1:-1])
    text = (grid_dir / "report.md").read_text()
    assert "## Failed runs (1)" in text
    assert "| 3 | 0.2 | 4 | 2 | timeout | wall clock \\| exceeded 60 s |" in text
    assert "completed 11, failed 1" in text
    assert "| 1 | 0.0 | 4 | 0.3333 | [0.09677, 0.7] | 6 |" in text  # cell 1, signed
    # cell 0, no collision in 3: hi = z^2 / (3 + z^2) = 3.841459 / 6.841459 = 0.561497
    assert "| 0 | 0.0 | 1 | 0 | [0, 0.5615] | 3 |" in text
    assert "no loss hold" in text and "report/collision_probability.png" in text


def test_outputs_do_not_depend_on_the_order_of_the_rows(grid_dir, tmp_path):
    def outputs(root: Path) -> dict[str, bytes]:
        return {p.relative_to(root).as_posix(): p.read_bytes() for p in write_sweep_report(root)}

    shuffled = list(GRID_RUNS)
    random.Random(3).shuffle(shuffled)
    other = write_dir(tmp_path / "grid2", GRID, METRICS, [1, 2, 3], shuffled)
    sweep_json = json.loads((grid_dir / "sweep.json").read_text())
    (other / "sweep.json").write_text(json.dumps(sweep_json))  # the same name
    assert (other / "results.csv").read_bytes() != (grid_dir / "results.csv").read_bytes()
    assert outputs(other) == outputs(grid_dir)


# --- the other layouts ------------------------------------------------------------------------


@pytest.mark.parametrize("values", [[0.0, 0.3, 0.1], ["gilbert", "bernoulli"]],
                         ids=["numbers", "strings"])
def test_one_dim_draws_lines_of_the_figures_it_has_metrics_for(tmp_path, values):
    dims = [{"label": "loss.model", "values": values}]
    metrics = ["collided", "tracking.rms_xe", "tracking.rms_ye"]
    runs = [(c, s, "completed", "", "true" if (c + s) % 2 else "false", f"0.{c + s}", "0.1")
            for c in range(len(values)) for s in (1, 2)]
    runs[0] = (0, 1, "failed", "plant diverged", "", "", "")
    root = write_dir(tmp_path / "one", dims, metrics, [1, 2], runs)
    paths = write_sweep_report(root)
    assert layout(dims) == "lines"
    assert [p.name for p in paths] == ["cells.csv", "collision_probability.png",
                                       "rms_position_error.png", "report.md"]
    assert all(p.read_bytes().startswith(PNG) for p in paths[1:-1])
    text = (root / "report.md").read_text()
    assert f"| 0 | {values[0]} | " in text
    assert "plant diverged" in text and "## Not computed" in text
    assert "- Loss-hold failure rate (signed check): needs `monitor.failed.signed`" in text
    assert cells_csv(root)[0, "collided"]["n"] == "1"


@pytest.mark.parametrize("first", ["controller", "loss.p"])
def test_numeric_by_categorical_draws_grouped_lines(tmp_path, first):
    controllers = {"label": "controller", "values": ["switching_smc", "kanayama", "yang_kim"]}
    loss = {"label": "loss.p", "values": [0.0, 0.1, 0.2]}
    dims = [controllers, loss] if first == "controller" else [loss, controllers]
    runs = [(c, s, "completed", "", "true" if c % 2 else "false", "0.5", str(c), str(c // 2),
             str(c // 3), str(0.1 * s) if c % 2 else "", "0.3", "0.4", "1")
            for c in range(9) for s in (1, 2)]
    root = write_dir(tmp_path / f"by_{first}", dims, METRICS, [1, 2], runs)
    paths = write_sweep_report(root)
    assert layout(dims) == "grouped"
    assert [p.stem for p in paths[1:-1]] == FIGURES
    assert all(p.read_bytes().startswith(PNG) for p in paths[1:-1])
    text = (root / "report.md").read_text()
    assert "## Failed runs (0)" in text and "yang_kim" in text


@pytest.mark.parametrize("dims", [[], [{"label": "a", "values": [1]},
                                       {"label": "b", "values": ["x"]},
                                       {"label": "c", "values": [[1, 2], {"k": 3}]}]],
                         ids=["no-dims", "three-dims"])
def test_no_figures_for_zero_or_three_dims(tmp_path, dims):
    n_cells = math.prod(len(d["values"]) for d in dims)
    runs = [(c, 1, "completed", "", "false", "0.5", "0", "0", "0", "", "0.3", "0.4", "0")
            for c in range(n_cells)]
    root = write_dir(tmp_path / "flat", dims, METRICS, [1], runs)
    stale = root / "report" / "collision_probability.png"
    stale.parent.mkdir()
    stale.write_bytes(PNG)
    paths = write_sweep_report(root)
    assert [p.name for p in paths] == ["cells.csv", "report.md"] and not stale.exists()
    text = (root / "report.md").read_text()
    assert f"None: a sweep of {len(dims)} dims has tables only" in text
    assert "## Collision probability" in text
    if dims:
        assert '{"k":3}' in text and cells_csv(root)[1, "collided"]["c"] == '{"k":3}'


def test_cell_stats_checks_rows_against_the_grid():
    dims = [{"label": "p", "values": [0.0, 0.1]}]
    row = {"key": "k", "cell": 1, "seed": 1, "p": 0.0, "status": "completed", "x": 1.0}
    with pytest.raises(ValueError, match="not cell 1's"):
        cell_stats([row], dims, ["x"])
    with pytest.raises(ValueError, match="not in the grid"):
        cell_stats([{**row, "cell": 2}], dims, ["x"])
