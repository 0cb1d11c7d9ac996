"""The five pure nodes on the mock bus: determinism, hold and watchdog, the controller's law,
guidance on new frames only, and the monitor's (56)-(57) against hand-built states."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from channel.config import ChannelConfig
from channel.specs import ReceiverSpec
from cpsnav.config import (
    ActuatorLimits,
    Box,
    EdgeConfig,
    GraphConfig,
    RobotConfig,
    ScenarioConfig,
    WorldConfig,
    paper_edges,
)
from cpsnav.control import SwitchingSMC, tracking_error
from cpsnav.errors import ConfigError, ContractError
from cpsnav.guidance import Guidance
from cpsnav.messages import (
    Collision,
    Command,
    DepthFrame,
    Desired,
    Odometry,
    Pose,
    Reference,
    Truth,
)
from cpsnav.model import unicycle_step
from cpsnav.node import Delivery, Emit, Node, spec_of, step_time
from cpsnav.nodes import BUILTIN_KINDS, make_node, node_class, resolve_graph
from cpsnav.runtime.mock import MockBus, check_determinism, delivery, steps
from cpsnav.sensing import DepthCamera, from_millimetres, to_millimetres

MS = 1_000_000  # ns
TIGHT = dict(rtol=1e-12, atol=1e-15)  # same formulas, possibly reassociated

BOX_AHEAD = WorldConfig(obstacles=[Box(center=(0.9, 0.05), size=(0.3, 1.0), height=0.8)])
FREE = RobotConfig(limits=ActuatorLimits(enabled=False))  # applied speed = command
CONFIG = ScenarioConfig(world=BOX_AHEAD, robot=FREE)


def truth(t, x, y, theta, t_cmd, w_cmd, v_cmd=0.0):
    return Truth(t, x, y, theta, v_cmd, w_cmd, t_cmd, t_cmd, v_cmd, w_cmd, False, math.inf)


def sensor_frames(config, poses, seed=0):
    """Frames a sensor node renders at `poses`, one step each (33 ms apart)."""
    node = make_node("sensor", config)
    times = [step_time(node.rate_hz, k) for k in range(len(poses))]
    script = [(t, [delivery("pose", Pose(t / 1e9, *p))]) for t, p in zip(times, poses, strict=True)]
    return MockBus(node, seed).run(script)


# --- table and checker -------------------------------------------------------------------


def test_builtin_kinds_declare_their_ports_and_rates():
    graph = resolve_graph(CONFIG)
    rates = {"sensor": 30.0, "guidance": 30.0, "controller": 10.0, "plant": 100.0,
             "monitor": 100.0}
    for kind in BUILTIN_KINDS:
        node = make_node(kind, CONFIG)
        assert isinstance(node, node_class(kind))
        assert spec_of(type(node)) == graph.nodes[kind].spec
        assert node.name == kind and node.rate_hz == graph.nodes[kind].rate_hz == rates[kind]
    assert graph.nodes["plant"].spec.outputs == {"pose": Pose, "odom": Odometry,
                                                 "truth": Truth, "event": Collision}
    with pytest.raises(ConfigError, match="unknown node kind 'shim'"):
        node_class("shim")


class _Leaky(Node):
    """Not pure: its output depends on how many instances exist."""

    INPUTS, OUTPUTS = {}, {"cmd": Command}
    made = 0

    def __init__(self):
        super().__init__("controller", 10.0)
        _Leaky.made += 1

    def step(self, t_ns, inbox, rng):
        return [Emit("cmd", Command(t_ns / 1e9, float(_Leaky.made), 0.0))]


class _WrongPort(_Leaky):
    def step(self, t_ns, inbox, rng):
        return [Emit("reference", Command(0.0, 0.0, 0.0))]


def test_checker_and_bus_catch_broken_nodes():
    with pytest.raises(ContractError, match="emits differ"):
        check_determinism(_Leaky, [(0, [])])
    with pytest.raises(ContractError, match="its outputs"):
        MockBus(_WrongPort()).step(0, [])
    bus = MockBus(make_node("controller", CONFIG))
    bus.step(0, [])
    with pytest.raises(ContractError, match="must increase"):
        bus.step(0, [])
    with pytest.raises(ContractError, match="not step times"):
        steps(bus.node, 10**9, {5: []})


def _scripts():
    """One scripted input sequence per node kind."""
    sensor = steps(make_node("sensor", CONFIG), 200 * MS, {
        33_333_333: [delivery("pose", Pose(0.03, 0.2, 0.0, 0.1))],
        100_000_000: [delivery("pose", Pose(0.09, 0.3, 0.02, -0.1))],
    })
    frames = [e.msg for _, e in sensor_frames(CONFIG, [(0.3, 0.0, 0.0), (0.35, 0.0, 0.2)])]
    guidance = steps(make_node("guidance", CONFIG), 200 * MS, {
        33_333_333: [delivery("frame", frames[0])],
        100_000_000: [delivery("frame", frames[1])],
    })
    controller = steps(make_node("controller", CONFIG), 500 * MS, {
        100 * MS: [delivery("desired", Desired(0.07, 0.4, 0.3, 0.2, False)),
                   delivery("odom", Odometry(0.09, 0.01, 0.0, 0.02, 0.1, 0.0))],
        300 * MS: [delivery("odom", Odometry(0.29, 0.08, 0.01, 0.05, 0.3, 0.2))],
    })
    plant = steps(make_node("plant", CONFIG), 1500 * MS, {
        k * 100 * MS + 10 * MS: [delivery("cmd", Command(k * 0.1, 0.5, 0.4 * (-1) ** k))]
        for k in range(14)
    })
    refs = {20 * MS: [delivery("reference", Reference(0.01, 0.0, 0.0, 0.0, 0.3, 0.2, 0.0,
                                                             0.0, 0.0, 0.0, 0.25))]}
    truths = {t: [delivery("truth", truth(t / 1e9 - 0.01, 0.001 * t / MS, 0.0, 0.01, 0.01,
                                          0.25))] for t in range(20 * MS, 80 * MS, 10 * MS)}
    monitor = steps(make_node("monitor", CONFIG), 80 * MS,
                    {t: refs.get(t, []) + truths.get(t, []) for t in truths})
    return {"sensor": sensor, "guidance": guidance, "controller": controller, "plant": plant,
            "monitor": monitor}


SCRIPTS = _scripts()


@pytest.mark.parametrize("kind", sorted(BUILTIN_KINDS))
def test_every_node_gives_identical_emits_for_identical_seeds_and_inputs(kind):
    emits = check_determinism(lambda: make_node(kind, CONFIG), SCRIPTS[kind], seed=7)
    ports = {e.port for _, e in emits}
    expected = {"sensor": {"frame"}, "guidance": {"desired"}, "controller": {"cmd", "reference"},
                "plant": {"pose", "odom", "truth", "event"}, "monitor": {"signals"}}
    assert ports == expected[kind]  # every output exercised, so the comparison covers it


def test_sensor_noise_depends_on_the_seed_only():
    poses = [(0.3, 0.0, 0.0)] * 2
    a, b, c = (sensor_frames(CONFIG, poses, seed) for seed in (1, 1, 2))
    for (_, x), (_, y), (_, z) in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(x.msg.depth_mm, y.msg.depth_mm)
        valid = (x.msg.depth_mm > 0) & (z.msg.depth_mm > 0)
        # sigma_z >= 1.3 mm over 0.5-4.5 m, quantised to 1 mm: most pixels differ.
        assert np.mean(x.msg.depth_mm[valid] != z.msg.depth_mm[valid]) > 0.5


def test_sensor_renders_at_the_latest_pose_and_the_start_before_any():
    quiet = CONFIG.model_copy(update={"sensor": CONFIG.sensor.model_copy(update={"noise": False})})
    node = make_node("sensor", quiet)
    camera = DepthCamera(quiet.sensor)
    bus = MockBus(node)
    first = bus.step(0, [])[0].msg
    start = camera.render((0.0, 0.0, 0.0), quiet.world.obstacles)
    np.testing.assert_array_equal(first.depth_mm, to_millimetres(start))
    newer, older = Pose(0.02, 0.3, 0.0, 0.1), Pose(0.01, 0.1, 0.0, 0.0)
    second = bus.step(node.period_ns, [delivery("pose", newer), delivery("pose", older)])[0].msg
    expect = camera.render((0.3, 0.0, 0.1), quiet.world.obstacles)
    np.testing.assert_array_equal(second.depth_mm, to_millimetres(expect))
    assert (second.t, node.stale) == (node.period_ns / 1e9, 0)


# --- malformed input -------------------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(BUILTIN_KINDS))
def test_malformed_and_unexpected_input_is_counted_and_ignored(kind):
    node = make_node(kind, CONFIG)
    port = next(iter(node.INPUTS))
    junk = [
        Delivery("nonsense", 0, 0, Command(0.0, 1.0, 1.0)),  # unknown port
        Delivery(port, 0, 1, Collision(0.0, 0.0, 0.0, 0)),  # wrong type for the port
        Delivery(port, 0, 2, Command(math.nan, 1.0, 1.0) if port == "cmd"
                 else Pose(math.nan, 0.0, 0.0, 0.0)),  # not finite (or wrong type)
        "not a delivery",
    ]
    clean = MockBus(make_node(kind, CONFIG)).step(0, [])
    out = MockBus(node).step(0, junk)
    assert node.dropped == len(junk)
    assert [(e.port, e.msg) for e in out] == [(e.port, e.msg) for e in clean]


def test_guidance_drops_a_frame_of_the_wrong_size():
    node = make_node("guidance", CONFIG)
    bad = DepthFrame(0.0, np.zeros((4, 4), np.uint16))
    assert MockBus(node).step(0, [delivery("frame", bad)]) == []
    assert node.dropped == 1


# --- guidance ----------------------------------------------------------------------------


def test_guidance_emits_only_for_a_new_frame_and_runs_the_pipeline_on_it():
    frame = sensor_frames(CONFIG, [(0.3, 0.0, 0.0)])[0][1].msg
    node = make_node("guidance", CONFIG)
    bus, p = MockBus(node), node.period_ns
    assert bus.step(0, []) == []
    out = bus.step(p, [delivery("frame", frame)])
    assert [e.port for e in out] == ["desired"]
    ref = Guidance(CONFIG.guidance, DepthCamera(CONFIG.sensor), CONFIG.robot.width)
    exp = ref.step(from_millimetres(frame.depth_mm))
    assert exp.law != "none"  # the box is in view: a real turn, not open space
    assert out[0].msg == Desired(p / 1e9, exp.v_d, exp.w_d, exp.x_c, exp.facing_obstacle)
    assert bus.step(2 * p, []) == []  # lost frame: nothing
    assert bus.step(3 * p, [delivery("frame", frame)]) == []  # the same frame again: not new
    assert node.stale == 1


# --- controller --------------------------------------------------------------------------


def test_controller_integrates_the_reference_and_applies_the_switching_smc():
    cfg = CONFIG.model_copy(update={"robot": RobotConfig(start={"x": 0.1, "y": -0.2,
                                                                "theta": 0.3})})
    node = make_node("controller", cfg)
    bus = MockBus(node)
    smc = SwitchingSMC(cfg.controller.k1, cfg.controller.k2)
    start = (0.1, -0.2, 0.3)
    # t = 0: nothing received: reference and odometry at the start, v_d = w_d = 0.
    out = bus.step(0, [])
    assert out[0].msg == Command(0.0, *smc.command(0.0, 0.0, 0.0, 0.0, 0.0))
    assert out[1].msg == Reference(0.0, *start, 0.0, 0.0, 0.0, 0.0, 0.0, out[0].msg.v,
                                   out[0].msg.w)  # the errors and the command it sent
    # t = 0.1: (24) with the old desired (0, 0) keeps the reference still; the new desired
    # and odometry are used from now on.
    odom = Odometry(0.09, 0.15, -0.18, 0.25, 0.1, 0.0)
    out = bus.step(100 * MS, [delivery("desired", Desired(0.07, 0.4, 0.5, 0.1, False)),
                              delivery("odom", odom)])
    xe, ye, te = tracking_error((0.15, -0.18, 0.25), start)  # (25)
    assert_allclose([out[0].msg.v, out[0].msg.w], smc.command(xe, ye, te, 0.4, 0.5), **TIGHT)
    assert out[1].msg == Reference(0.1, *start, 0.4, 0.5, xe, ye, te, out[0].msg.v,
                                   out[0].msg.w)
    # t = 0.2: no input; the reference moved along (24) with (0.4, 0.5) for 0.1 s.
    out = bus.step(200 * MS, [])
    ref = unicycle_step(*start, 0.4, 0.5, 0.1)
    assert_allclose(out[1].msg.x_d, ref[0], **TIGHT)
    assert_allclose([out[1].msg.y_d, out[1].msg.theta_d], ref[1:], **TIGHT)
    xe, ye, te = tracking_error((0.15, -0.18, 0.25), ref)
    assert_allclose([out[0].msg.v, out[0].msg.w], smc.command(xe, ye, te, 0.4, 0.5), **TIGHT)


# --- plant -------------------------------------------------------------------------------


def _with_receiver(target: str, policy: ReceiverSpec) -> ScenarioConfig:
    edges = paper_edges()
    (i,) = [k for k, e in enumerate(edges) if e.target == target]
    edges[i] = EdgeConfig(source=edges[i].source, target=target,
                          channel=ChannelConfig(receiver=policy))
    return ScenarioConfig(robot=FREE, graph=GraphConfig(edges=edges))


def _plant_run(watchdog_s):
    """The plant with the command edge's receiver: hold, or hold_then_zero after watchdog_s."""
    policy = ReceiverSpec() if watchdog_s is None else ReceiverSpec(kind="hold_then_zero",
                                                                     timeout_s=watchdog_s)
    node = make_node("plant", _with_receiver("plant.cmd", policy))
    # Commands sent every 0.1 s, delivered at the next plant step; 0.3-1.0 s all lost.
    cmds = {k * 100 * MS + 10 * MS: [delivery("cmd", Command(k * 0.1, 0.2 + 0.1 * k, 0.5))]
            for k in range(3)}
    bus = MockBus(node)
    bus.run(steps(node, 1200 * MS, cmds))
    return {round(m.t * 1000): m for m in bus.messages("truth")}


