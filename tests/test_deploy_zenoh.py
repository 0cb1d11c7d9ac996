"""Mutual TLS and the graph's access control on real Zenoh sessions, on loopback: a router
in a session of its own listens on tls/127.0.0.1:PORT, the nodes are its clients
(cpsnav.zenoh_session's configs, TLS from cpsnav.deploy.tls). A certified client links and
its samples cross; a session without a certificate, with one of another authority, or a
router whose certificate does not name the address it is reached at, links with no one and
no sample crosses. With the policy of `cpsnav deploy acl` on the router, a certified node's
samples on its own keys arrive, while what it puts on another node's keys, another node's
token it declares and what it subscribes to beyond its inputs are refused, and a session
linked on a plain loopback listener of the same router (no certificate, no common name) may
do nothing. Every wait is bounded; every session is closed."""

import json
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

import pytest
import zenoh

import cpsnav
from cpsnav.deploy.certs import make_certs
from cpsnav.deploy.tls import apply_tls
from cpsnav.errors import ConfigError
from cpsnav.nodes import resolve_graph
from cpsnav.runtime import wire
from cpsnav.runtime.acl import acl_policy
from cpsnav.zenoh_session import (
    TokenWatch,
    client_config,
    close_quietly,
    free_port,
    router_config,
    write_credentials,
)

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs/paper/fig20_burst_loss.yaml"
PREFIX = "cpsnav/" + "ab" * 16
WAIT_S = 5.0  # bound on every wait for a sample that should arrive
SETTLE_S = 0.5  # after the samples that should arrive: time for a refused one to show up


class Heard:
    """The samples a subscriber got: (key, payload), with a bounded wait."""

    def __init__(self) -> None:
        self.samples: list[tuple[str, bytes]] = []
        self._changed = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes()))
            self._changed.notify_all()

    def wait_for(self, payload: bytes, timeout_s: float = WAIT_S) -> bool:
        with self._changed:
            return self._changed.wait_for(
                lambda: any(p == payload for _, p in self.samples), timeout_s)

    @property
    def payloads(self) -> list[bytes]:
        with self._changed:
            return [p for _, p in self.samples]


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("certs") / "ours"
    names = [*resolve_graph(cpsnav.load_scenario(FIG20)).nodes, "launcher", "router"]
    make_certs(folder, names, {"router": ["127.0.0.1"]})
    make_certs(folder.parent / "bare-router", ["router"])  # no SAN for 127.0.0.1
    make_certs(folder.parent / "theirs", ["sensor"])  # another authority
    return folder


@contextmanager
def opened(stack: ExitStack, config: zenoh.Config) -> Iterator[zenoh.Session]:
    session = zenoh.open(config)
    stack.callback(close_quietly, session)
    yield session


def _open(stack: ExitStack, config: zenoh.Config) -> zenoh.Session:
    return stack.enter_context(opened(stack, config))


def _router(stack: ExitStack, certs: Path, policy: dict | None = None, *also: str) -> str:
    """A router on a new tls/127.0.0.1 port (and the endpoints `also`); that port."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    _open(stack, router_config([endpoint, *also], None, False, certs=certs, policy=policy))
    return endpoint


def _subscribe(stack: ExitStack, session: zenoh.Session, key: str) -> Heard:
    heard = Heard()
    sub = session.declare_subscriber(key, heard)
    stack.callback(sub.undeclare)
    return heard


def _peer_of(endpoint: str, tune: Callable[[zenoh.Config], None]) -> zenoh.Config:
    """A peer session that connects to `endpoint` (a peer opens even when it cannot link)."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{free_port()}"]))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    tune(config)
    return config


def _no_certificate(certs: Path) -> Callable[[zenoh.Config], None]:
    """Trusts our authority, presents no certificate."""
    return lambda c: c.insert_json5("transport/link/tls/root_ca_certificate",
                                    json.dumps(str(certs / "ca.pem")))


def _their_certificate(certs: Path) -> Callable[[zenoh.Config], None]:
    """Trusts our authority, presents a certificate named 'sensor' of another one."""
    def tune(config: zenoh.Config) -> None:
        apply_tls(config, certs.parent / "theirs", "sensor")
        config.insert_json5("transport/link/tls/root_ca_certificate",
                            json.dumps(str(certs / "ca.pem")))
    return tune


