"""The recorder: summary fields by hand, MCAP content and schemas, content hash, recovery of a
cut or killed recording, the 60 s size budget, and the report."""

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from numpy.testing import assert_allclose

from channel.records import FateRecord
from cpsnav import messages as m
from cpsnav.cli import main
from cpsnav.config import Box, Cylinder, ScenarioConfig, Wall, WorldConfig
from cpsnav.messages import encode
from cpsnav.record import Recorder
from cpsnav.record.read import RecordingError, depth_image, read_run
from cpsnav.record.report import RunData, hold_table

NS = 1_000_000_000
CMD_EDGE = "controller.cmd->plant.cmd"
POSE_EDGE = "plant.pose->sensor.pose"
ARRIVALS = [0.1, 0.2, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]  # command arrivals: one hold 0.2 -> 0.5
TIMING = {"mode": "lockstep", "transport": "inproc", "sim_time_s": 1.0, "wall_time_s": 0.5}


def config(**recording) -> ScenarioConfig:
    world = WorldConfig(obstacles=[
        Box(center=(2.0, 1.0), size=(0.4, 0.2), yaw_deg=30.0),
        Cylinder(center=(3.0, -1.0), radius=0.3),
        Wall(start=(0.0, 2.0), end=(4.0, 2.0)),
    ])
    return ScenarioConfig(name="synthetic", world=world,
                          recording={"depth_every_n": 6, "depth_scale": 0.5, **recording})


def monitor_sample(t: float, **values) -> m.MonitorSample:
    """A MonitorSample at t: every float nan, every flag False, but `values`."""
    blank = {f.name: False if f.type in (bool, "bool") else math.nan
             for f in dataclasses.fields(m.MonitorSample)}
    return m.MonitorSample(**{**blank, "t": t, **values})


def loss_hold(**values) -> m.LossHold:
    """A LossHold: every float nan, every count 0, every flag False, but `values`."""
    kinds = {bool: False, "bool": False, int: 0, "int": 0}
    blank = {f.name: kinds.get(f.type, math.nan) for f in dataclasses.fields(m.LossHold)}
    return m.LossHold(**{**blank, **values})


def ns(t: float) -> int:
    return round(t * NS)


def emit(node, port, t, seq, msg):
    return ("emit", node, port, ns(t), seq, msg)


