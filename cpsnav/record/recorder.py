"""The recorder: the Sink both buses report to (cpsnav.runtime.sink.Sink).

State: the open DIR/run.mcap, the content hash, the summary builder, per-topic counters.
Inputs: every emit (node, port, t_ns, seq, msg, payload; or a depth frame that run.mcap does not
keep by the digest of its payload, `on_digest`) and every edge decision.
Outputs: DIR/run.mcap (all topics, fates, monitor signals, the scene, run metadata; log time =
simulated time), DIR/summary.json at `finish`, `content_hash`, `status()`.
Parameters: config.recording (mode, depth_every_n, depth_scale, flush_s). With mode `summary`
or `none` no run.mcap is opened and nothing is encoded for it (the summary and content hash
are built as in `full`); `none` is the launcher's business (it runs in a folder it removes).
`live_port` (mode full only): also serve every message of run.mcap live to Foxglove on
127.0.0.1:live_port (cpsnav.record.live).

Topics: /<node>/<port> for every emit (so /sensor/frame holds the depth images, and
/monitor/signals and /monitor/holds the monitor's samples and loss holds), /<node>/<port>/pose
beside each Reference topic (ours: its reference (24) as a foxglove.PoseInFrame, for the 3D
view), /channel/fates (the FateRecords of the edges with a channel), /scene (the obstacles,
once at t = 0), /faults (the start and end of each of the scenario's faults, cpsnav.faults,
written once the recorded stream has reached its time, so an aborted run lists only what
happened). An ideal edge (`channel: null`) delivers every message at once, so its fates
say nothing the emits do not: they are counted (summary.json links) and hashed like every
fate, but not written to run.mcap.
Depth frames are hashed in full but recorded every depth_every_n-th (by the emit's seq), scaled
by depth_scale. The file is flushed (the chunk in progress closed and written) when flush_s of
wall time has passed at an emit, fate or status() call, and by `flush()`: a kill -9 loses at
most that much.
Calls may come from several threads: one lock serialises them.
"""

import json
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

from channel.records import FateRecord
from cpsnav.atomic import write_json_atomic
from cpsnav.config import ScenarioConfig
from cpsnav.faults import events
from cpsnav.messages import DepthFrame, Message, Pose, Reference, encoded_parts
from cpsnav.nodes import resolve_graph
from cpsnav.record import live, mcap_out
from cpsnav.record.hashing import ContentHash
from cpsnav.record.summary import SummaryBuilder, check_timing
from cpsnav.rundir import MCAP_NAME, SUMMARY_NAME
from cpsnav.versions import HASHED, versions

RUN_METADATA = "cpsnav.run"
META_METADATA = "cpsnav.meta"
SCENE_TOPIC = "/scene"
FATES_TOPIC = "/channel/fates"
FAULTS_TOPIC = "/faults"
_clock = time.monotonic


def _as_text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, default=str)


_FOXGLOVE_SCHEMA = {Pose: "foxglove.PoseInFrame", DepthFrame: "foxglove.RawImage"}


def _schema_of(cls: type) -> str:
    return _FOXGLOVE_SCHEMA.get(cls) or f"cpsnav.{cls.__name__}"


def live_topics(config: ScenarioConfig) -> dict[str, str]:
    """Every topic a run of `config` can record, with its schema name: the live server
    advertises them all from its start (a channel added while a client connects can be
    refused to it: foxglove-sdk 0.30 answers its subscription "Unknown channel ID")."""
    topics = {SCENE_TOPIC: "foxglove.SceneUpdate"}
    for name, node in resolve_graph(config).nodes.items():
        for port, cls in node.spec.outputs.items():
            topics[f"/{name}/{port}"] = _schema_of(cls)
            if cls is Reference:
                topics[f"/{name}/{port}/pose"] = "foxglove.PoseInFrame"
    if any(e.channel is not None for e in config.graph.edges):
        topics[FATES_TOPIC] = mcap_out.FATE_SCHEMA
    if config.faults:
        topics[FAULTS_TOPIC] = mcap_out.FAULT_SCHEMA
    return {topic: schema for topic, schema in topics.items() if schema in mcap_out.SCHEMAS}


