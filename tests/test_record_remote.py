"""The recorder process: batches across a pipe, the same recording as in-process, an input
that ends early, a malformed message, lockstep batches from the bus."""

import io
import json
import os
import threading
import time

import numpy as np
import xxhash
from test_record import TIMING, config, feed, stream

from channel.records import FateRecord
from cpsnav import messages as m
from cpsnav.launch import RECORDER_COMMAND
from cpsnav.messages import DepthFrame, encode
from cpsnav.node import step_time
from cpsnav.nodes import resolve_graph
from cpsnav.record import Recorder
from cpsnav.record.read import read_run
from cpsnav.record.recorder_process import (
    RecorderProcess,
    read_batch,
    serve,
    write_batch,
)
from cpsnav.runtime import wire
from cpsnav.zenoh_session import endpoint, free_port, open_session, wait_for_liveliness

META = {"run_id": "abc", "mode": "lockstep"}


def _pipe_round_trip(batches: list[list[tuple]]) -> list:
    r, w = os.pipe()
    writer = threading.Thread(target=lambda: ([write_batch(w, b) for b in batches], os.close(w)))
    writer.start()  # a frame is larger than the pipe's buffer: write and read at once
    out = []
    with os.fdopen(r, "rb", buffering=0) as stream_:
        while (batch := read_batch(stream_)) is not None:
            out.append(batch)
    writer.join()
    return out


def test_batches_cross_a_pipe_whole_and_in_order():
    frame = np.arange(512 * 424, dtype="<u2").tobytes()
    fate = FateRecord("a->b", 3, 0.25, "dropped", "bad")
    batches = [[("emit", "sensor", "frame", 7, 0, frame), ("fate", "a->b", fate)],
               [("emit", "plant", "pose", 8, 1, b"")], [("flush", 1)]]
    assert _pipe_round_trip(batches) == batches


def _config_file(tmp_path):
    path = tmp_path / "config.json"
    path.write_text(config().model_dump_json(by_alias=True))
    return path


def test_the_process_records_what_the_recorder_records_in_process(tmp_path):
    events = stream()
    local = Recorder(tmp_path / "local", config(), META)
    feed(local, events)
    expected = local.finish("completed", None, TIMING)
    remote = RecorderProcess(RECORDER_COMMAND, tmp_path / "remote", _config_file(tmp_path), META)
    feed(remote, events[:50], with_payload=True)
    remote.flush()
    half = Recorder(tmp_path / "half", config(), META)
    feed(half, events[:50])
    assert remote.status() == half.status()
    remote.check()
    feed(remote, events[50:])
    summary = remote.finish("completed", None, TIMING)
    assert summary.pop("recorder_cpu_s") > 0
    usage = summary.pop("process_usage")["recorder"]
    assert usage["cpu_s"] > 0 and usage["max_rss_mb"] > 10
    assert summary == expected
    assert (tmp_path / "remote" / "run.mcap").stat().st_size > 1000
    assert json.loads((tmp_path / "remote" / "summary.json").read_text())["content_hash"] == (
        expected["content_hash"])


def _serve(tmp_path, items: list[tuple]) -> tuple[int, list[dict]]:
    r, w = os.pipe()
    write_batch(w, items)
    os.close(w)
    out = io.BytesIO()
    recorder = Recorder(tmp_path, config(), META)
    with os.fdopen(r, "rb", buffering=0) as inp:
        code = serve(recorder, config(), META, inp, out)
    return code, [json.loads(line) for line in out.getvalue().splitlines()]


def test_an_input_that_ends_early_finishes_the_recording_as_aborted(tmp_path):
    code, _ = _serve(tmp_path, [e if e[0] == "fate" else (*e[:5], encode(e[5]))
                                for e in stream()[:30]])
    assert code == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "aborted"
    assert "launcher gone" in summary["error"]
    assert summary["sim_time_s"] > 0


def test_a_malformed_message_is_skipped_and_reported(tmp_path):
    frame = DepthFrame(0.0, np.zeros((4, 4), dtype=np.uint16))
    items = [("emit", "sensor", "frame", 0, 0, b"\x07garbage"),
             ("emit", "sensor", "frame", 33_333_333, 1, encode(frame)),
             ("finish", "completed", None, TIMING)]
    code, replies = _serve(tmp_path, items)
    assert code == 0
    errors = [r["error"] for r in replies if "error" in r]
    assert len(errors) == 1 and "sensor: malformed message on port frame at t=0 ns" in errors[0]
    summary = [r["summary"] for r in replies if "summary" in r][0]
    assert summary["status"] == "completed"


