"""Sensor node: the Kinect v2 depth camera on the robot.

State: the latest robot pose received (robot.start before any), the noise bank.
Inputs: `pose` (Pose, the physical link from the plant). Outputs: `frame` (DepthFrame, uint16
millimetres, 0 = invalid) at every step, rendered at the latest pose.
Parameters: scenario.sensor (intrinsics, mount, range, noise, rate_hz),
scenario.world.obstacles.
Randomness: a NoiseBank drawn from the step generator on the first step, then its windows.
The camera is this thread's for the mount (cpsnav.nodes.shared), dropped if a render raises.
"""

import numpy as np

from cpsnav.messages import DepthFrame, Pose
from cpsnav.node import Delivery, Emit, seconds
from cpsnav.nodes.base import NodeContext, PureNode
from cpsnav.nodes.shared import discard, shared
from cpsnav.sensing import DepthCamera, NoiseBank


class SensorNode(PureNode):
    INPUTS = {"pose": Pose}
    OUTPUTS = {"frame": DepthFrame}
    RATE_HZ = "sensor.rate_hz"
    MAX_STEPS_PER_BATCH = 1  # each frame goes out at once (cpsnav.node)

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx)
        config = ctx.scenario
        self.camera = shared(DepthCamera, config.sensor)
        self.camera.load_compiled()
        self.obstacles = list(config.world.obstacles)
        start = config.robot.start
        self.pose: Pose | None = None
        self._start = (start.x, start.y, start.theta)
        self._noise: NoiseBank | None = None

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        self.advance(t_ns)
        pose = self.newest(self.read(inbox)["pose"], self.pose)
        if pose is not None:
            self.pose = pose
        if self._noise is None:
            h, w = self.camera.shape
            self._noise = NoiseBank(rng, frame_size=h * w)
        at = self._start if self.pose is None else (self.pose.x, self.pose.y, self.pose.theta)
        try:
            depth_mm = self.camera.render_mm(at, self.obstacles, self._noise)
        except BaseException:  # e.g. Ctrl-C mid-render: its scratch buffer may be dirty
            discard(self.camera)
            raise
        return [Emit("frame", DepthFrame(seconds(t_ns), depth_mm))]