def stream() -> list[tuple]:
    """One synthetic second: plant at 100 Hz, sensor and guidance at 30 Hz, controller at 10 Hz,
    three monitor samples (two in the loss hold 0.2 -> 0.5, failing `paper` and `signed`, one
    failing `paper` in a normal gap) and the hold's record, a collision, some fates."""
    ev = []
    for k in range(101):
        t = k / 100
        t_cmd = max((a for a in ARRIVALS if a < t - 1e-9), default=-1.0)
        ev.append(emit("plant", "truth", t, k, m.Truth(t, 0.5 * t, 0.0, 0.0, 0.5, 0.0, t_cmd,
                                                       t_cmd, 0.5, 0.0, False, 2.0 - t)))
        ev.append(emit("plant", "pose", t, k, m.Pose(t, 0.5 * t, 0.0, 0.3)))
    for k in range(11):
        t = k / 10
        sign = 1 if k % 2 == 0 else -1
        ev.append(emit("controller", "reference", t, k,
                       m.Reference(t, 0.5 * t - 0.1 * sign, -0.2, -0.05, 0.5, 0.0, 0.1, 0.2,
                                   0.05, 0.5, 0.0)))
        ev.append(emit("controller", "cmd", t, k, m.Command(t, 0.5, 0.01 * k)))
    for k in range(31):
        t = k / 30
        depth = (np.arange(40 * 30, dtype=np.uint16).reshape(30, 40) + k).astype(np.uint16)
        ev.append(emit("sensor", "frame", t, k, m.DepthFrame(t, depth)))
        ev.append(emit("guidance", "desired", t, k, m.Desired(t, 0.5, 0.0, 0.1, False)))
    ev.append(emit("plant", "event", 0.55, 0, m.Collision(0.55, 0.275, 0.0, 1)))
    samples = [
        monitor_sample(0.3, judged=True, loss=True, hold_start_s=0.2, fail_paper=True,
                       margin_paper=-0.2, margin_reaching=0.1, min_eig_q=0.5, theorem2=True),
        monitor_sample(0.4, judged=True, loss=True, hold_start_s=0.2, fail_signed=True,
                       margin_paper=0.3, margin_signed=-0.1, min_eig_q=-0.5),
        monitor_sample(0.65, judged=True, hold_start_s=0.6, fail_paper=True, margin_paper=-0.5,
                       z1=0.25),
    ]
    for i, sample in enumerate(samples):
        ev.append(emit("monitor", "signals", sample.t, i, sample))
    hold = loss_hold(t=0.5, t_cmd_s=0.19, start_s=0.2, length_s=0.3, v_held=0.5, w_held=0.0,
                     v_min=0.5, v_max=0.5, w_min=0.0, w_max=0.0, samples=30,
                     paper_first_fail_s=0.11, paper_min_margin=-0.2, paper_min_margin_at_s=0.11,
                     reaching_min_margin=0.1, reaching_min_margin_at_s=0.11,
                     signed_first_fail_s=0.21, signed_min_margin=-0.1,
                     signed_min_margin_at_s=0.21, peak_abs_s1=0.3, peak_abs_s2=0.1,
                     z1_start=0.1, z1_end=0.2, recovery_s=0.0)
    ev.append(emit("monitor", "holds", 0.5, 0, hold))
    fates = [("delivered", "s", 0.0), ("dropped", "bad", None), ("dropped", "bad", None),
             ("delivered", "good", 0.3), ("late", "good", 0.6), ("dropped", "rate", None)]
    for seq, (fate, state, t_del) in enumerate(fates):
        ev.append(("fate", CMD_EDGE, FateRecord(CMD_EDGE, seq, seq / 10, fate, state, t_del)))
    for seq in range(2):
        ev.append(("fate", POSE_EDGE, FateRecord(POSE_EDGE, seq, seq / 100, "delivered", "s",
                                                 seq / 100)))
    return ev


def feed(rec: Recorder, events: list[tuple], with_payload: bool = False) -> None:
    for e in events:
        if e[0] == "emit":
            _, node, port, t_ns, seq, msg = e
            rec.on_emit(node, port, t_ns, seq, msg, encode(msg) if with_payload else None)
        else:
            rec.on_fate(e[1], e[2])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("run")
    rec = Recorder(out, config(), {"run_id": "abc", "argv": ["run", "x.yaml"]})
    feed(rec, stream())
    summary = rec.finish("completed", None, {**TIMING, "latency": {CMD_EDGE: {"p50_ms": 0.2}}})
    return out, summary


# --- summary -------------------------------------------------------------------------------


def test_summary_fields_by_hand(recorded):
    out, s = recorded
    assert json.loads((out / "summary.json").read_text()) == s
    assert (s["seed"], s["mode"], s["transport"], s["status"], s["error"]) == (
        0, "lockstep", "inproc", "completed", None)
    assert s["real_time_factor"] == pytest.approx(2.0, rel=1e-12)
    assert s["collided"] is True
    assert s["collisions"] == [{"time_s": 0.55, "x": 0.275, "y": 0.0, "obstacle": 1}]
    assert_allclose(s["min_clearance_m"], 1.0, rtol=1e-12)  # 2 - t at t = 1
    assert_allclose(s["distance_travelled_m"], 0.5, rtol=1e-12)  # 0.5 m/s for 1 s
    assert s["links"][CMD_EDGE] == {"sent": 6, "delivered": 2, "dropped": 3, "late": 1,
                                    "loss_rate": pytest.approx(3 / 5), "max_burst": 2}
    assert s["links"][POSE_EDGE]["loss_rate"] == 0.0
    mon = s["monitor"]
    assert (mon["loss_hold_count"], mon["failed"]) == (1, {"paper": 1, "reaching": 0,
                                                           "signed": 1})
    assert mon["shortest_first_fail_s"] == {"paper": 0.11, "reaching": None, "signed": 0.21}
    assert mon["worst_margin"] == {"paper": -0.2, "reaching": 0.1, "signed": -0.1}
    [hold] = mon["loss_holds"]
    assert hold["checks"]["signed"] == {"first_fail_s": 0.21, "min_margin": -0.1,
                                        "min_margin_at_s": 0.21}
    assert (hold["v_applied"], hold["watchdog_s"], hold["recovery_s"]) == ([0.5, 0.5], None, 0.0)
    assert mon["theorems"] == {"samples": 3, "q_positive_fraction": pytest.approx(1 / 3),
                               "theorem2_fraction": pytest.approx(1 / 3), "z1_end": 0.25}
    # the sample in the normal gap after 0.6 is a diagnostic, apart from the headline
    assert mon["diagnostics"] == {"normal_gap_samples": 1,
                                  "failed_samples": {"paper": 1, "reaching": 0, "signed": 0},
                                  "worst_margin": {"paper": -0.5, "reaching": None,
                                                   "signed": None}}
    # errors (25) at theta = 0: x_e = +-0.1 alternating, y_e = 0.2, theta_e = 0.05
    assert_allclose([s["tracking"][k] for k in ("rms_xe", "rms_ye", "rms_te")],
                    [0.1, 0.2, 0.05], rtol=1e-9)
    assert s["latency"] == {CMD_EDGE: {"p50_ms": 0.2}}
    assert len(s["content_hash"]) == 64


