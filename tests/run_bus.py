"""For tests that meet a real run from outside: start `cpsnav run` as a subprocess, and find
one of its agents' command line and environment the way another process of the same user
can, in /proc (the environment holds the path of the run's credentials file)."""

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs/paper/fig20_burst_loss.yaml"


def start_run(out: Path, duration_s: float, *sets: str) -> subprocess.Popen:
    """`cpsnav run CONFIG` for duration_s into `out`, with the `--set` values `sets`."""
    return subprocess.Popen(
        [sys.executable, "-m", "cpsnav.cli", "run", str(CONFIG), "--set",
         f"run.duration_s={duration_s}", *(a for s in sets for a in ("--set", s)),
         "--out", str(out)],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def end_run(proc: subprocess.Popen) -> None:
    """Kill the run if it still goes on."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def _environ(entry: Path) -> dict[str, str]:
    pairs = (entry / "environ").read_bytes().decode().split("\0")
    return dict(p.partition("=")[::2] for p in pairs if p)


def run_agent(out: Path, timeout_s: float = 60.0) -> tuple[list[str], dict[str, str]]:
    """The command line and environment of one agent of the run into `out` (it runs in
    `out`.partial-<id> until it is complete)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for entry in Path("/proc").iterdir():
            try:
                argv = (entry / "cmdline").read_bytes().decode().split("\0")
                if "agents.node" in argv and any(
                        a.startswith(f"{out}.partial-") and a.endswith("config.json")
                        for a in argv):
                    return argv, _environ(entry)
            except OSError:
                continue
        time.sleep(0.05)
    raise AssertionError("no agent of the run appeared")


def flag(argv: list[str], name: str) -> str:
    """The value of `name` (e.g. --connect) on a command line."""
    return argv[argv.index(name) + 1]


def wait_for(predicate, timeout_s: float, what: str = "the condition"):
    """The first true value of `predicate()` within `timeout_s`; AssertionError naming
    `what` after that."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")
