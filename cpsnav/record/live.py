"""The live view (ours): the recording served to Foxglove over its WebSocket protocol.

`LiveServer(port, topics)` is a foxglove-sdk WebSocket server on 127.0.0.1:port with a
context of its own (nothing else of the process logs into it) and the channels of `topics`
(topic -> schema name) made before it starts; `LiveOut(out, server, latched)` is
run.mcap's writer (cpsnav.record.mcap_out.McapOut) that also logs every message it writes on
the live channel of its topic: the same topic, schema (name, jsonschema), `json` encoding,
bytes and log time (simulated time) as in run.mcap, so a layout works on both. A latched
topic's last message (the recorder's /scene, written once at t = 0) is sent again to each
client that subscribes. Logging never waits on a client's connection: the server queues at
most `BACKLOG` messages per client and drops the oldest, so a slow or absent client changes
neither the run nor its recording (a log call that a client takes copies the message into
its queue: about 200 us for a depth image, benchmarks/live_overhead.py); `stop()` waits at
most STOP_WAIT_S for the clients. foxglove-sdk is an optional dependency (the `live` extra);
`check_available()` says when it is missing. Clients speak the subprotocol foxglove.sdk.v1
(foxglove-sdk 0.30).
"""

import socket
import threading
from typing import Any

from cpsnav.errors import ConfigError
from cpsnav.record.mcap_out import McapOut, fate_data, schema_data

HOST = "127.0.0.1"
DEFAULT_PORT = 8765
LAYOUT = "configs/foxglove/cpsnav.json"  # the Foxglove layout for these topics (in the repo)
BACKLOG = 1024  # messages queued per client (foxglove-sdk's default); the oldest go first
STOP_WAIT_S = 1.0  # how long stop() waits for the clients' connections to close


def url(port: int) -> str:
    return f"ws://{HOST}:{port}"


def check_available(port: int) -> None:
    """ConfigError if foxglove-sdk is missing or HOST:port is taken (before a run starts)."""
    try:
        import foxglove  # noqa: F401
    except ImportError as e:
        raise ConfigError("--live needs the foxglove-sdk package: "
                          "pip install -e '.[live]'") from e
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            probe.bind((HOST, port))
        except OSError as e:
            raise ConfigError(f"--live-port {port}: {HOST}:{port} is not free ({e.strerror})") \
                from e


class LiveServer:
    """A Foxglove WebSocket server on HOST:port; `stop()` closes it and frees the port."""

    def __init__(self, port: int, topics: dict[str, str]):
        import foxglove
        from foxglove.websocket import ServerListener

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._latched: dict[int, tuple[Any, int, bytes]] = {}  # channel id -> last message
        self._channels = {topic: self._new_channel(topic, schema)
                          for topic, schema in topics.items()}

        latched = self._latched

        class _Resend(ServerListener):
            def on_subscribe(self, client, channel) -> None:
                last = latched.get(channel.id)
                if last is not None:  # logged from the callback: the new client receives it
                    live, t_ns, data = last
                    live.log(data, log_time=t_ns)

        try:
            self._server = foxglove.start_server(
                name="cpsnav", host=HOST, port=port, context=self._context,
                server_listener=_Resend(), message_backlog_size=BACKLOG)
        except RuntimeError as e:  # e.g. taken since check_available
            raise ConfigError(f"--live-port {port}: {e}") from e

    @property
    def port(self) -> int:
        return self._server.port

    def channel(self, topic: str, schema: str):
        """The live channel of `topic` (made now if it was not made at the start)."""
        channel = self._channels.get(topic)
        if channel is None or channel.schema_name() != schema:
            channel = self._channels[topic] = self._new_channel(topic, schema)
        return channel

    def _new_channel(self, topic: str, schema: str):
        """A live channel of `topic`: `json` messages of the jsonschema named `schema`."""
        return self._foxglove.Channel(
            topic, message_encoding="json", context=self._context,
            schema=self._foxglove.Schema(name=schema, encoding="jsonschema",
                                         data=schema_data(schema)))

    def log(self, channel, t_ns: int, data: bytes, latched: bool = False) -> None:
        if latched:
            self._latched[channel.id()] = (channel, t_ns, data)
        channel.log(data, log_time=t_ns)

    def stop(self) -> None:
        """Close the listener (the port is free at once) and the clients' connections. The
        SDK's stop waits until each client has taken what was queued for it, which a client
        that does not read never does (measured: about 50 s): it is waited for at most
        STOP_WAIT_S, and such a connection is left to end with the client or the process."""
        stopper = threading.Thread(target=self._server.stop, name="live-stop", daemon=True)
        stopper.start()
        stopper.join(STOP_WAIT_S)


class LiveOut:
    """McapOut's interface: run.mcap written by `out`, every message also served by `server`
    on its topic (the last one of each `latched` topic sent again to each client that
    subscribes); `close()` completes the file and stops the server."""

    def __init__(self, out: McapOut, server: LiveServer, latched: frozenset[str] = frozenset()):
        self._out, self._server, self._latched_topics = out, server, latched
        self._live: dict[int, tuple[Any, bool]] = {}  # run.mcap channel -> live one, latched

    def channel(self, topic: str, schema: str) -> int:
        cid = self._out.channel(topic, schema)
        if cid not in self._live:
            self._live[cid] = (self._server.channel(topic, schema), topic in self._latched_topics)
        return cid

    def write(self, channel: int, t_ns: int, data: bytes, sequence: int = 0) -> None:
        self._out.write(channel, t_ns, data, sequence)
        live, latched = self._live[channel]
        self._server.log(live, t_ns, data, latched)

    def write_fate(self, channel: int, t_ns: int, record, text: str, sequence: int) -> None:
        self.write(channel, t_ns, fate_data(record, text), sequence)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._out.metadata(name, data)

    def flush(self) -> None:
        self._out.flush()

    def close(self) -> None:
        try:
            self._out.close()
        finally:
            self._server.stop()