def test_summary_without_obstacles_or_truth_uses_null(tmp_path):
    rec = Recorder(tmp_path, ScenarioConfig(), {})
    rec.on_emit("plant", "truth", 0, 0,
                m.Truth(0.0, 0, 0, 0, 0, 0, -1.0, -1.0, 0, 0, False, math.inf), None)
    s = rec.finish("aborted", "interrupted (SIGINT)",
                   {**TIMING, "wall_time_s": 0.0, "jitter_ms": math.nan})
    assert (s["status"], s["error"]) == ("aborted", "interrupted (SIGINT)")
    assert s["min_clearance_m"] is None and s["real_time_factor"] is None
    assert s["jitter_ms"] is None and s["tracking"]["rms_xe"] is None
    assert s["monitor"]["loss_hold_count"] == 0 and s["monitor"]["loss_holds"] == []


def test_status_and_misuse(tmp_path):
    rec = Recorder(tmp_path, config(), {})
    feed(rec, stream())
    assert rec.status() == {"sim_time_s": 1.0, "losses": 3, "loss_holds": 1,
                            "failed": {"paper": 1, "reaching": 0, "signed": 1},
                            "first_fail_s": 0.3, "collided": True}
    with pytest.raises(ValueError, match="status"):
        rec.finish("done", None, TIMING)
    with pytest.raises(ValueError, match="wall_time_s"):
        rec.finish("completed", None, {"mode": "lockstep", "transport": "inproc",
                                       "sim_time_s": 1.0})
    with pytest.raises(ValueError, match="overwrite"):
        rec.finish("completed", None, {**TIMING, "seed": 3})
    rec.finish("completed", None, TIMING)
    with pytest.raises(RuntimeError, match="finished"):
        rec.on_emit("plant", "pose", 0, 0, m.Pose(0.0, 0, 0, 0), None)


# --- MCAP ----------------------------------------------------------------------------------


