"""The agent processes of a Zenoh run: start, readiness, death watch, escalating shutdown.

Each node runs the command the launcher gives for it (`python -m agents.node --name NAME
...`) in its own process group (a Ctrl-C at the terminal reaches the launcher only, which
then stops the agents in order), single-threaded and with malloc keeping freed memory
(CHILD_ENV), with its stderr in `<out_dir>/logs/<name>.log`, and killed by the kernel when
the launcher goes, in start-up too (cpsnav.runtime.lifeline). Readiness and death are seen
two ways: the liveliness token `<prefix>/alive/<name>` (a kill -9 shows within
milliseconds) and the process's exit status.
Shutdown follows ros2 launch: a stop message, then SIGINT, SIGTERM and SIGKILL, each with a
timeout.
A run over several hosts also has remote agents (`remote`: node name to host group), started
there by hand or by compose: the same token says they are ready and alive; they have no
process here, and leave on the stop message.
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
# glibc's malloc keeps freed memory for reuse (allocations below 32 MiB from its heaps, which
# it trims only past 64 MiB free) instead of handing a depth frame's pages back to the kernel
# and faulting them in again for the next: a page fault costs ~1 us on this kind of VM, and
# the recorder alone took 15 000 fewer in a Fig. 20 run (35k -> 20k), about 0.08 s of CPU
MALLOC_REUSE = {"MALLOC_MMAP_THRESHOLD_": str(32 << 20), "MALLOC_TRIM_THRESHOLD_": str(64 << 20)}
CHILD_ENV = {**SINGLE_THREADED, **MALLOC_REUSE}  # the environment of a run's processes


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
                 log_dir: Path, env: dict[str, str], remote: dict[str, str] | None = None,
                 configs: TokenWatch | None = None, digest: str | None = None):
        self.commands = commands
        self.configs, self.digest = configs, digest  # the agents' scenario digests, the run's
        self.env = {**os.environ, **CHILD_ENV, **lifeline.launcher_env(), **env}
        self.remote = remote or {}
        self.names = (*commands, *self.remote)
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
            alive = self._alive_names()
            missing = [k for k in self.names if k not in alive or not self._same_scenario(k)]
            if not missing:
                self.running = True
                return time.monotonic() - start
            if time.monotonic() - start > timeout_s:
                raise AgentFailure(self._missing(missing, timeout_s))
            self.watch.wait(0.05, count=len(self.names))

    def _same_scenario(self, name: str) -> bool:
        """True once agent `name`'s scenario digest is seen (if checked) and is the run's;
        AgentFailure if it is another."""
        if self.configs is None:
            return True
        seen = [key.rpartition("/")[2] for key in self.configs.alive
                if key.rpartition("/")[0].endswith(f"/{name}")]
        if seen and seen[0] != self.digest:
            where = f" (host group {self.remote[name]})" if name in self.remote else ""
            raise AgentFailure(
                f"agent {name}{where} loaded another scenario (digest {seen[0]}, the run's "
                f"{self.digest}): every host needs the same scenario file, --set and run "
                f"fields")
        return bool(seen)

    def _missing(self, missing: list[str], timeout_s: float) -> str:
        """What did not come up: the local agents (their logs) and the remote ones by host
        group."""
        local = [n for n in missing if n not in self.remote]
        parts = [f"agent(s) {', '.join(local)} (see {self.log_dir.name}/{local[0]}.log in "
                 f"the run's folder)"] if local else []
        groups = sorted({self.remote[n] for n in missing if n in self.remote})
        parts += [f"remote agent(s) {', '.join(n for n in missing if self.remote.get(n) == g)}"
                  f" of host group {g}" for g in groups]
        return (f"{'; '.join(parts)} did not come up within {timeout_s:g} s (no liveliness "
                f"token {wire.alive_key(self.prefix, missing[0])})")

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
            if name in self.remote:
                raise AgentFailure(f"remote agent {name} (host group {self.remote[name]}) lost "
                                   f"its liveliness token (died, hung or disconnected)")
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
