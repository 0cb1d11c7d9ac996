"""The lockstep scheduler and the in-process bus, with fake nodes whose outputs hash their
whole input history: any change in what a step sees changes every later emit."""

import hashlib
import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from cpsnav import messages as m
from cpsnav.config import ScenarioConfig, load_scenario
from cpsnav.graph import Graph
from cpsnav.node import Emit, Node, step_time
from cpsnav.nodes import node_factory, resolve_graph
from cpsnav.runtime import inproc
from cpsnav.runtime.inproc import run_inproc
from cpsnav.runtime.lockstep import LockstepScheduler
from cpsnav.runtime.sink import ListSink
from cpsnav.seeding import named_rng

ROOT = Path(__file__).resolve().parents[1]


def fake_msg(cls: type, t_s: float, digest: bytes, i: int):
    """A message of type `cls` whose fields are read off `digest`."""
    if cls is m.DepthFrame:
        return m.DepthFrame(t_s, np.frombuffer(digest[:8], dtype="<u2").reshape(2, 2) + i)
    values = []
    for j, f in enumerate(fields(cls)[1:]):
        word = int.from_bytes(digest[2 * j:2 * j + 2], "big")
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        values.append({"float": word / 65536 + i, "bool": bool(word & 1), "int": word}[kind])
    return cls(t_s, *values)


class HashNode(Node):
    """Emits on every output port (1 or 2 messages on the first one, by its generator);
    the fields are a chained hash of every inbox seen so far and every draw."""

    def __init__(self, graph: Graph, name: str, log: list, on_step=None):
        node = graph.nodes[name]
        self.name, self.rate_hz = name, node.rate_hz
        self.INPUTS, self.OUTPUTS = node.spec.inputs, node.spec.outputs
        self.log, self.on_step = log, on_step
        self.state = name.encode()

    def step(self, t_ns, inbox, rng):
        if self.on_step is not None:
            self.on_step(self.name, t_ns)
        self.log.append((self.name, t_ns, list(inbox)))
        h = hashlib.blake2b(self.state + t_ns.to_bytes(8, "big") + rng.bytes(8))
        for d in inbox:
            h.update(f"{d.port}/{d.t_send_ns}/{d.seq}".encode() + m.encode(d.msg))
        self.state = h.digest()
        out = []
        for n_port, (port, kind) in enumerate(self.OUTPUTS.items()):
            count = 1 + int(rng.integers(2)) if n_port == 0 else 1
            for i in range(count):
                out.append(Emit(port, fake_msg(kind, t_ns / 1e9, self.state, i)))
        return out


def fake_nodes(graph, log, on_step=None):
    return {n: HashNode(graph, n, log, on_step) for n in graph.nodes}


def rates(config) -> dict[str, float]:
    return {name: n.rate_hz for name, n in resolve_graph(config).nodes.items()}


def lossy_config(duration_s=3.0, **run) -> ScenarioConfig:
    """The paper graph with delay, jitter, reordering, deadlines and losses on its links."""
    edge_list = [
        {"from": "plant.pose", "to": "sensor.pose"},
        {"from": "sensor.frame", "to": "guidance.frame", "channel": {
            "delay": {"kind": "uniform", "base_s": 0.01, "jitter_s": 0.06},
            "reorder": True, "deadline_s": 0.05}},
        {"from": "guidance.desired", "to": "controller.desired", "channel": {
            "delay": {"kind": "constant", "base_s": 0.0333333333}}},
        {"from": "plant.odom", "to": "controller.odom"},
        {"from": "controller.cmd", "to": "plant.cmd", "channel": {
            "loss": [{"kind": "bernoulli", "p": 0.2}],
            "delay": {"kind": "normal", "base_s": 0.005, "sigma_s": 0.02},
            "deadline_s": 0.03}},
        {"from": "plant.truth", "to": "monitor.truth"},
        {"from": "controller.reference", "to": "monitor.reference", "channel": {
            "delay": {"kind": "constant", "base_s": 0.01}}},
    ]
    return ScenarioConfig.model_validate(
        {"graph": {"edges": edge_list}, "run": {"duration_s": duration_s, "seed": 7, **run}}
    )