def test_bulks_from_the_bus_are_recorded_and_a_bad_one_is_dropped_and_counted(tmp_path):
    cfg = config()
    ep, prefix = endpoint(free_port()), "cpsnav/test-remote"
    with open_session(listen=[ep]) as session:
        remote = RecorderProcess(RECORDER_COMMAND, tmp_path, _config_file(tmp_path), META)
        remote.attach_bus(ep, prefix)
        assert wait_for_liveliness(session, wire.alive_key(prefix, "recorder"), 30)
        pub = session.declare_publisher(wire.out_key(prefix, "plant", "bulk"))
        data = m.encode(m.Pose(0.0, 0.1, 0.2, 0.3))

        def bulk(seq: int) -> bytes:  # the pose as emitted at 10 ms x (seq + 1)
            t = 0.01 * (seq + 1)
            fate = wire.FateItem(0, 0, seq, t, "delivered", "ideal", t)
            item = wire.Item("pose", round(t * 1e9), seq, len(data), 0)
            return wire.BatchHeader(round(t * 1e9) + 10_000_000, 0, [item], [fate]).pack()

        def recorded(sim_time_s: float) -> bool:
            """Wait for the bus (it delivers when it does) until the recorder is there."""
            deadline = time.monotonic() + 10
            remote.flush()
            while remote.status()["sim_time_s"] != sim_time_s and time.monotonic() < deadline:
                remote.flush()
            return remote.status()["sim_time_s"] == sim_time_s

        pub.put(data, attachment=bulk(0))
        assert recorded(0.01) and remote.progress_ns == 0
        pub.put(b"", attachment=bulk(0))  # the payload is missing, and no progress
        pub.put(data, attachment=bulk(1))  # after the bad one, in the publisher's order
        assert recorded(0.02)
        remote.check()  # dropped and counted, never fatal
        summary = remote.finish("aborted", "test", TIMING)
    assert summary["links"][cfg.graph.edges[0].label]["delivered"] == 2
    assert summary["malformed_dropped"] == {"recorder": {"out/plant/bulk": {"time": 1}}}


def test_a_frame_the_recording_does_not_keep_may_come_as_its_digest(tmp_path):
    cfg = config()  # every 6th frame kept
    rate = resolve_graph(cfg).nodes["sensor"].rate_hz
    times = [step_time(rate, k) for k in range(9)]  # 8 frames, then the progress after them
    frames = [encode(DepthFrame(t / 1e9, np.full((4, 4), k, dtype=np.uint16)))
              for k, t in enumerate(times[:8])]
    local = Recorder(tmp_path / "local", cfg, META)
    for k, data in enumerate(frames):
        local.on_emit("sensor", "frame", times[k], k, m.decode(data), data)
    expected = local.finish("completed", None, TIMING)
    ep, prefix = endpoint(free_port()), "cpsnav/test-digests"
    with open_session(listen=[ep]) as session:
        remote = RecorderProcess(RECORDER_COMMAND, tmp_path / "remote", _config_file(tmp_path),
                                 META)
        remote.attach_bus(ep, prefix)
        assert wait_for_liveliness(session, wire.alive_key(prefix, "recorder"), 30)
        pub = session.declare_publisher(wire.out_key(prefix, "sensor", "bulk"))

        def put(seqs: range, digests: set[int]) -> None:
            """A bulk of the frames `seqs`, those in `digests` as their digests."""
            items = [wire.Item("frame", times[k], k, len(frames[k]), 0) if k not in digests
                     else wire.Item("frame", times[k], k, wire.DIGEST_BYTES, 0, digest=True)
                     for k in seqs]
            payload = b"".join(frames[k] if k not in digests else
                               xxhash.xxh3_128_digest(frames[k]) for k in seqs)
            pub.put(payload, attachment=wire.BatchHeader(times[seqs.stop], 0, items,
                                                         []).pack())

        put(range(0, 6), {1, 2, 3, 4, 5})
        put(range(6, 8), {6, 7})  # frame 6 is kept: the whole bulk is refused
        put(range(6, 8), {7})
        deadline = time.monotonic() + 10  # the bus delivers when it does
        while remote.status().get("sim_time_s") != times[7] / 1e9 and time.monotonic() < deadline:
            remote.flush()
        summary = remote.finish("completed", None, TIMING)
    assert summary["content_hash"] == expected["content_hash"]
    assert summary["malformed_dropped"] == {"recorder": {"out/sensor/bulk": {"envelope": 1}}}
    frames_kept = read_run(tmp_path / "remote" / "run.mcap").messages["/sensor/frame"]
    assert len(frames_kept) == 2  # seq 0 and 6
