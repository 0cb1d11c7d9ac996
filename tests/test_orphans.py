"""A run's processes go with their launcher, the recorder keeps its summary when the launcher
is killed, and what nodes drop reaches summary.json."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from test_graph_zenoh import scenario

from cpsnav.node import Delivery
from cpsnav.nodes import node_factory
from cpsnav.record import Recorder
from cpsnav.runtime import shm
from cpsnav.runtime.inbound import reported_node_drops
from cpsnav.runtime.inproc import run_inproc

ROOT = Path(__file__).resolve().parents[1]
AGENTS = 5


def _children(pid: int) -> set[int]:
    """The live (not zombie) processes whose parent is `pid`."""
    out = set()
    for entry in Path("/proc").iterdir():
        try:
            stat = (entry / "stat").read_text()
        except (OSError, ValueError):
            continue
        fields = stat.rpartition(")")[2].split()
        if fields[1] == str(pid) and fields[0] != "Z":
            out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


def _launch(tmp_path: Path, duration_s: float) -> subprocess.Popen:
    config = tmp_path / "config.json"
    config.write_text(scenario(1, duration_s, transport="zenoh").model_dump_json(by_alias=True))
    code = ("import sys; from cpsnav.config import ScenarioConfig; from cpsnav.launch import run;"
            "run(ScenarioConfig.model_validate_json(open(sys.argv[1]).read()), sys.argv[2])")
    return subprocess.Popen([sys.executable, "-c", code, str(config), str(tmp_path / "out")],
                            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stderr=subprocess.PIPE, text=True)


def _kill_all(launcher: subprocess.Popen, pids: set[int]) -> None:
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
    launcher.kill()
    launcher.wait()


def _wait_gone(pids: set[int], timeout_s: float) -> set[int]:
    deadline = time.monotonic() + timeout_s
    while (alive := {p for p in pids if _alive(p)}) and time.monotonic() < deadline:
        time.sleep(0.1)
    return alive


def test_a_launcher_killed_in_start_up_takes_its_agents_and_recorder_along(tmp_path):
    launcher = _launch(tmp_path, 3.0)
    pids: set[int] = set()
    try:
        deadline = time.monotonic() + 30
        while len(pids) < AGENTS + 1 and time.monotonic() < deadline:  # and the recorder
            pids |= _children(launcher.pid)
            time.sleep(0.01)
        assert len(pids) == AGENTS + 1
        os.kill(launcher.pid, signal.SIGKILL)  # the agents are still starting
        assert not _wait_gone(pids, 15.0)
    finally:
        _kill_all(launcher, pids)


def test_a_launcher_killed_mid_run_leaves_the_recorders_aborted_summary(tmp_path):
    launcher = _launch(tmp_path, 120.0)
    pids: set[int] = set()
    killed = shm.SegmentLog()
    try:
        assert launcher.stderr.readline().startswith("t ")  # the run has started
        pids = _children(launcher.pid)
        time.sleep(1.0)
        killed.record([launcher.pid, *pids])  # a process killed so removes none of its segments
        os.kill(launcher.pid, signal.SIGKILL)
        assert not _wait_gone(pids, 15.0)
        (partial,) = tmp_path.glob("out.partial-*")
        summary = json.loads((partial / "summary.json").read_text())
        assert summary["status"] == "aborted"
        assert "launcher gone" in summary["error"]
        assert "BrokenPipe" not in (partial / "logs" / "recorder.log").read_text()
    finally:
        _kill_all(launcher, pids)
        killed.remove()


class _Garbage:
    """A node whose every inbox gets one item that is no Delivery (a node drops it)."""

    def __init__(self, node):
        self._node = node

    def __getattr__(self, name):
        return getattr(self._node, name)

    def step(self, t_ns, inbox: list[Delivery], rng):
        return self._node.step(t_ns, [*inbox, object()], rng)


def test_node_drops_reach_the_summary_in_process(tmp_path):
    config = scenario(1, 1.0)
    graph, make = node_factory(config)
    nodes = {}

    def factory(name: str):
        nodes[name] = make(name)
        return _Garbage(nodes[name]) if name == "controller" else nodes[name]

    outcome = run_inproc(graph, factory,
                         Recorder(tmp_path, config, {}))
    assert outcome.node_drops == {"controller": {"dropped": nodes["controller"].dropped,
                                                 "stale": nodes["controller"].stale}}
    assert outcome.node_drops["controller"]["dropped"] == 11  # one a step at 10 Hz, t = 0 to 1 s


def test_node_drops_of_the_agents_reports_are_the_same_shape():
    reports = {"controller": {"node_drops": {"dropped": 3, "stale": 0}},
               "plant": {"node_drops": {"dropped": 0, "stale": 0}}, "sensor": {}}
    assert reported_node_drops(reports) == {"controller": {"dropped": 3, "stale": 0}}