def drive(config, pick_seed=None, one_at_a_time=False, on_step=None):
    """Run the graph with fake nodes, keeping every grant outstanding until it is picked:
    first-come (pick_seed None) or in a seeded random order; `one_at_a_time` asks for new
    grants only when nothing is in flight."""
    graph = resolve_graph(config)
    sched = LockstepScheduler(graph)
    log, sink, grants_seen = [], ListSink(), []
    nodes = fake_nodes(graph, log, on_step)
    rngs = {n: named_rng(config.run.seed, n) for n in nodes}
    picker = None if pick_seed is None else np.random.default_rng(pick_seed)
    seqs: dict = {}
    outstanding = []
    while not sched.finished:
        if not (one_at_a_time and outstanding):
            new = sched.grants()
            grants_seen.extend(new)
            outstanding.extend(new)
        assert outstanding, "deadlock: nothing in flight and nothing granted"
        g = outstanding.pop(0 if picker is None else int(picker.integers(len(outstanding))))
        emitted = []
        for t, inbox in zip(g.steps, g.deliveries, strict=True):
            for e in nodes[g.node].step(t, inbox, rngs[g.node]):
                seq = seqs.get((g.node, e.port), 0)
                seqs[(g.node, e.port)] = seq + 1
                sink.on_emit(g.node, e.port, t, seq, e.msg, None)
                emitted.append((t, e))
        for edge, record in sched.complete(g.node, emitted):
            sink.on_fate(edge, record)
    return sink, log, grants_seen, sched


@pytest.fixture
def fake_run():
    """run(config, sink, **kw): run_inproc with HashNodes (into state["log"], calling
    state["on_step"]); state is the fixture's value as well."""
    state = {"log": [], "on_step": None}

    def run(config, sink, **kw):
        graph = resolve_graph(config)
        return run_inproc(graph, lambda name: HashNode(graph, name, state["log"],
                                                       state["on_step"]), sink, **kw)

    state["run"] = run
    return state


# --- determinism ---------------------------------------------------------------------------


def test_content_is_independent_of_grant_order():
    config = lossy_config()
    reference, _, _, _ = drive(config)
    emits, fates = reference.content()
    fate_kinds = {r.fate for _, _, r in fates}
    assert fate_kinds == {"delivered", "dropped", "late"}  # the channel does something
    variants = [{"pick_seed": 0}, {"pick_seed": 1}, {"one_at_a_time": True},
                {"pick_seed": 3, "one_at_a_time": True}]
    for kw in variants:
        sink, _, _, _ = drive(config, **kw)
        assert sink.content() == (emits, fates), kw


def test_batches_are_longer_than_one_step_when_unlimited():
    _, _, grants, _ = drive(lossy_config(1.0))
    assert max(len(g.steps) for g in grants if g.node == "plant") == 10  # one control period


def test_a_different_seed_changes_the_content():
    a, _, _, _ = drive(lossy_config(1.0))
    b, _, _, _ = drive(lossy_config(1.0, seed=8))
    assert a.content()[0] != b.content()[0]


# --- visibility -----------------------------------------------------------------------------


def test_every_step_sees_exactly_the_messages_due_by_the_visibility_rule():
    config = lossy_config()
    sink, log, _, sched = drive(config, pick_seed=5)
    graph = {e.name: e for e in resolve_graph(config).edges}
    rate = rates(config)
    expected: dict = {(n, t): [] for n, t, _ in log}
    for edge, rec in sink.fates:
        if rec.fate != "delivered":
            continue
        e = graph[edge]
        t_send, t_deliver = round(rec.t_send * 1e9), round(rec.t_deliver * 1e9)
        k = math.floor(t_send * rate[e.dst_node] / 1e9)
        while step_time(rate[e.dst_node], k) <= t_send:  # strictly after the send ...
            k += 1
        while step_time(rate[e.dst_node], k) < t_deliver:  # ... and not before the delivery
            k += 1
        t = step_time(rate[e.dst_node], k)
        if t <= sched.end_ns:
            expected[(e.dst_node, t)].append((t_deliver, t_send, edge, rec.seq))
    port_edge = {(e.dst_node, e.dst_port): e.name for e in graph.values()}
    fate_of = {(edge, r.seq): r for edge, r in sink.fates}
    actual = {}
    for node, t, inbox in log:
        got = []
        for d in inbox:
            edge = port_edge[(node, d.port)]
            assert d.t_send_ns < t  # never a message sent at the same instant
            got.append((round(fate_of[(edge, d.seq)].t_deliver * 1e9), d.t_send_ns, edge, d.seq))
        actual[(node, t)] = got
    assert actual == {key: sorted(v) for key, v in expected.items()}
    assert sum(len(v) for v in actual.values()) > 1000


