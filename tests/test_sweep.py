"""Sweeps: the same table whatever the workers, the executor, a kill -9 and a resume; a
failing or hanging run recorded, retried and never dropped; a bad sweep file refused
before anything runs."""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from cpsnav.cli import main
from cpsnav.sweep.plan import plan_sweep
from cpsnav.sweep.run import run_sweep

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
CMD = "graph.edges[controller.cmd->plant.cmd].channel"
GRID = {  # 2 x 2 cells x 3 seeds, 2 s each
    "scenario": str(FIG20),
    "set": ["run.duration_s=2.0"],
    "grid": {f"{CMD}.loss": [[], [{"kind": "bernoulli", "p": 0.3}]],
             "controller.k1": [3.0, 5.0]},
    "seeds": 3,
    "seed": 1,
}


def write(tmp_path: Path, data: dict, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The grid with two local workers."""
    tmp = tmp_path_factory.mktemp("sweep")
    out = tmp / "two"
    result = run_sweep(write(tmp, GRID), out, workers=2, progress=False)
    return tmp, out, result


def test_grid_runs_every_cell_and_seed_with_common_seeds(reference):
    _, out, result = reference
    table = rows(out)
    assert result.ran == 12 and not result.failed
    assert [(r["cell"], r["seed"]) for r in table] == [
        (str(c), str(s)) for c in range(4) for s in (1, 2, 3)]
    assert all(r["status"] == "completed" and r["attempts"] == "1" for r in table)
    lossy = [r for r in table if r[f"{CMD}.loss"] != "[]"]
    assert len(lossy) == 6
    assert all(float(r["links[controller.cmd->plant.cmd].loss_rate"]) > 0 for r in lossy)
    assert len({r["content_hash"] for r in table}) == 12  # every run differs
    assert (out / "sweep.json").exists()
    assert not list(out.glob("runs/*/run.mcap"))  # --keep failures: none kept
    modes = {json.loads(p.read_text())["recording"]["mode"]
             for p in out.glob("runs/*/config.json")}
    assert modes == {"summary"}  # a run that completes at once never encodes a frame for run.mcap


def test_one_worker_and_dask_give_the_same_table(reference):
    tmp, out, _ = reference
    one = tmp / "one"
    run_sweep(tmp / "sweep.yaml", one, workers=1, progress=False)
    assert (one / "results.csv").read_bytes() == (out / "results.csv").read_bytes()
    dask = tmp / "dask"
    run_sweep(tmp / "sweep.yaml", dask, workers=2, executor="dask", progress=False)
    assert (dask / "results.csv").read_bytes() == (out / "results.csv").read_bytes()


def test_a_second_run_resumes_and_runs_nothing(reference):
    tmp, out, _ = reference
    before = (out / "results.csv").read_bytes()
    again = run_sweep(tmp / "sweep.yaml", out, workers=2, progress=False)
    assert again.ran == 0 and (out / "results.csv").read_bytes() == before


SHM = Path("/dev/shm")


def _semaphores() -> set[str]:
    """The names of the multiprocessing semaphores in /dev/shm."""
    return {p.name for p in SHM.glob("sem.mp-*")}


def _session_processes(sid: int, grace_s: float = 5.0) -> list[int]:
    """The live processes of session `sid` (the sweep command's and its pool's) once none is
    left or `grace_s` has passed (multiprocessing's resource tracker ends a moment after
    the command that started it)."""
    deadline = time.monotonic() + grace_s
    while True:
        pids = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:  # gone meanwhile
                continue
            if int(fields[3]) == sid and fields[0] != "Z":
                pids.append(int(stat.parent.name))
        if not pids or time.monotonic() > deadline:
            return pids
        time.sleep(0.1)


def _cut_by_signal(tmp_path, sig: int, at_runs: int, group: bool = True
                   ) -> tuple[Path, Path, Path, int, int, list[int]]:
    """The 4 s sweep run whole (2 workers), then from the CLI with `sig` sent to its process
    group (or, not `group`, to the command's process alone) once `at_runs` runs have
    finished: (sweep file, whole folder, cut folder, runs finished at the signal, the
    command's exit status, the processes of its session left at its exit)."""
    sweep = write(tmp_path, dict(GRID, set=["run.duration_s=4.0"]))  # the signal lands mid-sweep
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    run_sweep(sweep, whole, workers=2, progress=False)
    command = [sys.executable, "-m", "cpsnav.cli", "sweep", str(sweep), "--out", str(cut),
               "--workers", "2"]
    semaphores = _semaphores()
    proc = subprocess.Popen(command, cwd=ROOT, start_new_session=True,
                            stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while (at_signal := len(list(cut.glob("runs/*/outcome.json")))) < at_runs:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        (os.killpg if group else os.kill)(proc.pid, sig)
        status = proc.wait(60)
        left = _session_processes(proc.pid)
    finally:
        # whatever is left of the sweep's group (its pool's workers outlive a parent that
        # died without ending them), also when the test fails
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
        if sig == signal.SIGKILL:  # it took the pool's resource tracker: its semaphores stay
            for name in _semaphores() - semaphores:
                (SHM / name).unlink(missing_ok=True)
    return sweep, whole, cut, at_signal, status, left


def test_killed_with_sigkill_and_resumed_equals_the_uninterrupted_sweep(tmp_path):
    sweep, whole, cut, _, _, _ = _cut_by_signal(tmp_path, signal.SIGKILL, 3)
    finished = len(list(cut.glob("runs/*/outcome.json")))
    assert 3 <= finished < 12
    time.sleep(1.0)  # the runs' child processes see their worker gone and end
    resumed = run_sweep(sweep, cut, workers=2, progress=False)
    assert resumed.ran == 12 - finished
    assert (cut / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()


def test_ctrl_c_runs_no_further_run_and_a_resume_completes_the_table(tmp_path):
    """SIGINT to the sweep's process group (a terminal's Ctrl-C): exit 130 with every
    finished run kept; the runs no worker had taken are not run; the same command then
    runs only the rest, and the table is the uninterrupted one."""
    sweep, whole, cut, at_signal, status, _ = _cut_by_signal(tmp_path, signal.SIGINT, 1)
    assert status == 130
    finished = len(list(cut.glob("runs/*/outcome.json")))
    # at most the 2 runs in progress and the 3 a local pool had queued (workers + 1,
    # concurrent.futures) finish after the signal; without the cancel every run but the
    # 2 interrupted ones would
    assert at_signal <= finished <= at_signal + 5 < 10
    resumed = run_sweep(sweep, cut, workers=2, progress=False)
    assert resumed.ran == 12 - finished and not resumed.failed
    assert (cut / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()


def test_sigterm_to_the_sweep_alone_ends_it_as_ctrl_c_does(tmp_path):
    """SIGTERM to the sweep's own process only (`kill PID`, a container's stop): exit 130
    once the runs in progress end (no run no worker had taken starts), the pool gone with
    it, results.csv written (rows of the whole table), and a resume completes the table."""
    sweep, whole, cut, at_signal, status, left = _cut_by_signal(tmp_path, signal.SIGTERM, 1,
                                                                group=False)
    assert status == 130 and left == []
    finished = len(list(cut.glob("runs/*/outcome.json")))
    assert at_signal <= finished <= at_signal + 5 < 10
    rows, whole_rows = ((d / "results.csv").read_text().splitlines() for d in (cut, whole))
    assert rows[0] == whole_rows[0] and len(rows) <= 1 + finished and set(rows) <= set(whole_rows)
    resumed = run_sweep(sweep, cut, workers=2, progress=False)
    assert resumed.ran == 12 - finished and not resumed.failed
    assert (cut / "results.csv").read_bytes() == (whole / "results.csv").read_bytes()


LAWS = '''
import time


class Law:
    """Zero commands; raises or hangs when told to."""

    def __init__(self, mode: str = "fine"):
        self.mode = mode

    def command(self, xe, ye, te, vd, wd):
        if self.mode == "raise":
            raise RuntimeError("boom")
        if self.mode == "hang":
            time.sleep(60)
        return 0.0, 0.0
'''


def test_failing_and_hanging_runs_are_recorded_retried_and_the_sweep_completes(
        tmp_path, monkeypatch, capsys):
    (tmp_path / "sweeplaws.py").write_text(LAWS)
    monkeypatch.chdir(tmp_path)  # the law is imported from the working folder
    data = {"scenario": str(FIG20), "set": ["run.duration_s=1.0", "controller.law=sweeplaws:Law"],
            "grid": {"controller.params": [{"mode": "fine"}, {"mode": "raise"},
                                           {"mode": "hang"}]},
            "seeds": [4]}
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, data)), "--out", str(out), "--workers", "2",
                 "--timeout", "3"]) == 1
    fine, boom, hang = rows(out)
    assert (fine["status"], fine["attempts"]) == ("completed", "1")
    assert (boom["status"], boom["attempts"]) == ("aborted", "2") and "boom" in boom["error"]
    assert (hang["status"], hang["attempts"]) == ("timeout", "2")
    assert boom["collided"] == "" and hang["content_hash"] == ""
    err = capsys.readouterr().err
    assert "failed: cell 1 seed 4" in err and "failed: cell 2 seed 4" in err
    assert len(list(out.glob("runs/*/run.mcap"))) == 2  # --keep failures
    boom_config = json.loads((out / "runs" / boom["key"] / "config.json").read_text())
    assert boom_config["recording"]["mode"] == "full"  # the retry records in full
    leftovers = subprocess.run(["pgrep", "-f", "cpsnav.sweep.child"], capture_output=True,
                               text=True).stdout.split()
    assert not [p for p in leftovers if Path(f"/proc/{p}/cwd").resolve() == tmp_path]


@pytest.mark.parametrize("change, where", [
    ({"grid": {"controller.k9": [1.0]}}, "controller"),
    ({"grid": {"controller.k1": [1.0, -2.0]}}, "cell 1 (controller.k1=-2.0)"),
    ({"zip": {"controller.k2": [1.0, 2.0], "controller.rate_hz": [1.0]}},
     "zip: Value error, zip axes must have equal lengths"),
    ({"zip": {"controller.k1": [1.0, 3.0]}}, "an axis is in grid and zip: ['controller.k1']"),
    ({"metrics": ["monitor.failed.sined"]}, "metrics: summary path monitor.failed.sined"),
    ({"seeds": 0}, "seeds"),
    ({"grid": {"controller.k1": {"start": 0, "stop": 1, "num": 3, "scale": "log"}}}, "log"),
    ({"colour": "red"}, "colour"),
])
def test_a_bad_sweep_file_is_refused_before_any_run(tmp_path, capsys, change, where):
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, {**GRID, **change})), "--out", str(out)]) == 2
    assert where in capsys.readouterr().err
    assert not out.exists()


