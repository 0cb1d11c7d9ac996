"""The agent processes of a Zenoh run: start, readiness, death watch, escalating shutdown.

Each node runs the command the launcher gives for it (`python -m agents.node --name NAME
...`) in its own process group (a Ctrl-C at the terminal reaches the launcher only, which
then stops the agents in order), single-threaded (SINGLE_THREADED), with its stderr in
`<out_dir>/logs/<name>.log`, and killed by the kernel when the launcher goes, in start-up
too (cpsnav.runtime.lifeline). Readiness and death are seen two ways: the liveliness token
`<prefix>/alive/<name>` (a kill -9 shows within milliseconds) and the process's exit status.
Shutdown follows ros2 launch: a stop message, then SIGINT, SIGTERM and SIGKILL, each with a
timeout.
"""

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from cpsnav.errors import AgentFailure
from cpsnav.runtime import lifeline, wire
from cpsnav.zenoh_session import TokenWatch

_TAIL_LINES = 8
# the run's processes share the machine's cores: one compute thread each (OpenCV, OpenBLAS,
# OpenMP, MKL pools would only spin against each other)
SINGLE_THREADED = {"OPENCV_FOR_THREADS_NUM": "1", "OPENBLAS_NUM_THREADS": "1",
                   "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def describe_exit(returncode: int) -> str:
    """A process's exit status in words, with the signal's name if one ended it."""
    if returncode < 0:
        try:
            return f"exit status {returncode} ({signal.Signals(-returncode).name})"
        except ValueError:
            return f"exit status {returncode}"
    return f"exit status {returncode}"


class AgentProcesses:
    """The agents of one run (a command per node name) and the liveliness watch over their
    tokens."""

    def __init__(self, commands: dict[str, list[str]], watch: TokenWatch, prefix: str,
                 log_dir: Path, env: dict[str, str]):
        self.commands = commands
        self.env = {**os.environ, **SINGLE_THREADED, **lifeline.launcher_env(), **env}
        self.names = tuple(commands)
        self.watch = watch
        self.prefix = prefix
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.running = False  # True once all were alive: a lost token is then a death

    def start(self) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for name, command in self.commands.items():
            with open(self.log_dir / f"{name}.log", "wb") as err:
                self.procs[name] = subprocess.Popen(
                    command, stdin=subprocess.DEVNULL, stdout=err, stderr=err,
                    process_group=0, env=self.env,
                )

    def _alive_names(self) -> set[str]:
        return {key.rpartition("/")[2] for key in self.watch.alive}

    def tail(self, name: str) -> str:
        """The last lines of an agent's stderr log."""
        try:
            lines = (self.log_dir / f"{name}.log").read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-_TAIL_LINES:])

    def _exited(self, name: str) -> AgentFailure:
        rc = self.procs[name].returncode
        tail = self.tail(name)
        more = f"; its last output:\n{tail}" if tail else ""
        return AgentFailure(f"agent {name} died ({describe_exit(rc)}){more}")

    def wait_ready(self, timeout_s: float) -> float:
        """Wait until every agent's token is alive; the seconds it took. Raises AgentFailure
        naming the agents that exited or did not come up in time."""
        start = time.monotonic()
        while True:
            self.check()
            missing = [k for k in self.names if k not in self._alive_names()]
            if not missing:
                self.running = True
                return time.monotonic() - start
            if time.monotonic() - start > timeout_s:
                raise AgentFailure(
                    f"agent(s) {', '.join(missing)} did not come up within {timeout_s:g} s "
                    f"(no liveliness token {wire.alive_key(self.prefix, missing[0])}); "
                    f"see {self.log_dir.name}/{missing[0]}.log in the run's folder"
                )
            self.watch.wait(0.05, count=len(self.names))

    def check(self) -> None:
        """Raise AgentFailure if an agent exited or (once running) lost its token."""
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                raise self._exited(name)
        if not self.running:
            return
        gone = [k for k in self.names if k not in self._alive_names()]
        if gone:
            name = gone[0]
            try:  # a killed process loses its token first; give its exit a moment
                self.procs[name].wait(0.5)
            except subprocess.TimeoutExpired:
                raise AgentFailure(
                    f"agent {name} lost its liveliness token (hung or disconnected; "
                    f"pid {self.procs[name].pid})"
                ) from None
            raise self._exited(name)

    def shutdown(self, send_stop: Callable[[], None] | None, timeout_s: float = 2.0) -> dict:
        """Stop every agent: stop message, then SIGINT, SIGTERM, SIGKILL. Exit statuses."""
        self.running = False
        if send_stop is not None:
            try:
                send_stop()
            except Exception:  # noqa: BLE001 - the escalation below still stops them
                pass
        for sig in (None, signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                break
            if sig is not None:
                for p in alive:
                    try:
                        p.send_signal(sig)
                    except ProcessLookupError:
                        pass
            deadline = time.monotonic() + timeout_s
            for p in alive:
                try:
                    p.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        return {name: p.poll() for name, p in self.procs.items()}
