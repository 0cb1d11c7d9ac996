"""Scenario configuration: pydantic models for world, robot, sensor, guidance and controller.

Every model forbids unknown fields. `load_scenario` reads a YAML or JSON file and raises
`ConfigError` naming the file, the field path and the offending value.
"""

import hashlib
import math
import os
import re
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from channel.config import ChannelConfig, check_link_name
from cpsnav.configbase import Strict, read_mapping, validate
from cpsnav.endpoints import parse_network_endpoint
from cpsnav.fault_config import NODE_FAULTS, FaultConfig
from cpsnav.loader import is_import_path

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Point = tuple[float, float]


# --- world -------------------------------------------------------------------------------


class Box(Strict):
    """An upright box: `size` = (length along its yaw axis, width), metres."""

    kind: Literal["box"] = "box"
    center: Point
    size: tuple[PositiveFloat, PositiveFloat]
    yaw_deg: float = 0.0
    height: PositiveFloat = 1.0


class Cylinder(Strict):
    """An upright cylinder."""

    kind: Literal["cylinder"] = "cylinder"
    center: Point
    radius: PositiveFloat
    height: PositiveFloat = 1.0


class Wall(Strict):
    """A wall segment from `start` to `end` with a thickness, centred on the segment."""

    kind: Literal["wall"] = "wall"
    start: Point
    end: Point
    thickness: PositiveFloat = 0.05
    height: PositiveFloat = 1.0

    @model_validator(mode="after")
    def _nonzero_length(self) -> "Wall":
        if math.dist(self.start, self.end) <= 0:
            raise ValueError("wall start and end must differ")
        return self


Obstacle = Annotated[Box | Cylinder | Wall, Field(discriminator="kind")]


class WorldConfig(Strict):
    obstacles: list[Obstacle] = []


# --- robot -------------------------------------------------------------------------------


class Pose(Strict):
    """Planar pose: x forward at start, y left, theta counter-clockwise in radians."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


class ActuatorLimits(Strict):
    """P3-DX actuator limits; `enabled: false` for the Section VII simulations."""

    enabled: bool = True
    max_speed: PositiveFloat = 1.2  # m/s
    max_turn_rate_deg: PositiveFloat = 300.0  # deg/s
    max_accel: PositiveFloat = 0.3  # m/s^2 (ARIA default TransAccel 300 mm/s^2)
    max_turn_accel_deg: PositiveFloat = 100.0  # deg/s^2 (ARIA default RotAccel)


class RobotConfig(Strict):
    start: Pose = Pose()
    radius: PositiveFloat = 0.25  # footprint radius, as ARIA models the P3-DX
    width: PositiveFloat = 0.381  # body width used by the passage test
    plant_rate_hz: PositiveFloat = 100.0
    limits: ActuatorLimits = ActuatorLimits()
    stop_on_contact: bool = True  # bumper-triggered stop, as the P3-DX firmware does


# --- sensor ------------------------------------------------------------------------------


class SensorConfig(Strict):
    """Kinect v2 depth camera (NOTES.md): factory intrinsics, 0.5-4.5 m range, 30 Hz."""

    width: Annotated[int, Field(gt=0)] = 512
    height: Annotated[int, Field(gt=0)] = 424
    fx: PositiveFloat = 365.46
    fy: PositiveFloat = 365.46
    cx: float = 254.88
    cy: float = 205.40
    min_range: PositiveFloat = 0.5
    max_range: PositiveFloat = 4.5
    mount_height: PositiveFloat = 0.45  # m above the floor
    tilt_deg: Annotated[float, Field(ge=0, lt=90)] = 30.0  # downward inclination
    noise: bool = True  # axial noise (Fankhauser et al. 2015)
    rate_hz: PositiveFloat = 30.0

    @model_validator(mode="after")
    def _range_order(self) -> "SensorConfig":
        if self.min_range >= self.max_range:
            raise ValueError("min_range must be below max_range")
        return self


# --- guidance and control ----------------------------------------------------------------


class ConstantScript(Strict):
    """Constant (v_d, w_d): Section VII's set point, line and circle."""

    kind: Literal["constant"] = "constant"
    v_d: float
    w_d: float


class RandomScript(Strict):
    """Section VII's smooth random path, drawn from `seed` (cpsnav.control.paths)."""

    kind: Literal["random"] = "random"
    seed: Annotated[int, Field(ge=0)] = 7


