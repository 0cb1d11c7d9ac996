"""The recorder in its own process: the Zenoh launcher's Sink, off the hub's CPU and GIL.

`RecorderProcess(command, out_dir, config_path, meta)` starts the recorder process (the
launcher's `command`: `python -m agents.recorder`, whose body is `main` here) and is a
Sink with the Recorder's `status()`, `flush()` and `finish()`; the process runs the
Recorder (cpsnav.record.recorder) on what it receives (with `--live-port N` it also serves
the recording live to Foxglove, cpsnav.record.live):
- Sink calls (realtime: the hub's relay makes them) only queue: a writer thread ships them
  in batches down the process's stdin (pickle protocol 5, payloads as out-of-band buffers,
  so a depth frame is written once, never re-encoded);
- lockstep: after `attach_bus(connect, prefix)` the process subscribes to the agents'
  bulk batches itself (`<prefix>/out/*/bulk`, cpsnav.runtime.wire), records their emits (a
  depth frame it does not write comes as its digest, cpsnav.runtime.outbox; one it writes
  must come in full) and fates, follows every node's progress, and says when every node has
  run its last step;
  on `stop` (an interrupt) it picks the stop time T (its reply `stop_ns`), records no emit
  after T (counted: the summary's emits_after_stop) and says `finished` once every node
  has run its steps up to T.
The process answers on stdout, one JSON object a line: its status (about 4 Hz, with the
progress), `finished`, `flushed` when asked, an `error` (a malformed message from the
launcher: skipped, and the run aborts), and the summary at the end. A bulk from the bus that
its node cannot have sent (cpsnav.runtime.inbound: garbage, a progress beyond the node's last
step) is dropped and counted in the summary's `malformed_dropped`, never fatal. It runs in
its own process group (Ctrl-C at the terminal reaches the launcher, which finishes the
recording) with a lower CPU priority: it records in the time the simulation leaves. If the
launcher disappears (its input ends; its stdout may break first), it finishes the file
with status aborted and the error "launcher gone".
"""

import argparse
import json
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from channel.records import FateRecord
from cpsnav.errors import MessageError, RecorderFailure, Rejected
from cpsnav.graph import end_ns
from cpsnav.messages import DepthFrame, Message, decode, encode
from cpsnav.node import final_progress
from cpsnav.runtime import inbound, shm, wire
from cpsnav.runtime.inbound import Drops
from cpsnav.runtime.procs import CHILD_ENV, describe_exit
from cpsnav.runtime.stats import cpu_s, process_usage

STATUS_EVERY_S = 0.25
NICE = 5  # the process's niceness increment: recording yields to the simulation
BATCH = 256  # queued calls per write at most
_HEAD = struct.Struct("<II")  # pickle length, number of out-of-band buffers
_FINISH_TIMEOUT_S = 120.0
STOP_GRID_NS = 100_000_000  # an interrupt's stop time is a multiple of this (a round time)


# --- framing (both ends) --------------------------------------------------------------------


def write_batch(fd: int, items: list[tuple]) -> None:
    """One batch on `fd`: head, pickle, then the out-of-band buffers, in full."""
    buffers: list[pickle.PickleBuffer] = []
    data = pickle.dumps(items, protocol=5, buffer_callback=buffers.append)
    raws = [b.raw() for b in buffers]
    head = _HEAD.pack(len(data), len(raws)) + struct.pack(f"<{len(raws)}Q",
                                                          *(r.nbytes for r in raws))
    views = [memoryview(p) for p in (head, data, *raws) if len(p)]
    while views:  # writev may write less than asked: go on from there
        n = os.writev(fd, views)
        while n:
            if n >= len(views[0]):
                n -= len(views.pop(0))
            else:
                views[0], n = views[0][n:], 0


def _read_exactly(stream, n: int) -> bytes | None:
    buf = bytearray(n)
    view, got = memoryview(buf), 0
    while got < n:
        k = stream.readinto(view[got:])
        if not k:
            return None
        got += k
    return bytes(buf)


