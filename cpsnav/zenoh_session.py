"""The project's one home for Zenoh sessions: loopback peer configs, free ports, open and
close, liveliness watches, and the subscriber that hands samples to a queue.

Every session built here is a peer with multicast scouting off, listening and connecting on
127.0.0.1 only. Facts this relies on (DESIGN.md): a session with callback subscribers keeps
the process alive until closed, so `open_session` always closes it, and `close()` can raise
(a timeout), so the close is guarded.

A run's sessions authenticate each other (Zenoh usrpwd): `run_credentials()` makes the run's
secret, a file readable by its user only that is both the credentials every session presents
and the dictionary every session's listener checks. A session without them, or with wrong
ones, still opens, but no session of the run links with it: it hears and reaches nobody.

A run over several hosts goes through a router (`router_config`, `cpsnav router`): every
session of the run is then its client (`client_config`), and the credentials are a file the
user makes once (`write_credentials`, `cpsnav credentials FILE`) and copies to each host.
With a certificate folder (`certs`, made by `cpsnav certs DIR`) every session of such a run
links by mutual TLS as its certificate's name (cpsnav.deploy.tls): a node as itself, the hub
and the recorder as `launcher`, the router as `router`, which may also enforce an
access-control policy (`cpsnav deploy acl`). Every config is built by `session_config`.
"""

import json
import logging
import os
import secrets
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import zenoh

from cpsnav.deploy.tls import LAUNCHER, ROUTER, apply_acl, apply_tls, check_secure
from cpsnav.endpoints import check_endpoint, endpoint
from cpsnav.errors import ConfigError

log = logging.getLogger(__name__)
Received = tuple[str, bytes, bytes, int]  # key, attachment, payload, arrival monotonic ns
AUTH_ENV = "CPSNAV_ZENOH_AUTH"  # an agent's environment: the path of its run's credentials
CONNECT_TIMEOUT_S = 30.0  # a client retries its router this long (they may start together)
SHM_MIN = 1 << 16  # payloads from this size on go through shared memory (SharedPayloads)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_credentials(path: Path) -> Path:
    """Write new random credentials to `path`, which must not exist, mode 0600: one line
    `user:password`, a Zenoh usrpwd dictionary of one entry."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(f"cpsnav:{secrets.token_hex(32)}\n")
    return path


@contextmanager
def run_credentials() -> Iterator[Path]:
    """A new credentials file (`write_credentials`) in a private temporary folder, removed
    at the end."""
    with tempfile.TemporaryDirectory(prefix="cpsnav-auth-") as folder:  # mode 0700
        yield write_credentials(Path(folder) / "credentials")


def check_credentials(path: Path) -> Path:
    """`path`, a readable credentials file (`user:password`, one line) that only its owner
    may read or write; ConfigError otherwise."""
    try:
        mode = path.stat().st_mode
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"credentials {path}: {e.strerror}") from e
    if mode & 0o077:
        raise ConfigError(f"credentials {path}: readable or writable by others (mode "
                          f"{mode & 0o777:o}); chmod 600 it")
    user, colon, password = text.strip().partition(":")
    if not (user and colon and password) or "\n" in text.strip():
        raise ConfigError(f"credentials {path}: expected one line 'user:password' "
                          f"(cpsnav credentials FILE writes one)")
    return path


def env_credentials() -> Path | None:
    """The credentials file named in this process's environment (AUTH_ENV), if any."""
    value = os.environ.get(AUTH_ENV)
    return Path(value) if value else None


def _insert_auth(conf: zenoh.Config, auth: Path) -> None:
    """Present the credentials in `auth` and accept only peers that present them."""
    user, _, password = auth.read_text().strip().partition(":")
    for key, value in (("user", user), ("password", password), ("dictionary_file", str(auth))):
        conf.insert_json5(f"transport/auth/usrpwd/{key}", json.dumps(value))


