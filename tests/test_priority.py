"""A process that follows a lockstep run in the background: it and every thread it starts
afterwards, Zenoh's included, run under SCHED_IDLE (cpsnav.runtime.priority). Checked in
subprocesses: a thread cannot leave SCHED_IDLE without privilege."""

import json
import subprocess
import sys

_POLICIES = """
import json, os, sys, threading
from cpsnav.runtime.priority import follow_in_background, scheduling
from cpsnav.zenoh_session import open_session
changed = follow_in_background() if sys.argv[1] == "background" else None
ready, done = threading.Event(), threading.Event()
worker = threading.Thread(target=lambda: (ready.set(), done.wait()))
worker.start()
ready.wait()
with open_session() as session:
    session.declare_publisher("cpsnav/test/priority").put(b"x")
    tasks = sorted(int(t) for t in os.listdir("/proc/self/task"))
    policies = {t: os.sched_getscheduler(t) for t in tasks}
done.set()
worker.join()
print(json.dumps({"changed": changed, "main": scheduling(), "threads": len(tasks),
                  "idle": sum(p == os.SCHED_IDLE for p in policies.values())}))
"""


def _policies(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", _POLICIES, mode], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    return json.loads(out)


def test_every_thread_started_after_the_call_is_idle_zenohs_too():
    seen = _policies("background")
    assert seen["changed"] is True and seen["main"] == "idle"
    assert seen["threads"] > 3  # besides the main thread: the worker, Zenoh's threads
    assert seen["idle"] == seen["threads"]


def test_without_the_call_nothing_is_idle():
    seen = _policies("normal")
    assert seen["main"] == "other" and seen["threads"] > 3 and seen["idle"] == 0
