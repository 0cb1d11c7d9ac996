"""The live view (`cpsnav run --live`): a WebSocket client speaking Foxglove's protocol
(subprotocol foxglove.sdk.v1: serverInfo, advertise, subscribe, binary message data) receives
run.mcap's topics with run.mcap's schemas and bytes, from either transport's recorder; a slow
or absent client changes nothing (the content hash); the server stops with the run and frees
its port; the layout names topics and fields that a run has."""

import asyncio
import base64
import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import websockets
from mcap.reader import make_reader

import cpsnav
from cpsnav.record import foxglove_layout, live, mcap_out
from cpsnav.record.recorder import live_topics

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01  # binary opcode: subscription id u32, log time u64, payload
WATCHED = ("/plant/pose", "/controller/reference/pose", "/scene", "/sensor/frame",
           "/monitor/signals", "/channel/fates")


def free_port() -> int:
    with socket.socket() as s:
        s.bind((live.HOST, 0))
        return s.getsockname()[1]


def start_run(out: Path, port: int | None, *args: str) -> subprocess.Popen:
    live_args = [] if port is None else ["--live-port", str(port)]
    return subprocess.Popen(
        [sys.executable, "-m", "cpsnav.cli", "run", str(CONFIG), "--out", str(out),
         "--overwrite", *live_args, *args],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, process_group=0)


def finish(proc: subprocess.Popen, timeout_s: float) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout_s)
        return proc.returncode, out, err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


async def _connect(port: int, proc: subprocess.Popen, **kwargs):
    """The client's connection, once the run's server listens (it starts with the run)."""
    deadline = time.monotonic() + 30.0
    while True:
        try:
            return await websockets.connect(live.url(port), subprotocols=[SUBPROTOCOL],
                                            proxy=None, open_timeout=5, **kwargs)
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"no live server on port {port} (run exit "
                                     f"{proc.poll()})") from None
            await asyncio.sleep(0.05)


async def _session(port: int, proc: subprocess.Popen, topics, read: bool) -> dict:
    """Subscribe to `topics` (None: all) as they are advertised; with `read`, take every
    message until the server closes the connection; without, read nothing until the run
    ends (a slow client: websockets' queue of one frame holds back the TCP stream), then
    what is left. Returns the advertised channels by topic and the messages received."""
    ws = await _connect(port, proc, max_queue=None if read else 1)
    channels: dict[str, dict] = {}
    by_sub: dict[int, str] = {}
    received: list[tuple[str, int, bytes]] = []
    said: list[dict] = []  # the server's other text messages (status: errors, warnings)
    info = json.loads(await ws.recv())
    assert info["op"] == "serverInfo" and info["name"] == "cpsnav"
    try:
        while True:
            if not read and set(WATCHED) <= set(by_sub.values()):
                while proc.poll() is None:  # the slow client: reads nothing while the run goes
                    await asyncio.sleep(0.1)
                read = True
            frame = await ws.recv()
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] != "advertise":
                    said.append(msg)
                else:
                    subs = []
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        if topics is None or ch["topic"] in topics:
                            by_sub[len(by_sub) + 1] = ch["topic"]
                            subs.append({"id": len(by_sub), "channelId": ch["id"]})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            assert frame[0] == MESSAGE_DATA
            sub, t_ns = struct.unpack_from("<IQ", frame, 1)
            received.append((by_sub[sub], t_ns, bytes(frame[13:])))
    except websockets.ConnectionClosed:
        pass  # the run ended: its server stopped
    return {"channels": channels, "received": received, "subscribed": set(by_sub.values()),
            "said": said}


def client(port: int, proc: subprocess.Popen, topics=WATCHED, read: bool = True) -> dict:
    return asyncio.run(_session(port, proc, topics, read))