def session_config(mode: str, listen: Sequence[str], connect: Sequence[str],
                   auth: Path | None = None, base: zenoh.Config | None = None,
                   certs: Path | None = None, name: str = LAUNCHER) -> zenoh.Config:
    """The config of every session cpsnav opens: `mode` ("peer", "client" or "router"), its
    listen and connect endpoints (checked by the caller), multicast scouting off, with
    `auth` (a credentials file) usrpwd authentication and with `certs` (a certificate
    folder) mutual TLS as `name` on its tls/ links. `base`: a config to start from (a
    zenohd config file's, `cpsnav router --config`)."""
    conf = zenoh.Config() if base is None else base
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # Zenoh's own shared-memory pool (16 MiB, made at the first put above the threshold)
    # only from SHM_MIN on, where SharedPayloads would have used one of its own: a bulk of
    # a few kB goes inline instead of making a node that sends no large payload map a pool
    conf.insert_json5("transport/shared_memory/transport_optimization/message_size_threshold",
                      str(SHM_MIN))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if auth is not None:
        _insert_auth(conf, auth)
    if certs is not None:
        apply_tls(conf, certs, name)
    return conf


def loopback_config(listen: Sequence[str] = (), connect: Sequence[str] = (),
                    auth: Path | None = None) -> zenoh.Config:
    """A peer config on 127.0.0.1 with multicast scouting off; with `auth` (a credentials
    file, `run_credentials`) it links only with peers that present the same credentials.

    With no `listen` endpoint the peer still listens, on a port the OS picks: peers that only
    connect to one hub learn each other's locators by gossip and link directly, which they
    need, since a peer does not forward other peers' declarations (tokens, subscribers).
    """
    listen = [check_endpoint(e, allow_port_zero=True) for e in listen] or [endpoint(0)]
    connect = [check_endpoint(e, allow_port_zero=False) for e in connect]
    conf = session_config("peer", listen, connect, auth)
    if auth is not None:
        # one side opens each gossiped link: two authenticated opens at once can both fail
        conf.insert_json5("scouting/gossip/autoconnect_strategy",
                          '{"peer": {"to_router": "always", "to_peer": "greater-zid"}}')
    return conf


def client_config(router: str, auth: Path | None, insecure: bool, certs: Path | None = None,
                  name: str = LAUNCHER) -> zenoh.Config:
    """A client of the router at `router` (retried for CONNECT_TIMEOUT_S): every message
    goes through the router. With `certs`, mutual TLS as `name`. ConfigError if `router` is
    a plain link off loopback and not `insecure`, or tls/ without `certs`
    (cpsnav.deploy.tls.check_secure), or a certificate file is missing."""
    check_secure([router], tls=certs is not None, insecure=insecure)
    conf = session_config("client", [], [router], auth, certs=certs, name=name)
    conf.insert_json5("connect/timeout_ms", str(int(CONNECT_TIMEOUT_S * 1000)))
    return conf


def router_config(listen: Sequence[str], auth: Path | None, insecure: bool,
                  base: zenoh.Config | None = None, certs: Path | None = None,
                  policy: dict | Path | None = None) -> zenoh.Config:
    """A router listening on `listen` (or, if empty, on the endpoints of `base`, a zenohd
    config), connecting nowhere, with mutual TLS as `router` when `certs` is given and the
    access-control `policy` (the object or a `cpsnav deploy acl` file) if any; checked as
    `client_config` checks its router. ValueError if it would listen nowhere."""
    if not listen and base is not None:
        listen = _endpoints_of(base.get_json("listen/endpoints"))
    if not listen:
        raise ValueError("the router listens nowhere: give --listen tcp/ADDR:PORT")
    check_secure(listen, tls=certs is not None, insecure=insecure)
    conf = session_config("router", listen, [], auth, base, certs, ROUTER)
    return conf if policy is None else apply_acl(conf, policy)


def _endpoints_of(value: str) -> list[str]:
    """The endpoints in a config's `listen/endpoints` JSON: a list, or a router's entry of a
    per-mode mapping."""
    data = json.loads(value) if value else None
    if isinstance(data, dict):
        data = data.get("router")
    return [str(e) for e in data] if isinstance(data, list) else []


def join_config(connect: str, auth: Path | None, router: bool = False,
                insecure: bool = False, certs: Path | None = None,
                name: str = LAUNCHER) -> zenoh.Config:
    """The config of a session that joins a run at `connect`: a loopback peer of the
    launcher's, or (`router`) a client of the run's router (with `certs`, as `name`)."""
    if router:
        return client_config(connect, auth, insecure, certs, name)
    return loopback_config(connect=[connect], auth=auth)


def close_quietly(session: zenoh.Session) -> None:
    """Close a session; log (never raise) if closing fails."""
    try:
        session.close()
    except Exception as e:  # zenoh raises ZError on a close timeout
        log.warning("closing the zenoh session failed: %s", e)


