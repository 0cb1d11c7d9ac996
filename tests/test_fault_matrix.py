"""A fault matrix over a real `cpsnav run` of the paper's Fig. 20 scene: every agent killed,
stopped for 3 s or terminated, in lockstep and in real time, and the launcher killed in
start-up and mid-run. Each cell checks the launcher's exit code, the summary's status and
cause, that no process of the run outlives it, and that summary.json agrees with run.mcap."""

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from run_bus import wait_for

from cpsnav.nodes import resolve_graph
from cpsnav.record.read import read_run
from cpsnav.rundir import PARTIAL, holds_run

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs/paper/fig20_burst_loss.yaml"
AGENTS = ("sensor", "guidance", "controller", "plant", "monitor")
DURATION_S = {"lockstep": 40.0, "realtime": 8.0}
STOP_S = 3.0
GONE_S = 15.0


def _argv(pid: int) -> list[str]:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().decode().split("\0")
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        stat = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


def _pids():
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            yield int(entry.name)


def _run_processes(out: Path) -> set[int]:
    """The live processes whose command line mentions the run's folder (or its partial)."""
    mark = str(out)
    return {pid for pid in _pids() if pid != os.getpid()
            and any(mark in a for a in _argv(pid)) and _alive(pid)}


def _agents(out: Path) -> dict[str, int]:
    """The run's agents by name (their --config is in the run's partial folder)."""
    found = {}
    for pid in _pids():
        argv = _argv(pid)
        if "agents.node" in argv and "--name" in argv and any(
                a.startswith(f"{out}{PARTIAL}") for a in argv) and _alive(pid):
            found[argv[argv.index("--name") + 1]] = pid
    return found


def _started(log: Path) -> bool:
    """Whether the launcher has drawn its first status line (the run has begun)."""
    return log.read_text(errors="replace").startswith("t ")


def _all_agents(out: Path) -> dict[str, int] | None:
    """The run's agents once all of them are up."""
    found = _agents(out)
    return found if len(found) == len(AGENTS) else None




def _start(tmp_path: Path, mode: str) -> tuple[subprocess.Popen, Path, Path]:
    out = tmp_path / "run"
    log = tmp_path / "launcher.log"
    with open(log, "wb") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "cpsnav.cli", "run", str(CONFIG),
             "--set", f"run.duration_s={DURATION_S[mode]}", "--set", f"run.mode={mode}",
             "--out", str(out)],
            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.DEVNULL, stderr=err)
    return proc, out, log


def _cleanup(proc: subprocess.Popen, out: Path, started: set[int]) -> None:
    """SIGCONT then SIGKILL every process of the run still there, and reap the launcher."""
    pids = (started | _run_processes(out)) - {os.getpid()}
    for sig in (signal.SIGCONT, signal.SIGKILL):
        for pid in pids:
            if _alive(pid):
                try:
                    os.kill(pid, sig)
                except OSError:
                    pass
    if proc.poll() is None:
        proc.kill()
    proc.wait(30)


def _check_recording(folder: Path, summary: dict) -> None:
    """run.mcap reads, its last record is no earlier than the summary's sim time, and each
    link's `sent` is what run.mcap holds of it: its fates (a link with a channel), or its
    sender's emits (an ideal link, whose fates are not written)."""
    rec = read_run(folder / "run.mcap")
    last_ns = max((rows[-1][0] for rows in rec.messages.values() if rows), default=0)
    assert summary["sim_time_s"] <= last_ns / 1e9 + 1e-9, (summary["sim_time_s"], last_ns)
    fates = Counter(fate["link"] for _, fate in rec.messages.get("/channel/fates", []))
    for edge in resolve_graph(rec.config()).edges:
        held = (len(rec.messages.get(f"/{edge.src_node}/{edge.src_port}", []))
                if edge.channel is None else fates[edge.name])
        sent = summary["links"].get(edge.name, {"sent": 0})["sent"]  # none before the start
        assert sent == held, (edge.name, held, summary["links"])


def _finish(proc: subprocess.Popen, log: Path, timeout_s: float) -> int:
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired as e:
        raise AssertionError(f"launcher still running; its log:\n{log.read_text()[-3000:]}") from e


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
@pytest.mark.parametrize("fault", ["kill", "stop", "term"])
@pytest.mark.parametrize("agent", AGENTS)
def test_an_agent_fault(tmp_path, agent, fault, mode):
    proc, out, log = _start(tmp_path, mode)
    started: set[int] = set()
    try:
        agents = wait_for(lambda: _all_agents(out), 60, "the run's agents")
        started |= set(agents.values()) | _run_processes(out)
        wait_for(lambda: _started(log), 60, "the run to begin")
        time.sleep(1.0)
        pid = agents[agent]
        if fault == "kill":
            os.kill(pid, signal.SIGKILL)
        elif fault == "term":
            os.kill(pid, signal.SIGTERM)
        else:
            os.kill(pid, signal.SIGSTOP)
            time.sleep(STOP_S)
            os.kill(pid, signal.SIGCONT)
        code = _finish(proc, log, 90)
        wait_for(lambda: not _run_processes(out), GONE_S, "the run's processes to end")
        assert out.is_dir(), list(tmp_path.iterdir())  # renamed: the launcher wrote a summary
        summary = json.loads((out / "summary.json").read_text())
        if fault == "stop":
            # A 3 s stop only delays the stopped agent's messages: the run waits for it (in
            # lockstep) or carries on with what arrives (in real time) and completes.
            assert (code, summary["status"]) == (0, "completed"), (code, summary["error"])
        else:
            assert (code, summary["status"]) == (1, "aborted"), (code, summary.get("error"))
            assert agent in summary["error"], summary["error"]
            assert summary["sim_time_s"] > 0  # the fault came mid-run
        _check_recording(out, summary)
    finally:
        _cleanup(proc, out, started)


@pytest.mark.parametrize("when", ["start-up", "mid-run"])
def test_the_launcher_killed(tmp_path, when):
    proc, out, log = _start(tmp_path, "lockstep")
    started: set[int] = set()
    try:
        if when == "start-up":
            started |= set(wait_for(lambda: _agents(out), 60, "the first agent").values())
        else:
            agents = wait_for(lambda: _all_agents(out), 60, "the run's agents")
            started |= set(agents.values())
            wait_for(lambda: _started(log), 60, "the run to begin")
            time.sleep(1.0)
        started |= _run_processes(out)
        proc.kill()
        assert proc.wait(10) == -signal.SIGKILL
        wait_for(lambda: not _run_processes(out), GONE_S, "the run's processes to end")
        # No rename without the launcher: the recorder's summary is in the partial folder;
        # DIR is only the empty folder `cpsnav run` makes before the run (cli.out_folder).
        assert out.is_dir() and not holds_run(out), list(out.iterdir())
        (partial,) = tmp_path.glob(f"{out.name}{PARTIAL}*")
        summary = json.loads((partial / "summary.json").read_text())
        assert summary["status"] == "aborted"
        assert "launcher gone" in summary["error"], summary["error"]
        assert (summary["sim_time_s"] > 0) == (when == "mid-run"), summary["sim_time_s"]
        _check_recording(partial, summary)
    finally:
        _cleanup(proc, out, started)