def mcap_content(path: Path) -> tuple[dict[str, dict], dict[str, dict[int, list[bytes]]]]:
    """run.mcap's channels by topic (encoding, schema name, encoding, text) and each topic's
    message bytes by log time."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {}
        for c in summary.channels.values():
            s = summary.schemas[c.schema_id]
            channels[c.topic] = {"encoding": c.message_encoding, "schemaName": s.name,
                                 "schemaEncoding": s.encoding, "schema": s.data.decode()}
        messages: dict[str, dict[int, list[bytes]]] = {}
        for _, channel, msg in reader.iter_messages():
            messages.setdefault(channel.topic, {}).setdefault(msg.log_time, []).append(
                bytes(msg.data))
    return channels, messages


def assert_port_released(port: int) -> None:
    with socket.socket() as s, pytest.raises(ConnectionRefusedError):
        s.connect((live.HOST, port))
    live.check_available(port)  # binds it, as the next run's server would


def test_realtime_live_view_serves_run_mcap(tmp_path: Path) -> None:
    """A realtime run in process: a client connected during the run gets the MCAP's topics,
    schemas, bytes and log times, decoded: poses, depth images, the obstacles."""
    port = free_port()
    proc = start_run(tmp_path / "run", port, "--transport", "inproc", "--mode", "realtime",
                     "--duration", "6")
    try:
        got = client(port, proc)
    finally:
        code, out, err = finish(proc, 60)
    assert code == 0, err
    assert f"live view: ws://127.0.0.1:{port}" in err
    channels, messages = mcap_content(tmp_path / "run" / "run.mcap")
    advertised = {topic: {k: ch[k] for k in ("encoding", "schemaName", "schemaEncoding",
                                             "schema")}
                  for topic, ch in got["channels"].items()}
    # from the start: every topic the run can record (a collision's /plant/event too)
    topics = live_topics(cpsnav.load_scenario(CONFIG))
    assert {t: ch["schemaName"] for t, ch in advertised.items()} == topics
    assert {t: advertised[t] for t in channels} == channels  # run.mcap's topics and schemas
    assert set(channels) < set(topics) and "/plant/event" not in channels
    assert got["subscribed"] == set(WATCHED)
    counts = {topic: 0 for topic in WATCHED}
    for topic, t_ns, data in got["received"]:
        assert data in messages[topic].get(t_ns, []), (topic, t_ns)
        counts[topic] += 1
    assert all(counts.values()), (counts, got["said"])
    # decoded: the last pose received is the MCAP's at that time; a depth frame's pixels
    topic, t_ns, data = [r for r in got["received"] if r[0] == "/plant/pose"][-1]
    pose = json.loads(data)
    assert pose["frame_id"] == "world" and 0 < t_ns <= 6e9
    assert pose["timestamp"] == {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}
    assert pose["pose"]["position"]["x"] > 0.1  # the robot drives forward at about 0.25 m/s
    frame = json.loads(next(d for tp, _, d in got["received"] if tp == "/sensor/frame"))
    depth = np.frombuffer(base64.b64decode(frame["data"]), "<u2")
    assert (frame["encoding"], depth.size) == ("16UC1", frame["width"] * frame["height"])
    assert depth.max() > 0
    scene = json.loads(next(d for tp, _, d in got["received"] if tp == "/scene"))
    assert {len(scene["entities"][0]["cubes"]), len(scene["entities"][0]["cylinders"])} == {1}
    assert_port_released(port)


def test_live_changes_nothing_and_stops_with_the_run(tmp_path: Path) -> None:
    """Lockstep over Zenoh (the server in the recorder process) with a client that subscribes
    to everything and then reads nothing, and in process without any client: the content hash
    of a run without --live; each server stops and frees its port."""
    config = cpsnav.load_scenario(CONFIG, run={"duration_s": 10.0})
    plain = cpsnav.run(config, tmp_path / "plain", transport="inproc")
    port = free_port()
    absent = cpsnav.run(config, tmp_path / "absent", transport="inproc", live_port=port)
    assert_port_released(port)
    port = free_port()
    proc = start_run(tmp_path / "slow", port, "--duration", "10", "--transport", "zenoh")
    try:
        got = client(port, proc, topics=None, read=False)
    finally:
        code, out, err = finish(proc, 180)
    assert code == 0, err
    assert got["subscribed"] == set(live_topics(config))  # every channel, from the start
    assert got["received"], "the slow client got nothing at all"
    slow = json.loads((tmp_path / "slow" / "summary.json").read_text())
    assert plain.completed and absent.completed and slow["status"] == "completed"
    assert absent.content_hash == slow["content_hash"] == plain.content_hash
    assert_port_released(port)


async def _first_message(port: int, topic: str) -> tuple[int, bytes]:
    async with websockets.connect(live.url(port), subprotocols=[SUBPROTOCOL], proxy=None,
                                  open_timeout=5) as ws:
        await ws.recv()  # serverInfo
        [channel] = [c for c in json.loads(await ws.recv())["channels"] if c["topic"] == topic]
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": 1, "channelId": channel["id"]}]}))
        frame = await asyncio.wait_for(ws.recv(), 10)
        return struct.unpack_from("<Q", frame, 5)[0], bytes(frame[13:])


def test_a_client_that_comes_later_gets_the_obstacles(tmp_path: Path) -> None:
    """/scene is written once, at t = 0; a client subscribing afterwards is sent it again."""
    config = cpsnav.load_scenario(CONFIG)
    server = live.LiveServer(free_port(), live_topics(config))
    out = live.LiveOut(mcap_out.McapOut(open(tmp_path / "run.mcap", "wb")), server,
                       frozenset({"/scene"}))
    scene = mcap_out.to_json(mcap_out.scene_update(config.world))
    try:
        out.write(out.channel("/scene", "foxglove.SceneUpdate"), 0, scene)
        pose = out.channel("/plant/pose", "foxglove.PoseInFrame")
        out.write(pose, 10_000_000, b"{}")
        assert asyncio.run(_first_message(server.port, "/scene")) == (0, scene)
        assert asyncio.run(_first_message(server.port, "/scene")) == (0, scene)  # each client
    finally:
        out.close()


SLOW_CLIENT = """
import asyncio, json, sys, websockets
async def main():
    ws = await websockets.connect(sys.argv[1], subprotocols=[sys.argv[2]], proxy=None,
                                  max_queue=1)
    await ws.recv()
    channel = json.loads(await ws.recv())["channels"][0]["id"]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1,
                                                                    "channelId": channel}]}))
    print("subscribed", flush=True)
    await asyncio.sleep(600)