@contextmanager
def open_session(
    listen: Sequence[str] = (), connect: Sequence[str] = (), auth: Path | None = None
) -> Iterator[zenoh.Session]:
    """Open a loopback peer session (`loopback_config`) and always close it."""
    session = zenoh.open(loopback_config(listen, connect, auth))
    try:
        yield session
    finally:
        close_quietly(session)


class TokenWatch:
    """Tracks the liveliness tokens matching `key` (a key expression); `close()` when done."""

    def __init__(self, session: zenoh.Session, key: str):
        self._alive: set[str] = set()
        self._changed = threading.Condition()
        self._sub = session.liveliness().declare_subscriber(key, self._on_token, history=True)

    def _on_token(self, sample: zenoh.Sample) -> None:
        with self._changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(str(sample.key_expr))
            else:
                self._alive.discard(str(sample.key_expr))
            self._changed.notify_all()

    @property
    def alive(self) -> set[str]:
        with self._changed:
            return set(self._alive)

    def wait(self, timeout_s: float, count: int = 1) -> bool:
        """Wait until at least `count` matching tokens are alive; False on timeout."""
        with self._changed:
            return self._changed.wait_for(lambda: len(self._alive) >= count, timeout_s)

    def close(self) -> None:
        self._sub.undeclare()


def wait_for_liveliness(session: zenoh.Session, key: str, timeout_s: float) -> bool:
    """Wait until a liveliness token matching `key` is alive; False on timeout."""
    watch = TokenWatch(session, key)
    try:
        return watch.wait(timeout_s)
    finally:
        watch.close()


def received(sample: zenoh.Sample) -> Received:
    """(key, attachment, payload, arrival monotonic ns) of a sample, copied out of it (a
    queued sample would pin the sender's shared memory; a payload in shared memory is read
    from it directly, which skips the zero fill of `to_bytes`)."""
    arrival = time.monotonic_ns()
    att = sample.attachment
    shm = sample.payload.as_shm()
    return (str(sample.key_expr), b"" if att is None else att.to_bytes(),
            sample.payload.to_bytes() if shm is None else bytes(shm), arrival)


class SharedPayloads:
    """Payloads of puts from their chunks (a batch's messages): from `min_bytes` on written
    once into this process's own shared-memory pool of `pool_bytes` (made at the first), which
    Zenoh hands to the receivers as it is, instead of joined into bytes that Zenoh copies
    twice more (into a ZBytes, then into its transport's pool: about 0.1 ms more CPU per
    depth frame, measured). Joined bytes when the pool is full or shared memory is
    unavailable; a receiver on another host gets the bytes either way."""

    def __init__(self, min_bytes: int = SHM_MIN, pool_bytes: int = 16 << 20):
        self.min_bytes, self.pool_bytes = min_bytes, pool_bytes
        self._provider = None
        self._usable = True

    def build(self, chunks: list[bytes]) -> bytes | zenoh.ZBytes:
        size = sum(len(c) for c in chunks)
        if size < self.min_bytes or not self._usable:
            return b"".join(chunks)
        try:
            if self._provider is None:
                self._provider = zenoh.shm.ShmProvider.default_backend(self.pool_bytes)
            buf = self._provider.alloc(size, zenoh.shm.GarbageCollect())
        except (zenoh.ZError, AttributeError) as e:  # full now; or no shared memory at all
            self._usable = self._provider is not None
            log.debug("no shared-memory buffer of %d bytes: %s", size, e)
            return b"".join(chunks)
        at = 0
        for c in chunks:
            buf[at:at + len(c)] = c
            at += len(c)
        return zenoh.ZBytes(buf)


def subscribe_queue(session: zenoh.Session, key: str,
                    put: Callable[[Received], None]) -> zenoh.Subscriber:
    """A subscriber on `key` that hands every sample, `received` (stamped and copied), to
    `put` (e.g. a queue's). The callback runs on Zenoh's receiving thread, not a Python
    thread of its own: one wakeup less per hop; it only stamps, copies and enqueues."""
    return session.declare_subscriber(
        key, zenoh.handlers.Callback(lambda s: put(received(s)), indirect=False))


def close_all_quietly(*closers: Callable[[], None]) -> None:
    """Call every closer (a subscriber's or token's `undeclare`, a watch's `close`) in order;
    a closing session may refuse (closing it cleans up), so failures are logged, never
    raised."""
    for close in closers:
        try:
            close()
        except Exception as e:  # noqa: BLE001
            log.debug("closing %s failed: %s", close, e)
