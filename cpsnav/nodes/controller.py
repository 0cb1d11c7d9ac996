"""Controller node: reference (24), tracking errors (25) and the command (35).

State: the reference pose (x_d, y_d, theta_d) (controller.reference_start at t = 0, or
robot.start), the latest Desired (v_d = w_d = 0 before any) and the latest Odometry
(robot.start before any).
Inputs: `desired` (Desired), `odom` (Odometry). Outputs at every step t: `cmd` (Command v, w)
and `reference` (Reference: the pose at t, the (v_d, w_d) that drives it from t on, the errors
(25) and the command of this step; the monitor looks a held command's state up by its t).
Parameters: scenario.controller (kind or a user law, gains, rate_hz, reference_start),
scenario.robot.start, and the receiver policy of the edge into `desired` (hold by default;
`zero`/`hold_then_zero` stop the reference from timeout_s after the newest Desired on, e.g.
when the depth link is down).

Step t: integrate (24) from the previous step to t with the desired in force, then take the
newest inputs, compute (25) from the odometry pose and the command of make_controller.
"""

import numpy as np

from channel.timing import ReceiverPolicy
from cpsnav.control import ReferenceGenerator, make_controller, tracking_error
from cpsnav.messages import Command, Desired, Odometry, Reference
from cpsnav.node import NS_PER_S, Delivery, Emit, seconds, to_ns
from cpsnav.nodes.base import NodeContext, PureNode


class ControllerNode(PureNode):
    INPUTS = {"desired": Desired, "odom": Odometry}
    OUTPUTS = {"cmd": Command, "reference": Reference}
    RATE_HZ = "controller.rate_hz"
    ZERO_INPUTS = frozenset({"desired"})

    @classmethod
    def check(cls, ctx: NodeContext) -> None:
        make_controller(ctx.scenario.controller)  # a user law imports and builds

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx)
        config = ctx.scenario
        self.controller = make_controller(config.controller)
        start = config.robot.start
        ref = config.controller.reference_start or start
        self.reference = ReferenceGenerator(ref.x, ref.y, ref.theta)
        self.desired: Desired | None = None
        self._policy = ReceiverPolicy(ctx.receivers["desired"], zero=(0.0, 0.0))
        self._speeds = (0.0, 0.0)
        self.odom: Odometry | None = None
        self._start = (start.x, start.y, start.theta)

    @property
    def desired_speeds(self) -> tuple[float, float]:
        """(v_d, w_d) in force from the last step on: the newest Desired, or zero before any
        and, with a `zero`/`hold_then_zero` receiver policy, once it is older than timeout_s."""
        return self._speeds

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        previous = self.advance(t_ns)
        if previous is not None:
            self.reference.step(*self.desired_speeds, (t_ns - previous) / NS_PER_S)  # (24)
        msgs = self.read(inbox)
        for port, held in (("desired", self.desired), ("odom", self.odom)):
            msg = self.newest(msgs[port], held)
            if msg is not None:
                setattr(self, port, msg)
        pose = self._start if self.odom is None else (self.odom.x, self.odom.y, self.odom.theta)
        t = seconds(t_ns)
        if self.desired is not None:
            last = (self.desired.v_d, self.desired.w_d)
            self._speeds = self._policy.value(t_ns, last, to_ns(self.desired.t))
        vd, wd = self._speeds
        xe, ye, te = tracking_error(pose, self.reference.pose)  # (25)
        v, w = self.controller.command(xe, ye, te, vd, wd)  # (35), a baseline or a user law
        v, w = float(v), float(w)
        return [
            Emit("cmd", Command(t, v, w)),
            Emit("reference", Reference(t, *self.reference.pose, vd, wd, xe, ye, te, v, w)),
        ]
