"""`cpsnav sweep FILE --out DIR`: a sweep's runs on a local process pool or on Dask.

The plan is validated first (every cell's scenario, every metric path), so a bad sweep
file starts nothing. Runs whose outcome is in DIR already are skipped (a resume); runs
with the same key (two cells that resolve to the same scenario) run once. Each run is one
task (cpsnav.sweep.worker.run_task); both executors run the same tasks through the
concurrent.futures interface: a spawn-context ProcessPoolExecutor, or a Dask Client's
executor (a LocalCluster on 127.0.0.1 with one thread per worker, or the cluster at
`scheduler`, which must share DIR's file system). A finished run's row goes to
results.csv at once; Ctrl-C keeps every finished run (a run again resumes). At the end
results.csv is rewritten in (cell, seed) order, and the report is written.
"""

import multiprocessing
import os
import sys
import time
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from cpsnav.runtime import signals
from cpsnav.sweep.plan import Plan, plan_sweep
from cpsnav.sweep.progress import Progress
from cpsnav.sweep.store import SweepStore
from cpsnav.sweep.worker import run_task

Keep = Literal["none", "failures", "all"]


@dataclass
class SweepOutcome:
    """What a sweep did: its folder, plan, how many runs it ran now, which failed."""

    root: Path
    plan: Plan
    ran: int = 0
    failed: list[dict] = field(default_factory=list)  # {cell, seed, key, status, error}
    wall_time_s: float = 0.0


def default_timeout_s(plan: Plan) -> float:
    """Per run: 60 s plus 10 x the longest simulated duration."""
    return 60.0 + 10.0 * max(r.config.run.duration_s for r in plan.runs)


@contextmanager
def open_executor(kind: str, workers: int, scheduler: str | None) -> Iterator[Executor]:
    """A local process pool, or a Dask executor (LocalCluster on 127.0.0.1 unless
    `scheduler` names one)."""
    if kind == "local":
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as ex:
            yield ex
        return
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
    client = Client(cluster if cluster is not None else scheduler)
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(path: str | Path, out: str | Path, *, workers: int | None = None,
              executor: Literal["local", "dask"] = "local", scheduler: str | None = None,
              transport: Literal["inproc", "zenoh"] = "inproc", keep: Keep = "failures",
              timeout_s: float | None = None, progress: bool = True,
              plan: Plan | None = None) -> SweepOutcome:
    """Run the sweep file at `path` into `out` (resuming what is there); what it did.
    `plan`: the file's plan_sweep(path, transport), if the caller has made it already."""
    start = time.monotonic()
    plan = plan if plan is not None else plan_sweep(path, transport)
    store = SweepStore(out, plan)
    result = SweepOutcome(Path(out), plan)
    done: dict[int, list[str]] = {}
    todo: dict[str, list[int]] = {}
    for i, run in enumerate(plan.runs):
        outcome = store.outcome(run)
        if outcome is None:
            todo.setdefault(run.key, []).append(i)
        else:
            done[i] = store.row(run, outcome)
            _note_failure(result, run, outcome)
    store.start(done)
    bar = Progress(len(plan.runs), len(done), enabled=progress)
    timeout_s = timeout_s or default_timeout_s(plan)
    workers = workers or os.cpu_count() or 1
    try:
        # SIGTERM as SIGINT while the runs go: no further run starts
        with signals.handled(), open_executor(executor, workers, scheduler) as ex:
            futures: dict[Future, str] = {}
            for key, indices in todo.items():
                run = plan.runs[indices[0]]
                task = {"key": key, "config": str(store.prepare(run)),
                        "out": str(store.run_dir(run)), "timeout_s": timeout_s, "keep": keep}
                futures[ex.submit(run_task, task)] = key
            try:
                for future in as_completed(futures):
                    outcome = _outcome_of(future, futures[future])
                    for i in todo[futures[future]]:
                        run = plan.runs[i]
                        done[i] = store.row(run, outcome)
                        store.append(done[i])
                        _note_failure(result, run, outcome)
                        result.ran += 1
                        bar.update(len(done), len(result.failed))
            except BaseException:  # Ctrl-C, SIGTERM: no run no worker has taken is started
                for future in futures:
                    future.cancel()
                raise
    finally:
        store.finish(done)
        bar.close()
        result.wall_time_s = time.monotonic() - start
    return result


def _outcome_of(future: Future, key: str) -> dict:
    """The task's outcome; a worker that died gives a failed one (not stored: a resume
    runs it again)."""
    try:
        return future.result()
    except Exception as e:  # noqa: BLE001 - the executor's failure is this run's outcome
        return {"key": key, "status": "failed", "error": f"worker: {type(e).__name__}: {e}",
                "attempts": 1}


def _note_failure(result: SweepOutcome, run, outcome: dict) -> None:
    if outcome["status"] != "completed":
        result.failed.append({"cell": run.cell, "seed": run.seed, "key": run.key,
                              "status": outcome["status"], "error": outcome.get("error")})


def print_failures(result: SweepOutcome, stream=None) -> None:
    """The failed runs, one line each (on stderr by default)."""
    stream = stream or sys.stderr
    for f in result.failed:
        print(f"  failed: cell {f['cell']} seed {f['seed']} ({f['key']}): {f['status']}: "
              f"{f['error']}", file=stream)
