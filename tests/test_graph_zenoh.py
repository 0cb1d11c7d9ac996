"""The process graph over real Zenoh processes on loopback (cpsnav.launch).

A small scene at quarter Kinect resolution keeps each run about a second of sim work; the
config has random frame losses and a scripted command outage, so the fates matter.
"""

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest
from mcap.reader import make_reader
from run_bus import wait_for

from cpsnav.config import ScenarioConfig
from cpsnav.errors import MessageError, RecorderFailure
from cpsnav.launch import run
from cpsnav.rundir import PARTIAL
from cpsnav.runtime import shm, wire

OUTAGE = (1.0, 2.0)  # s, commands sent in [1, 2) are lost
CONTROLLER_HZ = 10.0


def scenario(seed: int, duration_s: float = 3.0, **run_fields) -> ScenarioConfig:
    edges = [
        {"from": "plant.pose", "to": "sensor.pose"},
        {"from": "sensor.frame", "to": "guidance.frame",
         "channel": {"loss": [{"kind": "bernoulli", "p": 0.2}]}},
        {"from": "guidance.desired", "to": "controller.desired"},
        {"from": "plant.odom", "to": "controller.odom"},
        {"from": "controller.cmd", "to": "plant.cmd",
         "channel": {"loss": [{"kind": "outages", "windows": [list(OUTAGE)]}],
                     "delay": {"kind": "constant", "base_s": 0.015}}},
        {"from": "plant.truth", "to": "monitor.truth"},
        {"from": "controller.reference", "to": "monitor.reference"},
    ]
    return ScenarioConfig.model_validate({
        "name": "zenoh_test",
        "world": {"obstacles": [{"kind": "box", "center": [1.5, 0.3], "size": [0.4, 0.4]}]},
        "sensor": {"width": 128, "height": 106, "fx": 91.37, "fy": 91.37, "cx": 63.72,
                   "cy": 51.35},
        "controller": {"rate_hz": CONTROLLER_HZ},
        "graph": {"edges": edges},
        "run": {"duration_s": duration_s, "seed": seed, **run_fields},
    })


def test_envelopes_round_trip_and_reject_garbage():
    items = [wire.Item("frame", 33_333_333, 7, 5, 1), wire.Item("pose", 40_000_000, 2, 0, 2)]
    fates = [wire.FateItem(1, 0, 7, 0.033333333, "delivered", "good", 0.05),
             wire.FateItem(4, 1, 2, 0.04, "dropped", "burst-window", None)]
    headers = [
        wire.BatchHeader(66_666_667, 10, items, fates),
        wire.BatchHeader(0, 1, [], []),
        wire.EmitHeader(10_000_000, 4, 123),
        wire.StartHeader(5),
        wire.StopHeader(),
        wire.ReportHeader(),
    ]
    for head in headers:
        assert wire.unpack(head.pack()) == head
    assert wire.split_payload(b"abcde", items) == [b"abcde", b""]
    batch = wire.BatchHeader(1, 2, items, fates).pack()
    for bad in (b"", b"\x63", batch[:-1], batch + b"x", b"\x03\x00"):
        with pytest.raises(MessageError):
            wire.unpack(bad)
    with pytest.raises(MessageError):
        wire.split_payload(b"abcd", items)
    digest = wire.Item("frame", 66_666_667, 8, wire.DIGEST_BYTES, 3, digest=True)
    assert wire.unpack(wire.BatchHeader(1, 2, [*items, digest], []).pack()).emits[2] == digest
    plain = wire.BatchHeader(1, 2, items, []).pack()
    at = len(plain) - wire._ITEM.size + 1  # the digest flag of the last item (0 bytes long)
    for flag in (b"\x02", b"\x01"):  # no such flag; a digest that is no digest's length
        with pytest.raises(MessageError, match="digest flag"):
            wire.unpack(plain[:at] + flag + plain[at + 1:])


@pytest.fixture(scope="module")
def inproc_hashes(tmp_path_factory) -> dict[int, str]:
    out = {}
    for seed in (3, 4):
        summary = run(scenario(seed, transport="inproc"), tmp_path_factory.mktemp("inproc"),
                      status=False)
        assert summary["status"] == "completed", summary["error"]
        out[seed] = summary["content_hash"]
    assert out[3] != out[4]  # else the equalities below could not tell runs apart
    return out


def _commands_lost(summary: dict) -> int:
    return summary["links"]["controller.cmd->plant.cmd"]["dropped"]


def test_lockstep_same_content_over_zenoh_and_inproc(inproc_hashes, tmp_path):
    summary = run(scenario(3), tmp_path, status=False)
    assert summary["status"] == "completed", summary["error"]
    assert summary["transport"] == "zenoh"
    assert summary["content_hash"] == inproc_hashes[3]
    assert _commands_lost(summary) == round((OUTAGE[1] - OUTAGE[0]) * CONTROLLER_HZ)
    assert summary["links"]["sensor.frame->guidance.frame"]["dropped"] > 0
    assert summary["agent_exit_status"] == dict.fromkeys(summary["agent_exit_status"], 0)
    assert json.loads((tmp_path / "config.json").read_text())["run"]["seed"] == 3
    assert summary["bus_hop_ms"]["n"] > 0 and "raw_hop_ms" not in summary


