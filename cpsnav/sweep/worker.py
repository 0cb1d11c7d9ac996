"""One sweep task in a worker (a local pool process or a Dask worker): run one run, retry
it once if it fails, and leave its outcome next to its summary.

The runs go to a child process (`python -m cpsnav.sweep.child`) that the worker keeps for
its next tasks, so cpsnav is imported once per worker, not once per run. The child runs in
a session of its own; a run that exceeds its timeout, or a task that is interrupted, kills
that whole process group (the run's own Zenoh agents with it) and the next task starts a
fresh child. `run_task` is a plain function of a plain dict, so both executors run it.

A task: {"key", "config" (the resolved scenario, a JSON path), "out" (the run's folder),
"timeout_s", "keep" ("none" | "failures" | "all": which runs keep run.mcap)}.
A run whose run.mcap cannot be kept is run with recording.mode `summary` (nothing encoded
for a file that would be deleted; the summary and content hash are the same): with keep
none every attempt, with keep failures the first; a retry (the first attempt failed) is run
in full, so a run that fails twice keeps its last attempt's run.mcap, as it always did, and
one that completes on its retry loses it, as it always did.
Its outcome (also DIR/runs/<key>/outcome.json): {"key", "status", "error", "attempts",
"wall_time_s"}; status "completed", or "aborted", "failed", "timeout" after the retry.
"""

import atexit
import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

from cpsnav.atomic import write_json_atomic
from cpsnav.rundir import MCAP_NAME, OUTCOME_NAME  # light: a pool process starts with them

ATTEMPTS = 2  # a failed run is retried once
# one thread per run: a worker is one core (numpy's BLAS would take every core for eigvalsh)
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
_TERM_GRACE_S = 3.0


class _Child:
    """The child process of this worker, started on first use."""

    def __init__(self, log_dir: Path):
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log = open(log_dir / f"worker-{os.getpid()}.log", "ab")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cpsnav.sweep.child"], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=self._log, start_new_session=True,
            env={**os.environ, **ONE_THREAD})

    def run(self, task: dict, timeout_s: float) -> dict:
        """One run: its answer, or a failed/timeout outcome (the child then killed)."""
        proc = self.proc
        try:
            proc.stdin.write((json.dumps({k: task[k] for k in ("config", "out", "record")})
                              + "\n").encode())
            proc.stdin.flush()
        except OSError:
            return {"status": "failed", "error": f"run process exited ({proc.poll()})"}
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ)
            ready = sel.select(timeout_s)
        if not ready:
            self.kill()
            return {"status": "timeout", "error": f"no result within {timeout_s:g} s"}
        line = proc.stdout.readline()
        if not line:
            self.kill()
            return {"status": "failed", "error": f"run process exited ({proc.poll()})"}
        return json.loads(line)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """SIGTERM to the child's process group, SIGKILL after a grace period."""
        for sig, wait_s in ((signal.SIGTERM, _TERM_GRACE_S), (signal.SIGKILL, None)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # whatever of the group is left
        except ProcessLookupError:
            pass
        self.proc.wait()
        self._log.close()


_child: _Child | None = None


def _kill_child() -> None:
    global _child
    if _child is not None:
        _child.kill()
        _child = None


atexit.register(_kill_child)


def record_mode(keep: str, attempt: int) -> str:
    """The recording mode of attempt `attempt` (1, 2) of a run under `keep`."""
    if keep == "all" or (keep == "failures" and attempt > 1):
        return "full"
    return "summary"


def _attempt(task: dict, record: str) -> dict:
    global _child
    if _child is None or not _child.alive():
        _child = _Child(Path(task["out"]).parent.parent / "workers")
    try:
        answer = _child.run({**task, "record": record}, task["timeout_s"])
    except BaseException:
        _kill_child()
        raise
    if answer["status"] in ("timeout", "failed") and not _child.alive():
        _child = None
    return answer


def _keep_mcap(out: Path, status: str, keep: str) -> None:
    if keep == "none" or (keep == "failures" and status == "completed"):
        (out / MCAP_NAME).unlink(missing_ok=True)


def run_task(task: dict) -> dict:
    """Run the task's run (twice if the first fails); its outcome, also written to
    <out>/outcome.json."""
    out = Path(task["out"])
    start = time.monotonic()
    attempts = 0
    while True:
        attempts += 1
        answer = _attempt(task, record_mode(task["keep"], attempts))
        if answer["status"] == "completed" or attempts == ATTEMPTS:
            break
    outcome = {"key": task["key"], "status": answer["status"], "error": answer.get("error"),
               "attempts": attempts, "wall_time_s": time.monotonic() - start}
    _keep_mcap(out, outcome["status"], task["keep"])
    write_json_atomic(out / OUTCOME_NAME, outcome)
    return outcome