def test_mcap_topics_schemas_and_log_times(recorded):
    out, s = recorded
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        truth_times = [msg.log_time for _, _, msg in reader.iter_messages(["/plant/truth"])]
        fates = [json.loads(msg.data) for _, _, msg in reader.iter_messages(["/channel/fates"])]
        holds = [json.loads(msg.data) for _, _, msg in reader.iter_messages(["/monitor/holds"])]
        scene = [(msg.log_time, json.loads(msg.data))
                 for _, _, msg in reader.iter_messages(["/scene"])]
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    assert schemas == {
        "/scene": "foxglove.SceneUpdate", "/plant/pose": "foxglove.PoseInFrame",
        "/sensor/frame": "foxglove.RawImage", "/plant/truth": "cpsnav.Truth",
        "/controller/reference": "cpsnav.Reference",
        "/controller/reference/pose": "foxglove.PoseInFrame", "/controller/cmd": "cpsnav.Command",
        "/guidance/desired": "cpsnav.Desired", "/plant/event": "cpsnav.Collision",
        "/monitor/signals": "cpsnav.MonitorSample", "/monitor/holds": "cpsnav.LossHold",
        "/channel/fates": "cpsnav.FateRecord",
    }
    assert truth_times == [k * NS // 100 for k in range(101)]
    # the ideal edge's fates (plant.pose -> sensor.pose, channel: null) are counted, not written
    assert len(fates) == 6 and {f["link"] for f in fates} == {CMD_EDGE}
    assert (s["links"][POSE_EDGE]["sent"], s["links"][POSE_EDGE]["delivered"]) == (2, 2)
    assert {"link": CMD_EDGE, "seq": 1, "t_send": 0.1, "fate": "dropped", "state": "bad",
            "t_deliver": None} in fates
    assert [(h["start_s"], h["watchdog_s"]) for h in holds] == [(0.2, None)]  # nan as null
    assert scene[0][0] == 0
    entity = scene[0][1]["entities"][0]
    assert (len(entity["cubes"]), len(entity["cylinders"])) == (2, 1)
    wall = entity["cubes"][1]
    assert_allclose([wall["size"]["x"], wall["pose"]["position"]["x"]], [4.0, 2.0], rtol=1e-12)
    run = meta["cpsnav.run"]
    assert ScenarioConfig.model_validate_json(run["config"]) == config()
    assert run["seed"] == "0" and {"cpsnav", "numpy", "eclipse-zenoh", "python"} <= set(run)
    assert json.loads(meta["cpsnav.meta"]["argv"]) == ["run", "x.yaml"]


def test_pose_and_depth_conversions(recorded):
    out, _ = recorded
    rec = read_run(out / "run.mcap")
    assert rec.complete
    references = rec.messages["/controller/reference"]
    poses = rec.messages["/controller/reference/pose"]  # the reference (24) for the 3D view
    assert [t for t, _ in poses] == [t for t, _ in references] and poses
    for (_, ref), (_, ref_pose) in zip(references, poses, strict=True):
        q, p = ref_pose["pose"]["orientation"], ref_pose["pose"]["position"]
        assert_allclose([p["x"], p["y"], 2 * math.atan2(q["z"], q["w"])],
                        [ref["x_d"], ref["y_d"], ref["theta_d"]], rtol=1e-12, atol=1e-15)
    _, pose = rec.messages["/plant/pose"][3]
    q = pose["pose"]["orientation"]
    assert_allclose(2 * math.atan2(q["z"], q["w"]), 0.3, rtol=1e-12)
    frames = rec.messages["/sensor/frame"]
    assert [t for t, _ in frames] == [ns(k / 30) for k in range(0, 31, 6)]  # every 6th
    image = depth_image(frames[1][1])
    full = (np.arange(40 * 30, dtype=np.uint16).reshape(30, 40) + 6).astype(np.uint16)
    np.testing.assert_array_equal(image, full[::2, ::2])  # nearest neighbour at scale 0.5
    assert rec.config() == config()


# --- content hash --------------------------------------------------------------------------


def test_content_hash_ignores_arrival_order_and_sees_a_changed_payload(tmp_path, recorded):
    _, summary = recorded
    events = stream()
    order = np.random.default_rng(7).permutation(len(events))
    shuffled = Recorder(tmp_path / "a", config(), {})
    feed(shuffled, [events[i] for i in order], with_payload=True)
    assert shuffled.content_hash == summary["content_hash"]
    s2 = shuffled.finish("completed", None, TIMING)
    assert {k: v for k, v in s2.items() if k != "latency"} == {
        k: v for k, v in summary.items() if k != "latency"}  # the summary too

    changed = list(events)
    i = next(j for j, e in enumerate(events) if e[0] == "emit" and e[2] == "truth")
    kind, node, port, t_ns, seq, msg = events[i]
    changed[i] = (kind, node, port, t_ns, seq, dataclasses.replace(msg, x=msg.x + 1e-12))
    other = Recorder(tmp_path / "b", config(), {})
    feed(other, changed)
    assert other.content_hash != summary["content_hash"]

    refated = [e if e[0] != "fate" or e[2].seq != 4 or e[1] != CMD_EDGE else
               ("fate", CMD_EDGE, FateRecord(CMD_EDGE, 4, 0.4, "delivered", "good", 0.6))
               for e in events]
    third = Recorder(tmp_path / "c", config(), {})
    feed(third, refated)
    assert third.content_hash != summary["content_hash"]

    # an ideal edge's fates are not in run.mcap but are in the hash
    ideal = [e if e[0] != "fate" or e[1] != POSE_EDGE or e[2].seq != 1 else
             ("fate", POSE_EDGE, FateRecord(POSE_EDGE, 1, 0.01, "delivered", "s", 0.02))
             for e in events]
    fourth = Recorder(tmp_path / "d", config(), {})
    feed(fourth, ideal)
    assert fourth.content_hash != summary["content_hash"]


# --- recovery ------------------------------------------------------------------------------


def test_file_without_footer_is_recovered(tmp_path, recorded):
    out, _ = recorded
    full = read_run(out / "run.mcap")
    data = (out / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:-37])  # footer record (29 bytes) and closing magic (8) gone
    with open(cut, "rb") as f, pytest.raises(Exception):  # noqa: B017 (the stock reader's)
        make_reader(f).get_summary()
    rec = read_run(cut)
    assert not rec.complete
    assert rec.messages == full.messages and rec.metadata == full.metadata