def test_a_certified_client_links_and_its_samples_cross(certs):
    with ExitStack() as stack:
        endpoint = _router(stack, certs)
        guidance = _open(stack, client_config(endpoint, None, False, certs, "guidance"))
        sensor = _open(stack, client_config(endpoint, None, False, certs, "sensor"))
        heard = _subscribe(stack, guidance, f"{PREFIX}/**")
        time.sleep(0.2)  # the subscription reaches the router and the sensor
        sensor.put(wire.out_key(PREFIX, "sensor", "batch"), b"frame")
        assert heard.wait_for(b"frame"), heard.payloads
        assert len(sensor.info.routers_zid()) == 1


@pytest.mark.parametrize("who", ["no certificate", "another authority's certificate"])
def test_a_session_without_our_certificate_links_with_no_one(certs, who):
    tune = (_no_certificate if who == "no certificate" else _their_certificate)(certs)
    with ExitStack() as stack:
        endpoint = _router(stack, certs)
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(_client_of(endpoint, tune))
        guidance = _open(stack, client_config(endpoint, None, False, certs, "guidance"))
        heard = _subscribe(stack, guidance, f"{PREFIX}/**")
        outsider = _open(stack, _peer_of(endpoint, tune))
        eavesdropped = _subscribe(stack, outsider, f"{PREFIX}/**")
        sensor = _open(stack, client_config(endpoint, None, False, certs, "sensor"))
        time.sleep(0.2)
        outsider.put(wire.out_key(PREFIX, "sensor", "batch"), b"forged")
        sensor.put(wire.out_key(PREFIX, "sensor", "batch"), b"frame")
        assert heard.wait_for(b"frame")
        time.sleep(SETTLE_S)
        assert heard.payloads == [b"frame"]
        assert eavesdropped.payloads == [b"forged"]  # its own put, delivered locally
        assert outsider.info.routers_zid() == [] and outsider.info.peers_zid() == []


def _client_of(endpoint: str, tune: Callable[[zenoh.Config], None]) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    tune(config)
    return config


def test_a_router_whose_certificate_does_not_name_its_address_is_refused(certs):
    with ExitStack() as stack:
        endpoint = _router(stack, certs.parent / "bare-router")
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            config = client_config(endpoint, None, False, certs, "sensor")
            config.insert_json5("connect/timeout_ms", "0")  # one try, not CONNECT_TIMEOUT_S
            zenoh.open(config)


def test_plain_links_off_loopback_are_refused_before_a_session_opens(certs):
    with pytest.raises(ConfigError, match="refusing a plain tcp link off loopback"):
        client_config("tcp/10.1.2.3:7447", None, False, certs, "sensor")
    with pytest.raises(ConfigError, match="needs certificates"):
        router_config(["tls/10.1.2.3:7447"], None, False)


