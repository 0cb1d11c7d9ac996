"""Guidance node: depth frame -> desired speeds (v_d, w_d), Section III.

State: the newest frame used so far (to tell a new frame from none). Inputs: `frame`
(DepthFrame). Outputs: `desired` (Desired: v_d (4), w_d (2)/(3), x_c (11), facing) at a step
when a new frame arrived since the previous step; nothing when none did (a lost frame: the
controller keeps the desired it has). Parameters: scenario.guidance, scenario.sensor (the
camera the frames come from), scenario.robot.width. With scenario.guidance.script (Section
VII's cases) it ignores the frames and emits the scripted (v_d, w_d) at t at every step
(x_c = 0). The Guidance (and its camera) is this thread's for the sections it depends on
(cpsnav.nodes.shared): it keeps no state between frames.
"""

import numpy as np

from cpsnav.config import GuidanceConfig, SensorConfig
from cpsnav.control.paths import script_path
from cpsnav.guidance import Guidance
from cpsnav.messages import DepthFrame, Desired
from cpsnav.node import Delivery, Emit, seconds
from cpsnav.nodes.base import NodeContext, PureNode
from cpsnav.nodes.shared import shared
from cpsnav.sensing import DepthCamera


class GuidanceNode(PureNode):
    INPUTS = {"frame": DepthFrame}
    OUTPUTS = {"desired": Desired}
    RATE_HZ = "guidance.rate_hz"

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx)
        config = ctx.scenario
        self.guidance = shared(_guidance, config.guidance, config.sensor, config.robot.width)
        self._shape = self.guidance.camera.shape
        self.frame: DepthFrame | None = None
        script = config.guidance.script
        self.script = None if script is None else script_path(script)

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        self.advance(t_ns)
        if self.script is not None:
            vd, wd, _ = self.script(seconds(t_ns))
            return [Emit("desired", Desired(seconds(t_ns), vd, wd, 0.0, False))]
        frames = []
        for frame in self.read(inbox)["frame"]:
            if frame.depth_mm.shape == self._shape:
                frames.append(frame)
            else:
                self.dropped += 1
        frame = self.newest(frames, self.frame, strict=True)
        if frame is None:
            return []
        self.frame = frame
        out = self.guidance.step_mm(frame.depth_mm)
        desired = Desired(seconds(t_ns), out.v_d, out.w_d, out.x_c, out.facing_obstacle)
        return [Emit("desired", desired)]


def _guidance(config: GuidanceConfig, sensor: SensorConfig, robot_width: float) -> Guidance:
    """The guidance for this camera mount and robot (this thread's, cpsnav.nodes.shared)."""
    return Guidance(config, shared(DepthCamera, sensor), robot_width=robot_width)