def test_ideal_edges_deliver_at_the_next_step_strictly_after_the_send():
    ideal = [{"from": e.source, "to": e.target} for e in ScenarioConfig().graph.edges]
    config = ScenarioConfig.model_validate({"graph": {"edges": ideal}, "run": {"duration_s": 0.5}})
    _, log, _, _ = drive(config, pick_seed=0)
    seen = {(n, t): inbox for n, t, inbox in log}
    pp = 10_000_000
    assert seen[("sensor", 0)] == []
    poses = sorted({d.t_send_ns for d in seen[("sensor", 33_333_333)]})
    assert poses == [k * pp for k in range(4)]  # 0..30 ms
    odom = [d.t_send_ns for d in seen[("controller", 100_000_000)] if d.port == "odom"]
    assert odom == [k * pp for k in range(10)]  # not the odom sent at 100 ms itself
    desired = {d.t_send_ns for d in seen[("controller", 100_000_000)] if d.port == "desired"}
    # the 30 Hz steps are at 0, 33 333 333, 66 666 667 and exactly 100 ms: not the last
    assert sorted(desired) == [0, 33_333_333, 66_666_667]


# --- cycles, end of run, errors ------------------------------------------------------------


def test_a_same_rate_cycle_does_not_deadlock_and_delays_by_one_step():
    config = ScenarioConfig.model_validate({
        "sensor": {"rate_hz": 100}, "guidance": {"rate_hz": 100},
        "controller": {"rate_hz": 100}, "run": {"duration_s": 0.5},
        "graph": {"edges": [
            {"from": "plant.pose", "to": "sensor.pose"},
            {"from": "sensor.frame", "to": "guidance.frame"},
            {"from": "guidance.desired", "to": "controller.desired"},
            {"from": "plant.odom", "to": "controller.odom"},
            {"from": "controller.cmd", "to": "plant.cmd"},
        ]},
    })
    for kw in ({}, {"one_at_a_time": True}, {"pick_seed": 4}):
        _, log, _, sched = drive(config, **kw)
        assert sched.finished
        plant = [(t, inbox) for n, t, inbox in log if n == "plant"]
        assert len(plant) == 51
        for t, inbox in plant[1:]:
            assert {d.t_send_ns for d in inbox} == {t - 10_000_000}  # the cmd of one step ago


@pytest.mark.parametrize("duration_s", [2.0, 2.345])
def test_the_run_ends_exactly_at_end_ns(duration_s):
    config = lossy_config(duration_s)
    _, log, _, sched = drive(config, pick_seed=9)
    end_ns = round(duration_s * 1e9)
    assert sched.finished and sched.sim_time_ns == end_ns
    for node, rate in rates(config).items():
        times = [t for n, t, _ in log if n == node]
        assert times == [round(k * 1e9 / rate) for k in range(math.floor(end_ns * rate / 1e9) + 1)]
        assert times[-1] <= end_ns < step_time(rate, len(times))
        assert sched.steps_done(node) == len(times)
    assert sched.grants() == []


def test_ports_without_edges_reach_the_sink_but_no_link():
    sink, _, _, _ = drive(lossy_config(0.5))
    assert any(e.port == "event" for e in sink.emits)
    assert any(e.port == "signals" for e in sink.emits)
    assert {edge for edge, _ in sink.fates} == {e.label for e in lossy_config().graph.edges}