class GuidanceConfig(Strict):
    # kappa1, kappa2 and the ROI width are not given by the paper; these values let the default
    # mount (0.45 m, 30 deg down: the ROI sees about 0.7 m ahead) avoid obstacles.
    kappa1: PositiveFloat = 1.0  # (2), rad/s
    kappa2: PositiveFloat = 1.0  # (3), rad/s
    ground_threshold_m: PositiveFloat = 0.05  # obstacle if closer than the floor by this
    roi_width_fraction: Annotated[float, Field(gt=0, le=1)] = 0.8  # centre part of lower half
    centroid_scale: PositiveFloat = 1.0  # x_c in units of the ROI half-width
    center_window_px: Annotated[int, Field(ge=1)] = 5  # window for the centre depth
    # Ours, not the paper's: the input of (4). "obstacle": the speed_percentile-th percentile
    # of the depths of all obstacle pixels of the ROI (the nearest part of the obstacle sets
    # the speed); "centre": the paper's image-centre depth (the centre window's median).
    speed_input: Literal["obstacle", "centre"] = "obstacle"
    speed_percentile: Annotated[float, Field(gt=0, le=100)] = 10.0  # ours, for "obstacle"
    passage_margin_m: NonNegFloat = 0.1
    tie_break_turn: Literal["left", "right"] = "left"  # sgn(0) in (2): obstacle dead centre
    rate_hz: PositiveFloat = 30.0
    # predefined (v_d, w_d) instead of the depth guidance, which then ignores the frames
    script: Annotated[ConstantScript | RandomScript, Field(discriminator="kind")] | None = None


class KanayamaGains(Strict):
    """Kanayama et al. 1990 baseline (cpsnav/control/kanayama.py)."""

    kx: PositiveFloat = 10.0  # 1/s
    ky: PositiveFloat = 64.0  # 1/m^2
    ktheta: PositiveFloat = 16.0  # 1/m


class YangKimGains(Strict):
    """Unverified SMC on the NOTES.md Yang & Kim surfaces (cpsnav/control/yang_kim.py)."""

    k0: PositiveFloat = 10.0
    k1: PositiveFloat = 1.0
    k2: PositiveFloat = 0.5
    q1: PositiveFloat = 2.0
    q2: PositiveFloat = 0.5
    p1: PositiveFloat = 0.5
    p2: PositiveFloat = 0.2


class ControllerConfig(Strict):
    """The tracking law: a built-in `kind`, or a user `law` ('package.module:Class' with
    `command(xe, ye, te, vd, wd) -> (v, w)`, built as Class(**params)), which replaces it."""

    kind: Literal["switching_smc", "kanayama", "yang_kim"] = "switching_smc"
    law: str | None = None
    params: dict[str, Any] = {}
    k1: PositiveFloat = 5.0  # (35), switching SMC; the monitor's (56)-(57) use them too
    k2: PositiveFloat = 2.0
    rate_hz: PositiveFloat = 10.0
    reference_start: Pose | None = None  # the reference (24) at t = 0; robot.start if null
    kanayama: KanayamaGains = KanayamaGains()
    yang_kim: YangKimGains = YangKimGains()

    @field_validator("law")
    @classmethod
    def _law_syntax(cls, v: str | None) -> str | None:
        if v is not None and not is_import_path(v):
            raise ValueError(f"expected 'package.module:Class', got {v!r}")
        return v

    @model_validator(mode="after")
    def _law_or_kind(self) -> "ControllerConfig":
        if self.law is not None and self.kind != "switching_smc":
            raise ValueError(f"law replaces kind; remove kind {self.kind!r} or law")
        if self.params and self.law is None:
            raise ValueError("params are the user law's; set law or remove params")
        return self


class RunConfig(Strict):
    duration_s: PositiveFloat = 30.0
    seed: Annotated[int, Field(ge=0)] = 0
    mode: Literal["lockstep", "realtime"] = "lockstep"
    transport: Literal["zenoh", "inproc"] = "zenoh"


# --- process graph -----------------------------------------------------------------------

NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
RESERVED_NAMES = ("hub", "recorder")  # the launcher's and the recorder's liveliness tokens