def test_half_written_chunk_is_left_out(tmp_path):
    events = stream()
    rec = Recorder(tmp_path, config(flush_s=1000.0), {})
    feed(rec, events[:100])
    rec.flush()
    first = os.path.getsize(rec.mcap_path)
    feed(rec, events[100:])
    rec.flush()
    second = os.path.getsize(rec.mcap_path)
    rec.finish("completed", None, TIMING)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(rec.mcap_path.read_bytes()[:(first + second) // 2])
    got = read_run(cut)
    assert got.count == 1 + 100  # the scene and the first 100 emits
    assert got.messages["/plant/truth"][-1][0] == ns(0.49)  # events[98] is the truth at 0.49
    (tmp_path / "junk.mcap").write_bytes(b"not mcap")
    with pytest.raises(RecordingError, match="not an MCAP"):
        read_run(tmp_path / "junk.mcap")


KILLED_WRITER = """
import sys, time
sys.path.insert(0, sys.argv[2])
import test_record as t
from cpsnav.record import Recorder
rec = Recorder(sys.argv[1], t.config(flush_s=1000.0), {})
events = t.stream()
t.feed(rec, events[:100])
rec.flush()
t.feed(rec, events[100:])
print("ready", flush=True)
time.sleep(60)
"""


def test_writer_killed_after_a_flush_keeps_the_flushed_part(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(tmp_path),
                             str(Path(__file__).parent)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    rec = read_run(tmp_path / "run.mcap")
    assert not rec.complete
    assert rec.count == 1 + 100
    assert "cpsnav.run" in rec.metadata


# --- size ----------------------------------------------------------------------------------


def test_sixty_seconds_at_full_resolution_stay_under_50_mb(tmp_path):
    """Kinect-sized frames at 30 Hz with per-frame axial noise (every recorded frame is new),
    and the plant, monitor and channel streams at their rates, with the default recording."""
    cfg = ScenarioConfig()
    rec = Recorder(tmp_path, cfg, {})
    rng = np.random.default_rng(0)
    h, w = cfg.sensor.height, cfg.sensor.width
    z = np.clip(np.linspace(4.6, 0.9, h), 0, None)[:, None] * np.ones((1, w))  # floor ramp, m
    sigma_mm = 1.5 - 0.5 * z + 0.3 * z**2
    frame = payload = None
    for k in range(60 * 100 + 1):
        t = k / 100
        truth = m.Truth(t, 0.3 * t, 0.01 * t, 0.1, 0.3, 0.01, t - 0.05, t - 0.06, 0.3, 0.01,
                        False, 1.5)
        for port, msg in (("truth", truth), ("pose", m.Pose(t, 0.3 * t, 0.01 * t, 0.1)),
                          ("odom", m.Odometry(t, 0.3 * t, 0.01 * t, 0.1, 0.3, 0.01))):
            rec.on_emit("plant", port, ns(t), k, msg, None)
            edge = f"plant.{port}->x"
            rec.on_fate(edge, FateRecord(edge, k, t, "delivered", "s", t))
        rec.on_emit("monitor", "signals", ns(t), k,
                    monitor_sample(t, s1=0.01, s2=0.02, z1=0.3, z1_rate=0.1, z1_rate_42=0.1,
                                   min_eig_q=0.5, theorem2=True, judged=True, loss=True,
                                   hold_start_s=t - 0.05, dt_s=0.06, e1=0.1, rhs56=0.2,
                                   lhs57=0.1, rhs57=0.2, ds1=0.1, rhs54=0.2, ds2=0.1,
                                   rhs55=0.2, signed1=0.1, signed2=0.1, margin_paper=0.1,
                                   margin_reaching=0.1, margin_signed=-0.1, fail_signed=True),
                    None)
        if k % 10 == 0:
            rec.on_emit("controller", "cmd", ns(t), k // 10, m.Command(t, 0.3, 0.01), None)
    for k in range(60 * 30 + 1):
        t = k / 30
        if k % cfg.recording.depth_every_n == 0:
            depth_m = z + rng.standard_normal((h, w)) * sigma_mm / 1000
            depth = np.where(depth_m > 4.5, 0, np.round(depth_m * 1000)).astype(np.uint16)
            frame = m.DepthFrame(t, depth)
            payload = encode(frame)
        rec.on_emit("sensor", "frame", ns(t), k, frame, payload)
    rec.finish("completed", None, {**TIMING, "sim_time_s": 60.0})
    size = os.path.getsize(rec.mcap_path)
    print(f"60 s recording: {size / 1e6:.1f} MB")
    assert size < 50e6
    assert read_run(rec.mcap_path).count > 60 * 100 * 4


# --- report --------------------------------------------------------------------------------


def test_report_command_writes_the_panels(tmp_path, recorded, capsys):
    out, _ = recorded
    run = tmp_path / "run"
    shutil.copytree(out, run)
    assert main(["report", str(run)]) == 0
    printed = capsys.readouterr().out.split()
    names = [Path(p).name for p in printed]
    assert names == ["a_trajectories.png", "b_errors.png", "c_surfaces.png",
                     "d_linear_velocity.png", "e_angular_velocity.png", "f_bound_56.png",
                     "g_bound_57.png", "h_margins.png", "i_z1_rate.png", "j_loss_holds.png",
                     "overview.png"]
    for p in printed:
        assert Path(p).parent == run / "report"
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_data_from_the_recording(recorded):
    data = RunData(read_run(recorded[0] / "run.mcap"))
    assert len(data.mon["t"]) == 3
    assert [(h["start_s"], h["length_s"]) for h in data.holds] == [(0.2, 0.3)]
    # the loss-hold curves leave out the sample of the normal gap at 0.65
    assert_allclose(data.in_loss_holds("margin_paper"), [-0.2, 0.3, np.nan])
    header, rows = hold_table(data.holds)
    assert len(header) == len(rows[0]) and rows[0][3] == "0.11 / -0.2"
    assert data.collisions == [(0.275, 0.0)]
    assert_allclose(data.err["xe"], [0.1 * (-1) ** k for k in range(11)], atol=1e-12)
    assert_allclose(data.s1, data.err["xe"] - data.err["ye"], atol=1e-15)  # (28)
    assert_allclose(data.s2, -data.err["xe"] + data.err["ye"] + data.err["te"], atol=1e-15)


def test_file_is_flushed_once_flush_s_of_wall_time_has_passed(tmp_path, monkeypatch):
    from cpsnav.record import recorder as recorder_module

    now = [0.0]
    monkeypatch.setattr(recorder_module, "_clock", lambda: now[0])
    rec = Recorder(tmp_path, config(flush_s=1.0), {})
    events = stream()
    feed(rec, events[:50])
    size = os.path.getsize(rec.mcap_path)
    now[0] = 0.99
    rec.status()
    assert os.path.getsize(rec.mcap_path) == size  # not yet due: still in the open chunk
    now[0] = 1.0
    rec.status()  # the status line polls: due, so the chunk goes to the file
    assert os.path.getsize(rec.mcap_path) > size
    assert read_run(rec.mcap_path).count == 1 + 50