def test_the_access_control_lets_a_node_speak_only_on_its_own_keys(certs):
    policy = acl_policy(resolve_graph(cpsnav.load_scenario(FIG20)), PREFIX)
    with ExitStack() as stack:
        endpoint = _router(stack, certs, policy)
        s = {name: _open(stack, client_config(endpoint, None, False, certs, name))
             for name in ("sensor", "guidance", "controller", "plant", "launcher")}
        at_guidance = _subscribe(stack, s["guidance"], wire.out_key(PREFIX, "sensor", "batch"))
        at_plant = _subscribe(stack, s["plant"], wire.out_key(PREFIX, "controller", "batch"))
        at_sensor = _subscribe(stack, s["sensor"], wire.in_key(PREFIX, "sensor", "**"))
        recorder = _subscribe(stack, s["launcher"], wire.out_key(PREFIX, "*", "bulk"))
        spy = _subscribe(stack, s["sensor"], f"{PREFIX}/**")  # beyond its inputs: refused
        for name, token in (("sensor", "sensor"), ("guidance", "guidance"), ("launcher", "hub"),
                            ("sensor", "controller")):  # the last one forged
            stack.callback(s[name].liveliness().declare_token(
                wire.alive_key(PREFIX, token)).undeclare)
        watch = TokenWatch(s["plant"], wire.alive_key(PREFIX, "*"))  # sees them as history
        stack.callback(watch.close)
        assert watch.wait(WAIT_S, 3), watch.alive
        time.sleep(0.3)  # every declaration has reached the router and the publishers

        forged = [("sensor", wire.out_key(PREFIX, "controller", "batch"), b"forged cmd"),
                  ("guidance", wire.in_key(PREFIX, "sensor", "stop"), b"forged stop"),
                  ("sensor", f"{PREFIX}/elsewhere", b"forged elsewhere"),
                  ("sensor", wire.out_key(PREFIX, "plant", "bulk"), b"forged bulk")]
        honest = [("sensor", wire.out_key(PREFIX, "sensor", "batch"), b"frame"),
                  ("sensor", wire.out_key(PREFIX, "sensor", "bulk"), b"bulk"),
                  ("controller", wire.out_key(PREFIX, "controller", "batch"), b"cmd"),
                  ("launcher", wire.in_key(PREFIX, "sensor", "stop"), b"stop")]
        publishers = [s[name].declare_publisher(key) for name, key, _ in forged + honest]
        for publisher in publishers:  # the agents' way: a publisher sends where it knows of
            stack.callback(publisher.undeclare)  # a subscriber
        time.sleep(0.3)
        for publisher, (_, _, payload) in zip(publishers, forged + honest, strict=True):
            publisher.put(payload)
        assert at_guidance.wait_for(b"frame") and at_plant.wait_for(b"cmd")
        # the recorder's wildcard: the sensor's client sends its bulk, which no one else reads
        assert at_sensor.wait_for(b"stop") and recorder.wait_for(b"bulk")
        time.sleep(SETTLE_S)
        assert at_plant.payloads == [b"cmd"]
        assert at_sensor.payloads == [b"stop"]
        assert recorder.payloads == [b"bulk"]
        assert at_guidance.payloads == [b"frame"]
        # the sensor's own wide subscription hears only its own puts (local) and its inbox
        assert sorted(spy.payloads) == sorted([b"forged cmd", b"forged elsewhere", b"forged bulk",
                                               b"frame", b"bulk", b"stop"])
        assert watch.alive == {wire.alive_key(PREFIX, n) for n in ("sensor", "guidance", "hub")}


def test_under_the_policy_a_session_without_a_certificate_may_do_nothing(certs):
    """A router that also listens on plain tcp/127.0.0.1: a session linked there has no
    common name, so the default (deny) is all it gets."""
    plain = f"tcp/127.0.0.1:{free_port()}"
    policy = acl_policy(resolve_graph(cpsnav.load_scenario(FIG20)), PREFIX)
    with ExitStack() as stack:
        endpoint = _router(stack, certs, policy, plain)
        guidance = _open(stack, client_config(endpoint, None, False, certs, "guidance"))
        sensor = _open(stack, client_config(endpoint, None, False, certs, "sensor"))
        local = _open(stack, client_config(plain, None, False, None, "none"))
        assert len(local.info.routers_zid()) == 1  # linked, but allowed nothing
        at_guidance = _subscribe(stack, guidance, wire.out_key(PREFIX, "sensor", "batch"))
        at_local = _subscribe(stack, local, f"{PREFIX}/**")
        time.sleep(0.3)
        key = wire.out_key(PREFIX, "sensor", "batch")
        local.put(key, b"forged")
        sensor.put(key, b"frame")
        assert at_guidance.wait_for(b"frame")
        time.sleep(SETTLE_S)
        assert at_guidance.payloads == [b"frame"]
        assert at_local.payloads == [b"forged"]  # its own put, delivered locally


def test_with_certificates_and_credentials_a_session_needs_both(certs, tmp_path):
    ours, theirs = write_credentials(tmp_path / "ours"), write_credentials(tmp_path / "theirs")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with ExitStack() as stack:
        _open(stack, router_config([endpoint], ours, False, certs=certs))
        both = _open(stack, client_config(endpoint, ours, False, certs, "sensor"))
        assert len(both.info.routers_zid()) == 1
        for auth in (theirs, None):  # a certificate alone is not enough
            config = client_config(endpoint, auth, False, certs, "guidance")
            config.insert_json5("connect/timeout_ms", "0")
            with pytest.raises(zenoh.ZError, match="Unable to connect"):
                zenoh.open(config)