def _mcap_messages(path: Path) -> list[tuple]:
    """Every message of a run.mcap as (topic, schema, log time, publish time, sequence, sha256
    of its data), sorted; the fates' sequence (their order of arrival) left out."""
    with open(path, "rb") as f:
        return sorted((channel.topic, schema.name, msg.log_time, msg.publish_time,
                       None if channel.topic == "/channel/fates" else msg.sequence,
                       hashlib.sha256(msg.data).hexdigest())
                      for schema, channel, msg in make_reader(f).iter_messages(
                          log_time_order=False))


def test_run_mcap_holds_the_same_messages_over_zenoh_and_inproc(tmp_path):
    """The Zenoh recorder gets most depth frames as digests (cpsnav.runtime.outbox); what it
    writes is the in-process recorder's, frame for frame."""
    messages = {}
    for transport in ("inproc", "zenoh"):
        summary = run(scenario(3, transport=transport), tmp_path / transport, status=False)
        assert summary["status"] == "completed", summary["error"]
        messages[transport] = _mcap_messages(tmp_path / transport / "run.mcap")
    frames = [m for m in messages["zenoh"] if m[0] == "/sensor/frame"]
    assert len(frames) == 16  # 91 frames in 3 s at 30 Hz, every 6th kept
    assert messages["zenoh"] == messages["inproc"]


def test_probes_time_a_raw_zenoh_hop_beside_every_bus_hop_and_change_nothing(inproc_hashes,
                                                                           tmp_path):
    summary = run(scenario(3), tmp_path, status=False, probe=True)
    assert summary["status"] == "completed", summary["error"]
    assert summary["content_hash"] == inproc_hashes[3]
    bus, raw = summary["bus_hop_ms_by_link"], summary["raw_hop_ms_by_link"]
    assert set(raw) == set(bus) == {
        "plant->sensor", "sensor->guidance", "guidance->controller", "plant->controller",
        "controller->plant", "plant->monitor", "controller->monitor"}
    for link, hops in bus.items():  # one probe per batch (the last may beat its batch home)
        assert hops["n"] > 0 and abs(raw[link]["n"] - hops["n"]) <= 1, link
        assert 0 < raw[link]["p50_ms"] < 1000
    assert summary["raw_hop_malformed_dropped"] == 0
    # the agents' timelines: the critical path's parts cover its span, which is the run's
    path = summary["critical_path"]
    assert 0.5 * summary["wall_time_s"] < path["span_s"] <= summary["wall_time_s"]
    assert all(v >= 0 for v in path["parts_s"].values())
    assert sum(path["parts_s"].values()) == pytest.approx(path["span_s"], abs=1e-6)
    # 30 controller periods in 3 s, each with at least two hops on the path: the command to
    # the plant, and back to the controller the plant's odometry or (mostly) the guidance's
    # `desired`, two hops more through the sensor; which came later is the machine's timing
    assert path["hops"] >= 2 * 29
    assert {"plant", "sensor", "guidance", "controller"} <= set(path["steps_s"])


class _Sample:
    def __init__(self, key: str, data: bytes):
        self.key_expr, self.payload = key, types.SimpleNamespace(to_bytes=lambda: data)


def test_an_agent_times_probes_and_drops_and_counts_malformed_ones():
    import zenoh

    from cpsnav.node import spec_of
    from cpsnav.nodes import make_node
    from cpsnav.runtime.agent import Agent
    from cpsnav.runtime.inbound import MessageCheck
    from cpsnav.zenoh_session import open_session

    config = scenario(3)
    node = make_node("controller", config)
    with open_session() as session:
        spec = spec_of(type(node))
        agent = Agent(session, node, "controller", spec, "t/probe", 3,
                      MessageCheck(spec, 10**9, 1), ["guidance", "plant"], probe=True)
        try:
            sent = time.monotonic_ns()
            agent._on_probe(_Sample("t/probe/probe/plant/batch", wire.PROBE.pack(sent)))
            agent._on_probe(_Sample("t/probe/probe/plant/batch", b"short"))
            assert isinstance(agent.probes["batch"], zenoh.Publisher)
        finally:
            agent.close()
    assert len(agent.probe_ns["plant"]) == 1 and 0 <= agent.probe_ns["plant"][0] < 10**10
    assert agent.probe_ns["guidance"] == [] and agent.probes_malformed == 1