def test_plant_holds_its_last_command_through_a_loss():
    truths = _plant_run(None)
    assert truths[0].t_cmd == -1.0 and truths[0].v_cmd == 0.0
    assert (truths[210].t_cmd, truths[210].v_cmd) == (0.21, 0.4)  # arrived, acts from now on
    for ms in range(220, 1201, 10):
        tr = truths[ms]
        assert (tr.t_cmd, tr.v_cmd, tr.w_cmd, tr.v, tr.w) == (0.21, 0.4, 0.5, 0.4, 0.5)
    pose = unicycle_step(0.0, 0.0, 0.0, 0.2, 0.5, 0.1)
    pose = unicycle_step(*pose, 0.3, 0.5, 0.1)
    pose = unicycle_step(*pose, 0.4, 0.5, 0.99)  # held from 0.21 s to 1.2 s
    end = truths[1200]
    assert_allclose([end.x, end.y, end.theta], pose, rtol=0, atol=1e-9)  # 100 arcs vs one


def test_plant_watchdog_stops_the_robot_after_the_last_command():
    truths = _plant_run(0.605)  # fires at 0.815 s, between two plant steps
    assert (truths[810].v_cmd, truths[810].v) == (0.4, 0.4)
    for ms in range(820, 1201, 10):
        tr = truths[ms]
        assert (tr.t_cmd, tr.v_cmd, tr.w_cmd) == (0.21, 0.0, 0.0)
        assert (tr.x, tr.y, tr.theta) == (truths[820].x, truths[820].y, truths[820].theta)
    pose = unicycle_step(0.0, 0.0, 0.0, 0.2, 0.5, 0.1)
    pose = unicycle_step(*pose, 0.3, 0.5, 0.1)
    pose = unicycle_step(*pose, 0.4, 0.5, 0.605)
    assert_allclose([truths[1200].x, truths[1200].y, truths[1200].theta], pose, atol=1e-9)