class NodeConfig(Strict):
    """One node of the graph: its kind (a built-in name, or `package.module:Class` of a user
    class implementing cpsnav.node.Node), its rate if not the kind's own, its parameters
    (validated by the kind)."""

    kind: str
    rate_hz: PositiveFloat | None = None
    params: dict[str, Any] = {}

    @field_validator("kind")
    @classmethod
    def _kind_syntax(cls, v: str) -> str:
        if not (NODE_NAME.match(v) or is_import_path(v)):
            raise ValueError(f"expected a built-in kind or 'package.module:Class', got {v!r}")
        return v


PAPER_NODES = ("sensor", "guidance", "controller", "plant", "monitor")


def paper_nodes() -> dict[str, NodeConfig]:
    """The paper's five nodes (Fig. 1-2), each named after its kind."""
    return {name: NodeConfig(kind=name) for name in PAPER_NODES}


def _port_ref(value: str) -> str:
    node, dot, port = value.partition(".")
    if not (dot and NODE_NAME.match(node) and NODE_NAME.match(port)):
        raise ValueError(f"expected 'node.port', got {value!r}")
    return value


class EdgeConfig(Strict):
    """A directed edge from an output port to an input port; `channel: null` = ideal."""

    model_config = Strict.model_config | {"populate_by_name": True}

    source: str = Field(alias="from")
    target: str = Field(alias="to")
    channel: ChannelConfig | None = None
    name: str | None = None

    @field_validator("source", "target")
    @classmethod
    def _node_dot_port(cls, v: str) -> str:
        return _port_ref(v)

    @field_validator("name")
    @classmethod
    def _link_name(cls, v: str | None) -> str | None:
        return v if v is None else check_link_name(v)

    @property
    def label(self) -> str:
        """The edge's link name: `name`, or "<from>-><to>"."""
        return self.name or f"{self.source}->{self.target}"


WIRELESS = ChannelConfig()


def paper_edges() -> list[EdgeConfig]:
    """The paper's graph (Fig. 1-2): sensor -> guidance and controller -> plant are wireless."""
    pairs = [
        ("plant.pose", "sensor.pose", None),  # physical link on the robot
        ("sensor.frame", "guidance.frame", WIRELESS),
        ("guidance.desired", "controller.desired", None),
        ("plant.odom", "controller.odom", None),
        ("controller.cmd", "plant.cmd", WIRELESS),
        ("plant.truth", "monitor.truth", None),  # ground truth for the monitor
        ("controller.reference", "monitor.reference", None),
    ]
    return [EdgeConfig(source=s, target=t, channel=c) for s, t, c in pairs]


class GraphConfig(Strict):
    """The named nodes and which output feeds which input, through which channel. Whether
    the ports exist and their message types match is checked against the node kinds when
    the scenario is loaded (cpsnav.nodes.resolve_graph)."""

    nodes: dict[str, NodeConfig] = Field(default_factory=paper_nodes)
    edges: list[EdgeConfig] = Field(default_factory=paper_edges)

    @field_validator("nodes")
    @classmethod
    def _node_names(cls, v: dict[str, NodeConfig]) -> dict[str, NodeConfig]:
        for name in v:
            if not NODE_NAME.match(name):
                raise ValueError(f"node names are identifiers ([A-Za-z_][A-Za-z0-9_]*), "
                                 f"got {name!r}")
            if name in RESERVED_NAMES:
                raise ValueError(f"node name {name!r} is reserved ({', '.join(RESERVED_NAMES)})")
        if not v:
            raise ValueError("a graph needs at least one node")
        return v

    @model_validator(mode="after")
    def _edges_connect_nodes(self) -> "GraphConfig":
        seen_inputs: dict[str, str] = {}
        names: set[str] = set()
        for i, edge in enumerate(self.edges):
            for end in (edge.source, edge.target):
                node = end.partition(".")[0]
                if node not in self.nodes:
                    raise ValueError(f"edges[{i}] ({edge.label}): no node {node!r}; nodes: "
                                     f"{', '.join(self.nodes)}")
            if edge.target in seen_inputs:
                raise ValueError(
                    f"input {edge.target} is fed twice ({seen_inputs[edge.target]} and "
                    f"{edge.source})"
                )
            seen_inputs[edge.target] = edge.source
            if edge.label in names:
                raise ValueError(f"two edges are named {edge.label!r}")
            names.add(edge.label)
        if not self.edges:
            raise ValueError("a graph needs at least one edge: with none, no node gets input")
        return self


