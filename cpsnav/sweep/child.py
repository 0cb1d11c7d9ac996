"""`python -m cpsnav.sweep.child`: the process a sweep worker runs its runs in.

It imports cpsnav once and then runs one run per line of stdin: {"config": PATH, "out": DIR,
"record": MODE} (PATH: the run's resolved scenario as JSON; DIR, the run's folder, is
replaced: a retry's run replaces the failed one's; MODE its recording.mode, full or
summary), and answers with one line on stdout: {"status", "error", "wall_time_s"}.
Anything else it would print goes to stderr. It ends at the end of its input, and when its
worker dies. The worker starts it in a session of its own, so that a run's own processes
(its Zenoh agents) go with it when the worker kills the group.

The garbage collector (ours): cpsnav's imports and the first run (the compiled kernels it
loads, the node modules) make about 2e5 objects that live as long as the child. The imports
run with the collector off, and what is there after them and after the first run is
frozen (gc.freeze: no collection goes through it again), so that the child's collections are
its runs' own: about 0.13 s less per child (benchmarks/sweep_speed.py).
"""

import gc
import json
import os
import signal
import sys
import threading
import time
import traceback

PARENT_POLL_S = 0.5


def _load() -> None:
    """Import what a run needs with the collector off, then freeze it; cv2 on one thread
    (one core per worker, with ONE_THREAD in its environment)."""
    gc.disable()
    try:
        import cv2

        import cpsnav.launch  # noqa: F401 - _run's, imported here to be frozen

        cv2.setNumThreads(1)
    finally:
        gc.freeze()
        gc.enable()


def _run(task: dict) -> dict:
    from cpsnav import launch
    from cpsnav.config import validate_scenario
    from cpsnav.configbase import read_text

    start = time.monotonic()
    try:
        data = json.loads(read_text(task["config"]))
        data["recording"] = {**data.get("recording", {}), "mode": task["record"]}
        config = validate_scenario(task["config"], data)
        summary = launch.run(config, task["out"], status=False, overwrite=True)
        status, error = summary.get("status", "failed"), summary.get("error")
    except Exception as e:  # noqa: BLE001 - any failure of the run is its outcome
        status, error = "failed", f"{type(e).__name__}: {e}"
        traceback.print_exc()
    return {"status": status, "error": error, "wall_time_s": time.monotonic() - start}


def _die_with_parent() -> None:
    """A watcher thread: once the worker that started it is gone (this process was given
    another parent), kill this process group, the run's own processes with it."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os.killpg(0, signal.SIGKILL)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def main() -> int:
    _die_with_parent()
    _load()
    answers = sys.stdout
    sys.stdout = sys.stderr
    runs = 0
    for line in sys.stdin:
        if line.strip():
            answers.write(json.dumps(_run(json.loads(line))) + "\n")
            answers.flush()
            runs += 1
            if runs == 1:  # what the first run loaded stays for the child's life
                gc.freeze()
    return 0


if __name__ == "__main__":
    sys.exit(main())
