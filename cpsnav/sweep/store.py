"""A sweep's folder: content-addressed runs and the results table.

DIR/sweep.json: what was swept (cpsnav.sweep.plan.Plan.describe). DIR/runs/<key>/: one
run (config.json, summary.json, outcome.json, run.mcap if kept); a run is done when its
outcome.json exists, so a sweep run again skips it. DIR/results.csv: one row per run,
`key, cell, seed, <one column per dim>, status, error, attempts, <one column per metric>,
content_hash`, appended as each run finishes and rewritten in (cell, seed) order (the runs'
order in the plan) at the end, so the table is the same whatever the worker count,
executor, order or resumes.
Values: JSON for the dims, true/false for booleans, empty for null; failed runs leave
their metrics empty.
"""

import csv
import io
import json
from pathlib import Path
from typing import Any

from cpsnav.atomic import write_bytes_atomic, write_json_atomic
from cpsnav.record.summary_paths import value_at
from cpsnav.rundir import CONFIG_NAME, OUTCOME_NAME, SUMMARY_NAME
from cpsnav.sweep.plan import Plan, Run

RESULTS_NAME = "results.csv"


def _cell_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


class SweepStore:
    """The folder of one sweep and its plan."""

    def __init__(self, root: str | Path, plan: Plan):
        self.root, self.plan = Path(root), plan
        self.header = ["key", "cell", "seed", *(d.label for d in plan.dims), "status",
                       "error", "attempts", *plan.metrics, "content_hash"]

    def run_dir(self, run: Run) -> Path:
        return self.root / "runs" / run.key

    def prepare(self, run: Run) -> Path:
        """The run's folder with its resolved scenario (config.json); the config's path."""
        path = self.run_dir(run) / CONFIG_NAME
        if not path.exists():
            write_bytes_atomic(path, run.config.model_dump_json(by_alias=True).encode())
        return path

    def outcome(self, run: Run) -> dict | None:
        path = self.run_dir(run) / OUTCOME_NAME
        return json.loads(path.read_text()) if path.exists() else None

    def row(self, run: Run, outcome: dict) -> list[str]:
        """The results row of a finished run."""
        summary = {}
        if outcome["status"] == "completed":
            summary = json.loads((self.run_dir(run) / SUMMARY_NAME).read_text())
        values = self.plan.cell_values(run.cell)
        metrics = [_cell_text(value_at(summary, m)) if summary else "" for m in self.plan.metrics]
        return [run.key, str(run.cell), str(run.seed),
                *(json.dumps(values[d.label]) for d in self.plan.dims), outcome["status"],
                outcome.get("error") or "", str(outcome["attempts"]), *metrics,
                summary.get("content_hash", "")]

    def start(self, done: dict[int, list[str]]) -> None:
        """sweep.json, and results.csv with the rows of the runs already done."""
        write_json_atomic(self.root / "sweep.json", self.plan.describe())
        self._write(self._sorted(done))

    def append(self, row: list[str]) -> None:
        """One finished run's row at the end of results.csv."""
        with open(self.root / RESULTS_NAME, "a", newline="") as f:
            csv.writer(f, lineterminator="\n").writerow(row)

    def finish(self, done: dict[int, list[str]]) -> None:
        """results.csv rewritten in (cell, seed) order."""
        self._write(self._sorted(done))

    @staticmethod
    def _sorted(done: dict[int, list[str]]) -> list[list[str]]:
        """The rows by their run's index in the plan: (cell, seed) order."""
        return [done[i] for i in sorted(done)]

    def _write(self, rows: list[list[str]]) -> None:
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.header)
        writer.writerows(rows)
        write_bytes_atomic(self.root / RESULTS_NAME, buf.getvalue().encode())