class MonitorConfig(Strict):
    """How the monitor judges holds (cpsnav/nodes/monitor.py; README, "The monitor")."""

    # a hold longer than this many command periods lost at least one command: a loss hold
    loss_hold_factor: Annotated[float, Field(gt=1)] = 1.5
    # |s_i| up to this: inside the boundary layer, where the signed check (ours) does not
    # judge s_i and where recovery ends
    boundary_layer: PositiveFloat = 0.01
    # a sample fails lhs <= rhs when lhs - rhs > eps_abs + eps_rel (|lhs| + |rhs|)
    eps_abs: NonNegFloat = 1e-9
    eps_rel: NonNegFloat = 1e-6


RECORD_MODES = ("full", "summary", "none")


class RecordingConfig(Strict):
    """What a run writes (`mode`), what run.mcap keeps of the depth stream (every n-th frame,
    scaled) and how often the writer flushes (bounds what a kill -9 loses).

    mode (ours): `full` writes config.json, run.mcap and summary.json; `summary` the same
    but run.mcap (no frame is encoded for the file); `none` writes nothing: the summary is
    only returned (cpsnav.run) or printed (`cpsnav run`). The summary and content hash are
    the same in every mode: the hash and the summary are built from every emit and fate
    whatever is written."""

    mode: Literal["full", "summary", "none"] = "full"
    depth_every_n: Annotated[int, Field(ge=1)] = 6
    depth_scale: Annotated[float, Field(gt=0, le=1)] = 0.5
    flush_s: PositiveFloat = 1.0

    def keeps_frame(self, seq: int) -> bool:
        """True if run.mcap keeps the depth frame `seq` of a stream (mode full: every
        depth_every_n-th); any other frame is hashed, never written."""
        return self.mode == "full" and seq % self.depth_every_n == 0


class DeploymentConfig(Strict):
    """Where a run over several hosts runs (README, "Deploying on several machines"): the
    router every session of the run connects to, the host groups with the nodes each one
    starts (`cpsnav agent NAME`), and the group where `cpsnav run` runs, which starts its own
    nodes and the recorder and waits for the others' liveliness up to `ready_timeout_s`.
    Every node of the graph is in exactly one group (checked with the graph)."""

    router: str | None = None  # tcp/HOST:PORT; `cpsnav run --connect` replaces it
    hosts: dict[str, list[str]]
    launcher: str
    ready_timeout_s: PositiveFloat = 60.0

    @field_validator("router")
    @classmethod
    def _router_endpoint(cls, v: str | None) -> str | None:
        if v is not None:
            parse_network_endpoint(v)
        return v

    @field_validator("hosts")
    @classmethod
    def _groups(cls, v: dict[str, list[str]]) -> dict[str, list[str]]:
        placed: dict[str, str] = {}
        for group, nodes in v.items():
            if not NODE_NAME.match(group):
                raise ValueError(f"host group names are identifiers, got {group!r}")
            for node in nodes:
                if node in placed:
                    raise ValueError(f"node {node!r} is in two host groups ({placed[node]} "
                                     f"and {group})")
                placed[node] = group
        return v

    @model_validator(mode="after")
    def _launcher_is_a_group(self) -> "DeploymentConfig":
        if self.launcher not in self.hosts:
            raise ValueError(f"launcher {self.launcher!r} is no host group; groups: "
                             f"{', '.join(self.hosts)}")
        return self

    def group_of(self) -> dict[str, str]:
        """Each node's host group."""
        return {node: group for group, nodes in self.hosts.items() for node in nodes}

    def remote(self) -> dict[str, str]:
        """The nodes the launcher does not start, with their host group."""
        return {n: g for n, g in self.group_of().items() if g != self.launcher}


MAX_SWITCHES = 2e6  # a timed Gilbert-Elliott chain's state switches in one run (16 MB)
SAFE_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,99}$")  # no '/', not hidden, not '..'