def test_ranges_zip_and_seed_lists_expand_as_documented(tmp_path):
    data = {"scenario": str(FIG20),
            "grid": {"controller.k1": {"start": 1.0, "stop": 100.0, "num": 3, "scale": "log"}},
            "zip": {"controller.k2": [1.0, 2.0], "controller.rate_hz": [10.0, 20.0]},
            "seeds": [7, 3]}
    plan = plan_sweep(write(tmp_path, data))
    assert [d.label for d in plan.dims] == ["controller.k1", "controller.k2"]
    assert [dict(c)["controller.k1"] for c in plan.cells[::2]] == pytest.approx([1, 10, 100])
    assert [(dict(c)["controller.k2"], dict(c)["controller.rate_hz"]) for c in plan.cells[:2]] \
        == [(1.0, 10.0), (2.0, 20.0)]
    assert [(r.cell, r.seed) for r in plan.runs[:4]] == [(0, 7), (0, 3), (1, 7), (1, 3)]
    assert plan.runs[0].config.run.seed == 7 and plan.runs[0].config.controller.k1 == 1.0


def test_sweep_schema_is_printed(capsys):
    assert main(["config", "schema", "--sweep"]) == 0
    assert '"grid"' in capsys.readouterr().out


def test_sweep_report_command_redraws_the_report(reference, capsys):
    _, out, _ = reference
    assert main(["sweep", "report", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    assert str(out / "cells.csv") in printed and str(out / "report.md") in printed
    assert (out / "report" / "collision_probability.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["sweep", "report"]) == 2


@pytest.mark.parametrize("name, runs", [("burst_length", 420), ("ge_grid", 250)])
def test_the_shipped_sweeps_plan(name, runs):
    plan = plan_sweep(ROOT / "configs" / "sweeps" / f"{name}.yaml")
    assert len(plan.runs) == runs and len({r.key for r in plan.runs}) == runs


def test_a_sweep_over_zenoh_gives_the_in_process_table(tmp_path):
    sweep = write(tmp_path, {**GRID, "grid": {"controller.k1": [3.0, 5.0]}, "seeds": 1})
    run_sweep(sweep, tmp_path / "zenoh", workers=2, transport="zenoh", progress=False)
    run_sweep(sweep, tmp_path / "inproc", workers=2, progress=False)
    table = (tmp_path / "zenoh" / "results.csv").read_bytes()
    assert table == (tmp_path / "inproc" / "results.csv").read_bytes()
    assert all(r["status"] == "completed" for r in rows(tmp_path / "zenoh"))


def test_what_a_sweep_keeps_changes_no_result(reference, tmp_path):
    """keep none and failures run in recording.mode summary (no frame encoded for a file
    that is deleted), keep all in full: the same table, byte for byte."""
    _, out, _ = reference
    tables = {}
    for keep in ("all", "none"):
        run_sweep(write(tmp_path, GRID), tmp_path / keep, workers=2, keep=keep, progress=False)
        tables[keep] = (tmp_path / keep / "results.csv").read_bytes()
        modes = {json.loads(p.read_text())["recording"]["mode"]
                 for p in (tmp_path / keep).glob("runs/*/config.json")}
        assert modes == {"full" if keep == "all" else "summary"}
    assert len(list((tmp_path / "all").glob("runs/*/run.mcap"))) == 12
    assert not list((tmp_path / "none").glob("runs/*/run.mcap"))
    assert tables["all"] == tables["none"] == (out / "results.csv").read_bytes()