def test_plant_reports_a_contact_once_as_an_event():
    cfg = ScenarioConfig(world=BOX_AHEAD, robot=FREE)
    node = make_node("plant", cfg)
    bus = MockBus(node)
    bus.run(steps(node, 1500 * MS, {10 * MS: [delivery("cmd", Command(0.0, 0.5, 0.0))]}))
    (event,) = bus.messages("event")
    # face at x = 0.75, footprint radius 0.25: contact at x = 0.5, reached 1.0 s after 0.01 s
    assert_allclose([event.t, event.x], [1.01, 0.5], atol=1e-6)
    last = bus.messages("truth")[-1]
    assert last.collided and abs(last.clearance) < 1e-6


def test_controller_zeroes_stale_desired_speeds_under_a_zero_policy():
    cfg = _with_receiver("controller.desired", ReceiverSpec(kind="zero", timeout_s=0.25))
    node = make_node("controller", cfg)
    bus = MockBus(node)
    # One Desired sent at 0 s, seen at the 0.1 s step; nothing after it (the depth link died).
    bus.run(steps(node, 500 * MS, {100 * MS: [delivery("desired", Desired(0.0, 0.3, 0.2, 0.0,
                                                                          False))]}))
    speeds = {round(m.t * 1000): (m.v_d, m.w_d) for m in bus.messages("reference")}
    assert speeds[0] == (0.0, 0.0)  # nothing yet
    assert speeds[100] == speeds[200] == (0.3, 0.2)  # fresh: 0.1 and 0.2 s old
    assert speeds[300] == speeds[400] == speeds[500] == (0.0, 0.0)  # older than 0.25 s
    # The default policy (hold) keeps using it.
    held = MockBus(make_node("controller", ScenarioConfig(robot=FREE)))
    held.run(steps(held.node, 500 * MS, {100 * MS: [delivery("desired", Desired(0.0, 0.3, 0.2,
                                                                                0.0, False))]}))
    assert {(m.v_d, m.w_d) for m in held.messages("reference")[1:]} == {(0.3, 0.2)}


def test_a_zero_policy_on_an_input_without_a_zero_value_is_a_config_error():
    config = _with_receiver("sensor.pose", ReceiverSpec(kind="hold_then_zero", timeout_s=0.6))
    with pytest.raises(ConfigError, match=r"graph.edges\[0\].channel.receiver.kind: .*"
                                          r"sensor.pose has none"):
        resolve_graph(config)