class ScenarioConfig(Strict):
    """One scenario: world, robot, components, the process graph, recording and the run."""

    name: str = "scenario"
    world: WorldConfig = WorldConfig()
    robot: RobotConfig = RobotConfig()
    sensor: SensorConfig = SensorConfig()
    guidance: GuidanceConfig = GuidanceConfig()
    controller: ControllerConfig = ControllerConfig()
    graph: GraphConfig = GraphConfig()
    monitor: MonitorConfig = MonitorConfig()
    recording: RecordingConfig = RecordingConfig()
    run: RunConfig = RunConfig()
    faults: list[FaultConfig] = []
    deployment: DeploymentConfig | None = None  # None: every node on this host

    @model_validator(mode="after")
    def _deployment_places_every_node(self) -> "ScenarioConfig":
        if self.deployment is None:
            return self
        placed = self.deployment.group_of()
        unknown = sorted(set(placed) - set(self.graph.nodes))
        unplaced = [n for n in self.graph.nodes if n not in placed]
        if unknown:
            raise ValueError(f"deployment.hosts: no node {unknown[0]!r} in the graph; nodes: "
                             f"{', '.join(self.graph.nodes)}")
        if unplaced:
            raise ValueError(f"deployment.hosts: node(s) {', '.join(unplaced)} in no host group")
        if self.run.mode != "lockstep":
            # realtime steps on the launcher's monotonic clock, which other hosts do not share
            raise ValueError("a deployment over several hosts runs in lockstep only, got "
                             f"run.mode {self.run.mode!r}")
        return self

    @field_validator("name")
    @classmethod
    def _safe_for_paths(cls, v: str) -> str:
        if not SAFE_NAME.match(v):
            raise ValueError("the name goes into paths (out/runs/<name>-seed<seed>): up to 100 "
                             "letters, digits, '_', '.', '-', not starting with '.'")
        return v

    @field_validator("run")
    @classmethod
    def _bounded_switching(cls, run: RunConfig, info: ValidationInfo) -> RunConfig:
        """A timed Gilbert-Elliott chain switching more than MAX_SWITCHES times in the run
        would draw (and keep) that many sojourns: refused."""
        graph = info.data.get("graph")
        for i, edge in enumerate(graph.edges if graph else ()):
            for j, spec in enumerate(edge.channel.loss if edge.channel else ()):
                if spec.kind == "timed_gilbert_elliott" and (
                        spec.switches(run.duration_s) > MAX_SWITCHES):
                    raise ValueError(
                        f"graph.edges[{i}].channel.loss[{j}]: mean_good_s + mean_bad_s = "
                        f"{spec.mean_good_s + spec.mean_bad_s:g} s gives "
                        f"{spec.switches(run.duration_s):.3g} state switches in "
                        f"{run.duration_s:g} s, more than {MAX_SWITCHES:.0e}; a chain that "
                        f"fast is a bernoulli loss at the link's rate")
        return run

    @field_validator("faults")
    @classmethod
    def _faults_name_the_graph(cls, faults: list, info: ValidationInfo) -> list:
        graph, run = info.data.get("graph"), info.data.get("run")
        if graph is None or run is None:
            return faults  # their own errors are reported
        nodes, edges = graph.nodes, {e.label for e in graph.edges}
        for i, f in enumerate(faults):
            where = f"faults[{i}] ({f.kind})"
            if f.kind in NODE_FAULTS:
                if f.node not in nodes:
                    raise ValueError(f"{where}: no node {f.node!r}; nodes: {', '.join(nodes)}")
                if nodes[f.node].kind == "plant":
                    raise ValueError(f"{where}: {f.node} is the plant, the physical robot and "
                                     f"its world, which cannot crash or stall")
            elif f.edge not in edges:
                raise ValueError(f"{where}: no edge {f.edge!r}; edges: {', '.join(edges)}")
            if f.at_s >= run.duration_s:
                raise ValueError(f"{where}: at_s {f.at_s} is not within the run (duration_s "
                                 f"{run.duration_s})")
        if faults and run.mode == "realtime" and run.transport == "zenoh":
            raise ValueError("faults are simulated-time events: they need run.mode lockstep "
                             "over Zenoh (realtime runs them only with run.transport inproc)")
        return faults


# --- loading -----------------------------------------------------------------------------


def validate_scenario(source: str, data: Any) -> ScenarioConfig:
    """Validate a scenario mapping; ConfigError naming `source`, the field path and the value."""
    return validate(ScenarioConfig, source, data)


def digest(config: ScenarioConfig) -> str:
    """16 hex digits of sha256 over the validated scenario: two hosts that loaded the same
    scenario (file, `--set`s and run fields) have the same digest."""
    return hashlib.sha256(config.model_dump_json(by_alias=True).encode()).hexdigest()[:16]


def load_scenario(path: str | os.PathLike) -> ScenarioConfig:
    """Load and validate a scenario file; raise ConfigError with file, field path and value."""
    return validate_scenario(str(path), read_mapping(path))