def read_batch(stream) -> list[tuple] | None:
    """The next batch from a raw binary stream; None at its end."""
    head = _read_exactly(stream, _HEAD.size)
    if head is None:
        return None
    size, n = _HEAD.unpack(head)
    lengths = struct.unpack(f"<{n}Q", _read_exactly(stream, 8 * n) or b"") if n else ()
    data = _read_exactly(stream, size)
    buffers = [_read_exactly(stream, k) if k else b"" for k in lengths]
    if data is None or any(b is None for b in buffers):
        return None
    return pickle.loads(data, buffers=buffers)


# --- the launcher's side ------------------------------------------------------------------


class RecorderProcess:
    """A Sink whose Recorder runs in a child process; `finish()` returns its summary."""

    def __init__(self, command: list[str], out_dir: Path, config_path: Path,
                 meta: dict[str, Any]):
        self.out_dir = Path(out_dir)
        self._log = self.out_dir / "logs" / "recorder.log"
        self._log.parent.mkdir(parents=True, exist_ok=True)
        with open(self._log, "wb") as err:
            self._proc = subprocess.Popen(
                [*command, "--out", str(self.out_dir), "--config", str(config_path),
                 "--meta", json.dumps(meta, default=str)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, process_group=0,
                env={**os.environ, **CHILD_ENV},
            )
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._status: dict[str, Any] = {}
        self.progress_ns = 0  # lockstep over the bus: every node has run every step before
        self.finished = threading.Event()  # ... and every node has run its last step
        self._replies: queue.SimpleQueue = queue.SimpleQueue()  # flushed, summary
        self._error: str | None = None
        self._flushes = 0
        self._writer = threading.Thread(target=self._write, name="recorder-writer", daemon=True)
        self._reader = threading.Thread(target=self._read, name="recorder-reader", daemon=True)
        self._writer.start()
        self._reader.start()

    @property
    def pid(self) -> int | None:
        """The recorder process's id while it runs, else None."""
        return self._proc.pid if self._proc.poll() is None else None

    # Sink
    def on_emit(self, node: str, port: str, t_ns: int, seq: int, msg: Message | None,
                payload: bytes | None) -> None:
        data = encode(msg) if payload is None else payload
        self._queue.put(("emit", node, port, t_ns, seq, pickle.PickleBuffer(data)))

    def on_fate(self, edge: str, record: FateRecord) -> None:
        self._queue.put(("fate", edge, record))

    def on_fates(self, routed: Iterable[tuple[str, FateRecord]]) -> None:
        for edge, record in routed:
            self.on_fate(edge, record)

    def attach_bus(self, connect: str, prefix: str, auth: Path | None = None,
                   router: bool = False, insecure: bool = False,
                   certs: Path | None = None) -> None:
        """Lockstep: record the agents' batches straight from the bus (`connect`, the run's
        key `prefix`, its credentials file `auth`, named over the private pipe; `router`:
        `connect` is the run's router, cpsnav.zenoh_session.join_config; `certs`: mutual
        TLS with it as `launcher`); the process's
        liveliness token `<prefix>/alive/recorder` says it listens, and `finished` is set
        once every node has run its last step."""
        self._queue.put(("bus", connect, prefix, auth, router, insecure, certs))

    def status(self) -> dict[str, Any]:
        """The recorder's latest status (sim time, losses, monitor state so far)."""
        return dict(self._status)

    def check(self) -> None:
        """Raise RecorderFailure if the process reported an error or exited."""
        if self._proc.poll() is not None:
            raise RecorderFailure(f"the recorder process exited "
                                  f"({describe_exit(self._proc.returncode)}){self._tail()}")
        if self._error is not None:
            raise RecorderFailure(f"recorder: {self._error}")

    def flush(self, timeout_s: float = _FINISH_TIMEOUT_S) -> None:
        """Wait until the process has recorded every call so far and written it to the file
        (`status()` is then up to date)."""
        self._flushes += 1
        self._queue.put(("flush", self._flushes))
        self._expect("flushed", timeout_s)

    def stop(self, timeout_s: float) -> int | None:
        """Lockstep, an interrupt: the step time T at which the run now ends (see
        _BusFeed.stop); None if the bus is not attached. `finished` is set once every node
        has run its steps up to T."""
        self._queue.put(("stop",))
        return self._expect("stop_ns", timeout_s)

    def finish(self, status: str, error: str | None, timing: dict[str, Any]) -> dict[str, Any]:
        """Finish the recording (see Recorder.finish) and return the summary."""
        self._queue.put(("finish", status, error, timing))
        try:
            return self._expect("summary", _FINISH_TIMEOUT_S)
        finally:
            self._writer.join(_FINISH_TIMEOUT_S)
            try:
                self._proc.wait(_FINISH_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()

    def _expect(self, key: str, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                reply = self._replies.get(timeout=0.1)
            except queue.Empty:
                if self._proc.poll() is not None and self._replies.empty():
                    self.check()
                if time.monotonic() > deadline:
                    raise RecorderFailure(f"no {key!r} from the recorder in {timeout_s:g} s"
                                          f"{self._tail()}") from None
                continue
            if key in reply and (key != "flushed" or reply[key] == self._flushes):
                return reply[key]

    def _write(self) -> None:
        fd = self._proc.stdin.fileno()
        try:
            while True:
                items = [self._queue.get()]
                while len(items) < BATCH:
                    try:
                        items.append(self._queue.get_nowait())
                    except queue.Empty:
                        break
                write_batch(fd, items)
                if items[-1][0] == "finish":
                    break
        except OSError as e:  # the process died: check() says so
            self._error = self._error or f"writing to the recorder failed: {e}"
        finally:
            self._proc.stdin.close()

    def _read(self) -> None:
        for line in self._proc.stdout:
            reply = json.loads(line)
            self._status = reply.get("status", self._status)
            self.progress_ns = reply.get("progress_ns", self.progress_ns)
            if reply.get("finished"):
                self.finished.set()
            if "error" in reply:
                self._error = self._error or reply["error"]
            if "flushed" in reply or "summary" in reply or "stop_ns" in reply:
                self._replies.put(reply)

    def _tail(self) -> str:
        try:
            text = self._log.read_text(errors="replace").strip()
        except OSError:
            return ""
        return f"; its last output:\n{text[-2000:]}" if text else ""


# --- the process ----------------------------------------------------------------------------


def _reply(out, obj: dict) -> None:
    """One line to the launcher; once it is gone (a broken pipe) the lines go to /dev/null,
    and the recording goes on until its input ends."""
    try:
        out.write(json.dumps(obj, default=str).encode() + b"\n")
        out.flush()
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, out.fileno())
        os.close(devnull)


class _BusFeed:
    """The agents' lockstep batches, straight from the bus: each emit and fate to the
    recorder, each node's progress followed."""

    def __init__(self, config, recorder, out, connect: str, prefix: str, auth: Path | None,
                 router: bool, insecure: bool, certs: Path | None, queue_):
        from cpsnav.zenoh_session import join_config, subscribe_queue

        self.recorder, self.out = recorder, out
        from cpsnav.nodes import resolve_graph

        graph = resolve_graph(config)
        self.keeps_frame = config.recording.keeps_frame
        self.outputs = {n: node.spec.outputs for n, node in graph.nodes.items()}
        self.edge_names = [e.label for e in config.graph.edges]
        self.end_ns = end_ns(config)
        self.progress = dict.fromkeys(config.graph.nodes, 0)
        self.final = {n: final_progress(node.rate_hz, self.end_ns)
                      for n, node in graph.nodes.items()}
        self.drops = Drops("recorder")
        self.stop_ns: int | None = None  # an interrupt: the run ends at this step time
        self.after_stop = 0  # emits after stop_ns, not recorded
        self.reported = False
        self.cpu_start: float | None = None  # CPU seconds at the first bulk: the run's start
        self.session = shm.open_cleaned_at_exit(join_config(connect, auth, router, insecure,
                                                            certs))
        self._sub = subscribe_queue(self.session, wire.out_key(prefix, "*", "bulk"),
                                    lambda received: queue_.put(("sample", received)))
        self._token = self.session.liveliness().declare_token(wire.alive_key(prefix, "recorder"))

    def take(self, received: tuple[str, bytes, bytes, int]) -> None:
        key, att, payload, _ = received
        if self.cpu_start is None:
            self.cpu_start = cpu_s()
        node = wire.split_key(key)[0]
        try:
            head = inbound.envelope(att, (wire.BatchHeader,))
            chunks = self._check(node, head, payload)
        except Rejected as e:  # dropped and counted (the summary's malformed_dropped)
            self.drops.count(key.split("/", 2)[2], e)
            return
        stop = self._until
        for item, data in zip(head.emits, chunks, strict=True):
            if item.t_ns > stop:
                self.after_stop += 1
                continue
            if item.digest:
                self.recorder.on_digest(node, item.port, item.t_ns, item.seq, data.hex())
            else:
                _record_emit(self.recorder, self.out, node, item.port, item.t_ns, item.seq,
                             data)
        for f in head.fates:
            if head.emits[f.emit].t_ns > stop:
                continue
            edge = self.edge_names[f.edge]
            self.recorder.on_fate(edge, FateRecord(edge, f.seq, f.t_send, f.fate, f.state,
                                                   f.t_deliver))
        self.progress[node] = head.progress
        self._check_finished()

    @property
    def _until(self) -> int:
        """The last step time recorded: the end, or an interrupt's stop time."""
        return self.end_ns if self.stop_ns is None else self.stop_ns

    def _check_finished(self) -> None:
        if not self.reported and min(self.progress.values()) > self._until:
            self.reported = True
            _reply(self.out, {"finished": True, **self.state()})

    def stop(self) -> int:
        """An interrupt: the run ends at the step time T returned, the first multiple of
        STOP_GRID_NS (at most the end) at or after every node's progress so far, so nothing
        recorded yet lies beyond it; emits after T are not recorded (counted), and
        `finished` is said once every node has run its steps up to T."""
        front = max(self.progress.values())
        self.stop_ns = min(self.end_ns, -(-front // STOP_GRID_NS) * STOP_GRID_NS)
        self._check_finished()
        return self.stop_ns

    def _check(self, node: str, head: wire.BatchHeader, payload: bytes) -> list[bytes]:
        """The emits' bytes of a bulk of `node`; Rejected if `node` cannot have sent it."""
        if node not in self.progress:
            raise Rejected("sender", f"{node} is no node of the run")
        last, final = self.progress[node], self.final[node]
        if not last <= head.progress <= final:
            raise Rejected("progress", f"{head.progress} ns outside [{last}, {final}]")
        if any(not last <= i.t_ns < head.progress for i in head.emits):
            raise Rejected("time", f"an emit outside [{last}, {head.progress}) ns")
        outputs = self.outputs[node]
        if any(i.digest and (outputs.get(i.port) is not DepthFrame or self.keeps_frame(i.seq))
               for i in head.emits):
            raise Rejected("envelope", "a digest where the recorder writes the message")
        try:
            chunks = wire.split_payload(payload, head.emits)
        except MessageError as e:
            raise Rejected("envelope", str(e)) from e
        if any(f.emit >= len(chunks) or f.edge >= len(self.edge_names) for f in head.fates):
            raise Rejected("sender", "a fate refers to no emit or edge of the run")
        return chunks

    def state(self) -> dict[str, Any]:
        return {"status": self.recorder.status(), "progress_ns": min(self.progress.values())}

    def close(self) -> None:
        from cpsnav.zenoh_session import close_quietly

        close_quietly(self.session)


def _record_emit(recorder, out, node: str, port: str, t_ns: int, seq: int, data: bytes) -> None:
    try:
        msg = decode(data)
    except MessageError as e:  # skipped, and said: the launcher aborts the run
        _reply(out, {"error": f"{node}: malformed message on port {port} at t={t_ns} ns: {e}"})
        return
    recorder.on_emit(node, port, t_ns, seq, msg, data)


def _read_input(inp, queue_: queue.SimpleQueue) -> None:
    while (batch := read_batch(inp)) is not None:
        queue_.put(("pipe", batch))
    queue_.put(("end",))


def serve(recorder, config, meta: dict[str, Any], inp, out) -> int:
    """Record what comes from `inp` (and from the bus once attached); replies on `out`. 0
    once finished, 1 if the input ended first (the recording is then finished as aborted)."""
    inputs: queue.SimpleQueue = queue.SimpleQueue()
    threading.Thread(target=_read_input, args=(inp, inputs), daemon=True).start()
    bus: _BusFeed | None = None
    last_status = 0.0
    try:
        while (item := inputs.get())[0] != "end":
            if item[0] == "sample":
                bus.take(item[1])
            for call in item[1] if item[0] == "pipe" else ():
                kind = call[0]
                if kind == "emit":
                    _record_emit(recorder, out, *call[1:])
                elif kind == "fate":
                    recorder.on_fate(call[1], call[2])
                elif kind == "bus":
                    bus = _BusFeed(config, recorder, out, *call[1:], inputs)
                elif kind == "stop":
                    _reply(out, {"stop_ns": None if bus is None else bus.stop()})
                elif kind == "flush":
                    recorder.flush()
                    _reply(out, {"flushed": call[1], "status": recorder.status()})
                elif kind == "finish":
                    _, status, error, timing = call
                    usage = process_usage()
                    if bus is not None and bus.cpu_start is not None:
                        usage["cpu_run_s"] = usage["cpu_s"] - bus.cpu_start
                    timing = {**timing, "recorder_cpu_s": time.process_time(),
                              "process_usage": {**timing.get("process_usage", {}),
                                                "recorder": usage}}
                    if bus is not None and bus.stop_ns is not None:
                        timing["emits_after_stop"] = bus.after_stop
                    if bus is not None and bus.drops.counts:
                        timing["malformed_dropped"] = {**timing.get("malformed_dropped", {}),
                                                       "recorder": bus.drops.counts}
                    _reply(out, {"summary": recorder.finish(status, error, timing)})
                    return 0
            now = time.monotonic()
            if now - last_status >= STATUS_EVERY_S:
                _reply(out, bus.state() if bus is not None else {"status": recorder.status()})
                last_status = now
        s = recorder.status()
        recorder.finish("aborted", "launcher gone: its pipe closed before the run finished",
                        {"mode": meta.get("mode", "unknown"), "transport": "zenoh",
                         "sim_time_s": s.get("sim_time_s", 0.0), "wall_time_s": 0.0})
        return 1
    finally:
        if bus is not None:
            bus.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.recorder",
                                description="the recorder process of a Zenoh run")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--config", required=True, type=Path, help="the resolved config (JSON)")
    p.add_argument("--meta", default="{}", help="run metadata (a JSON object)")
    p.add_argument("--live-port", type=int, help="also serve the recording live to Foxglove on "
                                                  "127.0.0.1:PORT (cpsnav.record.live)")
    args = p.parse_args(argv)
    from cpsnav.config import ScenarioConfig
    from cpsnav.record.recorder import Recorder

    os.nice(NICE)
    config = ScenarioConfig.model_validate_json(args.config.read_text())
    meta = json.loads(args.meta)
    recorder = Recorder(args.out, config, meta, args.live_port)
    return serve(recorder, config, meta, sys.stdin.buffer.raw, sys.stdout.buffer)
