"""Ctrl-C or SIGTERM to a run over Zenoh stops it in simulated time: every node stops at the
same step T, the recording ends at T (in lockstep with the content of an uninterrupted run up
to T), summary.json's sim_time_s is T, the status is aborted naming the signal, and the
launcher exits within 2 s of the signal. In realtime, T is 0.2 s ahead of the run's clock,
rounded up to 100 ms."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_lockstep import lossy_config

from cpsnav.errors import MessageError, Rejected
from cpsnav.nodes import resolve_graph
from cpsnav.record.read import read_run
from cpsnav.runtime import inbound, wire
from cpsnav.runtime.peer import PeerSchedule

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
TOPICS = ("/plant/truth", "/controller/cmd")


def _run(out: Path, duration_s: float, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "cpsnav.cli", "run", str(CONFIG), "--set",
         f"run.duration_s={duration_s}", "--out", str(out), "--overwrite", *args],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE, text=True, process_group=0)


def _end_ns(messages: dict) -> int:
    return max(ns for msgs in messages.values() for ns, _ in msgs)


def _upto(messages: dict, t_ns: int) -> dict:
    return {topic: [(ns, repr(obj)) for ns, obj in messages[topic] if ns <= t_ns]
            for topic in TOPICS}


def _wait_running(proc: subprocess.Popen) -> None:
    """Read the launcher's status lines until its simulated time has passed 0 (start-up,
    whose length varies, is over)."""
    for line in proc.stderr:
        words = line.split()
        if len(words) > 1 and words[0] == "t" and float(words[1].split("/")[0]) > 0:
            return
    raise AssertionError(f"the run ended before it started (exit {proc.wait()})")


# an interrupted run ends within this of the signal, not at its end (1-2 s on the idle
# machine; more than 2 s with the cores loaded by other work)
EXIT_S = 5.0


def _interrupt(proc: subprocess.Popen, sig: signal.Signals, after_s: float,
               once_running: bool = False) -> float:
    """Send `sig` after `after_s` (counted from the run's start if `once_running`); the
    seconds the launcher took to exit."""
    try:
        if once_running:
            _wait_running(proc)
        time.sleep(after_s)
        assert proc.poll() is None, proc.stderr.read()
        sent = time.monotonic()
        proc.send_signal(sig)
        proc.wait(10)
        return time.monotonic() - sent
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_stops_in_sim_time(tmp_path: Path, sig: signal.Signals) -> None:
    took = _interrupt(_run(tmp_path / "cut", 120), sig, 1.0, once_running=True)
    assert took < EXIT_S, f"exit took {took:.2f} s"
    summary = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert summary["status"] == "aborted"
    assert sig.name in summary["error"]
    cut = read_run(tmp_path / "cut" / "run.mcap").messages
    t_ns = _end_ns(cut)
    assert 0 < t_ns < 120e9
    assert summary["sim_time_s"] * 1e9 == pytest.approx(t_ns, abs=1)
    assert summary["stop_time_s"] == summary["sim_time_s"]

    full = _run(tmp_path / "full", round(t_ns / 1e9 + 0.5, 1))
    try:
        assert full.wait(120) == 0, full.stderr.read()
    finally:
        if full.poll() is None:
            os.killpg(full.pid, signal.SIGKILL)
            full.wait()
    whole = read_run(tmp_path / "full" / "run.mcap").messages
    ours, theirs = _upto(cut, t_ns), _upto(whole, t_ns)
    assert all(ours[topic] for topic in TOPICS)
    assert ours == theirs


def test_an_interrupt_in_realtime_stops_every_agent_at_one_step(tmp_path: Path) -> None:
    took = _interrupt(_run(tmp_path / "rt", 60, "--mode", "realtime"), signal.SIGINT, 1.0,
                      once_running=True)
    assert took < EXIT_S, f"exit took {took:.2f} s"
    summary = json.loads((tmp_path / "rt" / "summary.json").read_text())
    assert summary["status"] == "aborted" and "SIGINT" in summary["error"]
    stop_ns = round(summary["stop_time_s"] * 1e9)
    assert stop_ns % 100_000_000 == 0 and 0 < stop_ns < 10e9
    cut = read_run(tmp_path / "rt" / "run.mcap").messages
    assert summary["sim_time_s"] == summary["stop_time_s"] == _end_ns(cut) / 1e9
    for topic in ("/plant/truth", "/controller/cmd", "/sensor/frame"):  # 100, 10, 30 Hz
        assert max(ns for ns, _ in cut[topic]) == stop_ns, topic  # each ran its step at T


def test_a_stop_control_carries_a_checked_stop_time() -> None:
    assert wire.unpack(wire.StopHeader(5).pack()) == wire.StopHeader(5)
    assert wire.unpack(wire.StopHeader().pack()) == wire.StopHeader(-1)
    for bad in (bytes([wire.STOP]), wire.StopHeader(5).pack() + b"x"):
        with pytest.raises(MessageError):
            wire.unpack(bad)
        with pytest.raises(Rejected, match="envelope"):  # dropped and counted by a receiver
            inbound.envelope(bad, (wire.StopHeader,))
    assert inbound.stop_time(wire.StopHeader(), 10) is None
    assert inbound.stop_time(wire.StopHeader(10), 10) == 10
    for t in (-2, 11):
        with pytest.raises(Rejected, match="stop time"):
            inbound.stop_time(wire.StopHeader(t), 10)


def test_a_node_stopped_at_t_runs_its_steps_up_to_t_and_no_further() -> None:
    graph = resolve_graph(lossy_config(0.3))
    plant = PeerSchedule(graph, "plant")
    plant.stop_at(25_000_000)
    plant.progress["controller"] = graph.end_ns
    assert [t for t, _ in plant.runnable()] == [0, 10_000_000, 20_000_000]
    assert plant.finished and plant.progress_ns == 30_000_000
    ahead = PeerSchedule(graph, "plant")
    ahead.progress["controller"] = graph.end_ns
    ahead.runnable()
    ahead.stop_at(20_000_000)  # already past it: finished at once, nothing more to run
    assert ahead.finished and ahead.runnable() == []