def test_misuse_is_an_error():
    config = lossy_config(0.2)
    sched = LockstepScheduler(resolve_graph(config))
    with pytest.raises(RuntimeError, match="no grant in flight"):
        sched.complete("plant", [])
    grants = {g.node: g for g in sched.grants()}
    assert sorted(grants) == sorted(config.graph.nodes)
    assert all(g.steps == [0] for g in grants.values())
    pose = m.Pose(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="not a granted step"):
        sched.complete("plant", [(10_000_000, Emit("pose", pose))])
    with pytest.raises(ValueError, match="no output port"):
        sched.complete("sensor", [(0, Emit("cmd", pose))])


# --- the in-process runner --------------------------------------------------------------------


def test_run_inproc_matches_the_scheduler_driven_content(fake_run):
    config = lossy_config()
    progress = []
    sink = ListSink()
    out = fake_run["run"](config, sink, on_progress=progress.append)
    assert out.status == "completed" and out.error is None
    assert out.sim_time_s == 3.0
    assert out.steps == {n: round(3 * r) + 1 for n, r in rates(config).items()}
    reference, _, _, _ = drive(config, pick_seed=11)
    assert sink.content() == reference.content()
    assert progress[-1] == 3.0 and len(progress) >= 6
    assert all(b > a for a, b in zip(progress, progress[1:], strict=False))
    assert max(b - a for a, b in zip([0.0] + progress, progress, strict=False)) <= 0.6


def test_run_inproc_ctrl_c_keeps_what_ran(fake_run):
    def interrupt(node, t_ns):
        if node == "plant" and t_ns >= 1_000_000_000:
            raise KeyboardInterrupt

    fake_run["on_step"] = interrupt
    sink = ListSink()
    out = fake_run["run"](lossy_config(), sink)
    assert out.status == "aborted" and "interrupted" in out.error
    assert 0.5 < out.sim_time_s <= 1.0
    assert 0 < max(e.t_ns for e in sink.emits) < 1_100_000_000
    assert out.steps["plant"] == 91  # the batch 0.91-1.0 s was interrupted, not completed


def test_run_inproc_reports_a_failing_node(fake_run):
    def fail(node, t_ns):
        if node == "guidance" and t_ns > 500_000_000:
            raise ValueError("boom")

    fake_run["on_step"] = fail
    out = fake_run["run"](lossy_config(), ListSink())
    assert out.status == "aborted"
    assert "node guidance at t=0.533 s: ValueError: boom" in out.error  # its first step > 0.5 s
    assert "boom" in out.traceback


def test_realtime_paces_the_same_schedule_to_the_clock(fake_run, monkeypatch):
    clock = {"now": 100.0, "slept": 0.0}

    def sleep(dt):
        clock["now"] += dt
        clock["slept"] += dt

    monkeypatch.setattr(inproc, "_clock", lambda: clock["now"])
    monkeypatch.setattr(inproc, "_sleep", sleep)
    starts = []
    fake_run["on_step"] = lambda node, t_ns: starts.append((t_ns, clock["now"]))
    config = lossy_config(1.0)
    sink = ListSink()
    out = fake_run["run"](config, sink, realtime=True)
    assert out.status == "completed"
    for t_ns, wall in starts:
        assert wall >= 100.0 + t_ns / 1e9 - 1e-9
    np.testing.assert_allclose(clock["slept"], 1.0, atol=1e-9)  # fake clock: exact pacing
    reference, _, _, _ = drive(config)
    assert sink.content() == reference.content()


# --- with the real nodes ------------------------------------------------------------------


def test_two_obstacles_inproc_is_collision_free_and_repeatable():
    config = load_scenario(ROOT / "configs" / "two_obstacles.yaml")
    config = config.model_copy(update={"run": config.run.model_copy(update={"duration_s": 10.0})})
    sinks = []
    for _ in range(2):
        sink = ListSink()
        out = run_inproc(*node_factory(config), sink)
        assert out.status == "completed", out.error
        assert out.steps["plant"] == 1001 and out.sim_time_s == 10.0
        sinks.append(sink)
    assert not [e for e in sinks[0].emits if isinstance(e.msg, m.Collision)]
    assert sinks[0].content() == sinks[1].content()