def test_two_runs_at_once_do_not_hear_each_other(inproc_hashes, tmp_path):
    results: dict[int, dict] = {}

    def one(seed: int) -> None:
        results[seed] = run(scenario(seed), tmp_path / str(seed), status=False)

    threads = [threading.Thread(target=one, args=(seed,)) for seed in (3, 4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    for seed in (3, 4):
        assert results[seed]["status"] == "completed", results[seed]["error"]
        assert results[seed]["content_hash"] == inproc_hashes[seed]
    assert results[3]["run_id"] != results[4]["run_id"]


def _run_pids(config_path: Path) -> dict[str, int]:
    """The processes started for one run (found by their --config argument) by name: the
    five agents and the recorder."""
    pids = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().decode().split("\0")
        except OSError:
            continue
        if str(config_path) in argv and "-m" in argv:
            module = argv[argv.index("-m") + 1]
            name = argv[argv.index("--name") + 1] if module == "agents.node" else module
            pids[name.removeprefix("agents.")] = int(entry.name)
    return pids





def _partial(out: Path) -> Path:
    """The folder a run into `out` writes in until it ends (cpsnav.rundir)."""
    return wait_for(lambda: next(out.parent.glob(f"{out.name}{PARTIAL}*"), None), 60)


def _kill_mid_run(tmp_path: Path, victim: str, run_it):
    """Start `run_it()` (a 60 s Zenoh run into tmp_path) in a thread, SIGKILL the process
    `victim` once data is on disk, wait for the run to end; what `run_it` returned."""
    result = {}
    worker = threading.Thread(target=lambda: result.update(out=run_it()))
    worker.start()
    partial = _partial(tmp_path)
    pids = wait_for(lambda: (p := _run_pids(partial / "config.json")) and len(p) == 6 and p,
                     30)
    wait_for(lambda: (partial / "run.mcap").exists(), 30)
    time.sleep(1.0)
    killed = shm.SegmentLog()
    killed.record([pids[victim]])  # a process killed so removes none of its segments
    os.kill(pids[victim], signal.SIGKILL)
    worker.join(60)
    killed.remove()
    assert not worker.is_alive()
    assert not _run_pids(partial / "config.json")  # the others were shut down
    return result["out"]


def test_a_killed_agent_stops_the_run_with_its_name(tmp_path):
    summary = _kill_mid_run(tmp_path, "guidance",
                            lambda: run(scenario(5, duration_s=60.0), tmp_path, status=False))
    assert summary["status"] == "aborted"
    assert "agent guidance died" in summary["error"]
    assert "SIGKILL" in summary["error"]
    assert summary["sim_time_s"] < 60.0
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "aborted"


def test_a_dead_recorder_stops_the_run_and_says_so(tmp_path):
    def run_it() -> str:
        with pytest.raises(RecorderFailure) as info:
            run(scenario(5, duration_s=60.0), tmp_path, status=False)
        return str(info.value)

    error = _kill_mid_run(tmp_path, "recorder", run_it)
    assert "recorder process exited" in error and "SIGKILL" in error
    assert not any(tmp_path.iterdir())  # no summary: the run stays in its partial folder


def test_sigint_to_cpsnav_run_keeps_a_readable_recording(tmp_path):
    config_file = tmp_path / "scenario.json"
    config_file.write_text(scenario(6, duration_s=60.0).model_dump_json(by_alias=True))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cpsnav.cli", "run", str(config_file), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    try:
        partial = _partial(out)
        wait_for(lambda: len(_run_pids(partial / "config.json")) == 6, 60)
        # Interrupt once the recorder has flushed simulated data (not just the file header):
        # under load the agents may take seconds to come up after the file appears.
        mcap = partial / "run.mcap"
        wait_for(lambda: mcap.exists() and mcap.stat().st_size > 50_000, 60)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0, stderr.decode()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "aborted"
    assert "interrupted" in summary["error"]
    assert 0 < summary["sim_time_s"] < 60.0
    with open(out / "run.mcap", "rb") as f:
        topics = {channel.topic for _, channel, _ in make_reader(f).iter_messages()}
    assert len(topics) > 3
    assert not _run_pids(partial / "config.json") and not partial.exists()


def test_realtime_over_zenoh_reports_latency(tmp_path):
    summary = run(scenario(7, duration_s=2.5, mode="realtime"), tmp_path, status=False)
    assert summary["status"] == "completed", summary["error"]
    assert summary["mode"] == "realtime"
    # fates depend on the step time, never on the wall clock: the outage drops exactly these
    assert _commands_lost(summary) == round((OUTAGE[1] - OUTAGE[0]) * CONTROLLER_HZ)
    latency = summary["link_latency_ms"]
    assert set(latency) == set(summary["links"])
    for name, figures in latency.items():
        assert 0 < figures["n"] <= summary["links"][name]["delivered"]
        assert 0 < figures["p50_ms"] <= figures["p99_ms"]
    jitter = summary["control_period_jitter_ms"]
    assert jitter["n"] >= 2.5 * CONTROLLER_HZ - 1
    assert jitter["p99_ms"] >= jitter["p50_ms"] >= 0
    dropped = {n: t["malformed_dropped"] for n, t in summary["step_timing_ms"].items()}
    assert dropped == dict.fromkeys(("controller", "guidance", "monitor", "plant", "sensor"), 0)