asyncio.run(main())
"""


def test_stop_does_not_wait_for_a_client_that_does_not_read() -> None:
    """foxglove-sdk's own stop waits about 50 s for such a client; ours frees the port."""
    server = live.LiveServer(free_port(), {})
    port = server.port
    client = subprocess.Popen([sys.executable, "-c", SLOW_CLIENT, live.url(port), SUBPROTOCOL],
                              stdout=subprocess.PIPE, text=True)
    try:
        channel = server.channel("/sensor/frame", "foxglove.RawImage")
        assert client.stdout.readline() == "subscribed\n"
        data = b'{"data":"' + b"A" * 200_000 + b'"}'
        for k in range(2000):  # 400 MB: far more than the client's socket takes
            server.log(channel, k, data)
        started = time.monotonic()
        server.stop()
        took = time.monotonic() - started
    finally:
        client.kill()
        client.wait()
    assert took < live.STOP_WAIT_S + 5.0, f"stop took {took:.1f} s"
    assert_port_released(port)


def test_a_taken_port_is_refused_before_the_run(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind((live.HOST, 0))
        taken.listen()
        port = taken.getsockname()[1]
        code, _, err = finish(start_run(tmp_path / "run", port), 60)
    assert code == 2
    assert f"--live-port {port}: 127.0.0.1:{port} is not free" in err
    assert [p.name for p in tmp_path.rglob("*")] == ["run"]  # nothing started: no run written


def _layout_paths(node, found: list[str]) -> list[str]:
    """Every topic path the layout names: plot and state series, image and 3D topics."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("value", "imageTopic") and isinstance(value, str):
                found.append(value)
            elif key == "topics" and isinstance(value, dict):
                found.extend(value)
            else:
                _layout_paths(value, found)
    elif isinstance(node, list):
        for item in node:
            _layout_paths(item, found)
    return found


def test_layout_file_names_topics_and_fields_of_a_run(tmp_path: Path) -> None:
    """Structural only (no Foxglove here): the shipped file is the layout the code builds,
    and each path in it is a topic of a run's MCAP, a field of its schema, a link of the run."""
    shipped = (ROOT / live.LAYOUT).read_bytes()
    assert shipped == foxglove_layout.layout_json()
    layout = json.loads(shipped)
    panels = {p["panelType"] for p in _find(layout, "panelType")}
    assert panels == {"ThreeDee", "Image", "Plot", "StateTransitions"}
    summary = cpsnav.run(cpsnav.load_scenario(CONFIG, run={"duration_s": 2.0}), tmp_path,
                         transport="inproc")
    channels, _ = mcap_content(tmp_path / "run.mcap")
    paths = _layout_paths(layout["content"], [])
    assert {p.split(".")[0].split("{")[0] for p in paths} == set(WATCHED)
    for path in paths:
        m = re.fullmatch(r'(/[\w/]+)(?:\{link=="([^"]+)"\})?(?:\.(\w+))?', path)
        assert m, path
        topic, link, field = m.groups()
        schema = json.loads(channels[topic]["schema"])
        if field:
            assert field in schema["properties"], path
        if link:
            assert link in summary.links, path
    three_d = next(p for p in _find(layout, "panelType") if p["panelType"] == "ThreeDee")
    assert {channels[t]["schemaName"] for t in three_d["config"]["topics"]} == {
        "foxglove.PoseInFrame", "foxglove.SceneUpdate"}


def _find(node, key: str) -> list[dict]:
    if isinstance(node, dict):
        return ([node] if key in node else []) + [d for v in node.values() for d in _find(v, key)]
    if isinstance(node, list):
        return [d for v in node for d in _find(v, key)]
    return []