class Recorder:
    """Records one run into `out_dir` (run.mcap now, summary.json at `finish`)."""

    def __init__(self, out_dir: str | Path, config: ScenarioConfig, meta: dict[str, Any],
                 live_port: int | None = None):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.config = config
        rec = config.recording
        self._keeps_frame, self._scale = rec.keeps_frame, rec.depth_scale
        self._flush_s = rec.flush_s
        self._lock = threading.Lock()
        self._hash = ContentHash()
        self._summary = SummaryBuilder()
        self._channels: dict[tuple[str, str], int] = {}  # (node, port) -> channel id
        self._poses: dict[tuple[str, str], int] = {}  # (node, port) of a Reference -> its pose's
        self._fates = 0
        self._ideal = frozenset(e.label for e in config.graph.edges if e.channel is None)
        self._closed = False
        self._fault_events = events(config.faults)  # those not written yet, in time order
        self._out: mcap_out.McapOut | live.LiveOut | None = None  # run.mcap, in mode full only
        self._last_flush = _clock()
        if rec.mode == "full":
            self._open(meta, live_port)
        elif live_port is not None:
            raise ValueError(f"a live view serves run.mcap's messages: recording.mode "
                             f"{rec.mode!r} has none")

    def _open(self, meta: dict[str, Any], live_port: int | None) -> None:
        """Open run.mcap (and the live server) with the run's metadata and the scene."""
        config = self.config
        server = None if live_port is None else live.LiveServer(live_port, live_topics(config))
        try:
            out = mcap_out.McapOut(open(self.mcap_path, "wb"))
        except BaseException:
            if server is not None:
                server.stop()
            raise
        self._out = out if server is None else live.LiveOut(out, server, frozenset({SCENE_TOPIC}))
        self._out.metadata(RUN_METADATA, {
            "config": config.model_dump_json(by_alias=True),
            "seed": str(config.run.seed),
            **versions((*HASHED, "eclipse-zenoh", "mcap")),
        })
        if meta:
            self._out.metadata(META_METADATA, {str(k): _as_text(v) for k, v in meta.items()})
        self._out.write(self._out.channel(SCENE_TOPIC, "foxglove.SceneUpdate"), 0,
                        mcap_out.to_json(mcap_out.scene_update(config.world)))
        self._out.flush()
        self._last_flush = _clock()

    @property
    def mcap_path(self) -> Path:
        return self.out_dir / MCAP_NAME

    @property
    def summary_path(self) -> Path:
        return self.out_dir / SUMMARY_NAME

    # --- Sink ------------------------------------------------------------------------------

    def on_emit(self, node: str, port: str, t_ns: int, seq: int, msg: Message,
                payload: bytes | None) -> None:
        parts = encoded_parts(msg) if payload is None else (payload,)
        with self._lock:
            self._check_open()
            self._hash.add_emit(t_ns, node, port, seq, parts)
            self._summary.add_emit(t_ns, msg)
            if self._out is not None:
                self._record(node, port, t_ns, seq, msg)
                self._record_faults(t_ns)
                self._maybe_flush()

    def on_digest(self, node: str, port: str, t_ns: int, seq: int, digest: str) -> None:
        """An emit known only by the hex `digest` of its payload (cpsnav.payload_digest): a
        depth frame that run.mcap does not keep (RecordingConfig.keeps_frame), which the
        content hash takes as it is and the summary only by its time (ours: the Zenoh bulks
        carry such a frame so, cpsnav.runtime.outbox)."""
        with self._lock:
            self._check_open()
            self._hash.add_digest(t_ns, node, port, seq, digest)
            self._summary.add_time(t_ns)
            if self._out is not None:
                self._record_faults(t_ns)
                self._maybe_flush()

    def on_fate(self, edge: str, record: FateRecord) -> None:
        self.on_fates(((edge, record),))

    def on_fates(self, routed: Iterable[tuple[str, FateRecord]]) -> None:
        """Several edge decisions, (edge, record) in order (one lock for them all)."""
        with self._lock:
            self._check_open()
            for edge, record in routed:
                text = self._hash.add_fate(record)
                self._summary.add_fate(record)
                if self._out is not None and edge not in self._ideal:
                    channel = self._out.channel(FATES_TOPIC, mcap_out.FATE_SCHEMA)
                    self._out.write_fate(channel, round(record.t_send * 1e9), record, text,
                                         self._fates)
                    self._fates += 1
                    self._maybe_flush()

    # --- live and final --------------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        """Sim time, losses and monitor state so far (also flushes the file when due)."""
        with self._lock:
            if not self._closed and self._out is not None:
                self._maybe_flush()
            return self._summary.status()

    def flush(self) -> None:
        """Write everything recorded so far to the file now."""
        with self._lock:
            self._check_open()
            if self._out is not None:
                self._out.flush()
            self._last_flush = _clock()

    @property
    def content_hash(self) -> str:
        """sha256 hex over the deterministic content so far (see cpsnav.record.hashing)."""
        with self._lock:
            return self._hash.hexdigest()

    def finish(self, status: Literal["completed", "aborted"], error: str | None,
               timing: dict[str, Any]) -> dict[str, Any]:
        """Close run.mcap, write summary.json atomically and return the summary.

        `timing`: mode, transport, sim_time_s, wall_time_s, and optional realtime statistics
        (copied into the summary under their own keys)."""
        if status not in ("completed", "aborted"):
            raise ValueError(f"status must be 'completed' or 'aborted', got {status!r}")
        check_timing(timing)
        with self._lock:
            self._check_open()
            if self._out is not None:
                self._record_faults(round(float(timing["sim_time_s"]) * 1e9))
            try:
                summary = self._summary.build(self.config, status, error, timing,
                                              self._hash.hexdigest())
            finally:
                if self._out is not None:
                    self._out.close()  # a readable file whatever happens
                self._closed = True
        write_json_atomic(self.summary_path, summary)
        return summary

    # --- internals -------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recorder of {self.out_dir} is finished")

    def _record(self, node: str, port: str, t_ns: int, seq: int, msg: Message) -> None:
        if isinstance(msg, DepthFrame):
            if not self._keeps_frame(seq):
                return
            depth = mcap_out.scaled_depth(msg.depth_mm, self._scale)
            data = mcap_out.raw_image(t_ns, depth)
        elif isinstance(msg, Pose):
            data = mcap_out.to_json(mcap_out.pose_in_frame(t_ns, msg))
        else:
            data = mcap_out.message_data(msg)
        self._out.write(self._channel(node, port, msg), t_ns, data, seq)
        if isinstance(msg, Reference):
            pose = self._poses.get((node, port))
            if pose is None:
                pose = self._out.channel(f"/{node}/{port}/pose", "foxglove.PoseInFrame")
                self._poses[(node, port)] = pose
            self._out.write(pose, t_ns, mcap_out.to_json(mcap_out.reference_pose(t_ns, msg)), seq)

    def _record_faults(self, t_ns: int) -> None:
        """Write the fault events up to t_ns on /faults."""
        while self._fault_events and self._fault_events[0].t_ns <= t_ns:
            event = self._fault_events.pop(0)
            channel = self._out.channel(FAULTS_TOPIC, mcap_out.FAULT_SCHEMA)
            self._out.write(channel, event.t_ns, mcap_out.to_json(event.to_dict()), event.index)

    def _channel(self, node: str, port: str, msg: Message) -> int:
        """The channel of /<node>/<port> (registered with the schema of `msg` on first use)."""
        channel = self._channels.get((node, port))
        if channel is None:
            channel = self._out.channel(f"/{node}/{port}", _schema_of(type(msg)))
            self._channels[(node, port)] = channel
        return channel

    def _maybe_flush(self) -> None:
        now = _clock()
        if now - self._last_flush >= self._flush_s:
            self._out.flush()
            self._last_flush = now
