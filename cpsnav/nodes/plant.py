"""Plant node: the P3-DX (1) with its actuator, among the obstacles.

State: the Plant (pose, applied speeds, contacts), the actuator's command (zero before any)
and the step time it arrived t_cmd. Inputs: `cmd` (Command). Outputs at every step t:
`pose` (Pose), `odom` (Odometry), `truth` (Truth), and `event` (Collision) per contact that
began since the previous step. Parameters: scenario.robot (start, radius, plant rate,
limits, stop_on_contact), scenario.world, and the receiver policy of the edge into `cmd`.

Step t: integrate from the previous step to t with the command in force; then the newest
command of the inbox reaches the actuator (t_cmd = t) and acts from t on. The actuator holds
it through losses (receiver `hold`, the paper's assumption); with `zero` or
`hold_then_zero` (timeout_s 0.6: the P3-DX driver's watchdog) the command in force is zero
from t_cmd + timeout_s on. Truth reports the pose at t, the speeds applied over the step
that ended at t, and the actuator's state from t on: t_cmd (-1 before any command), the held
command's own stamp t_cmd_sent, the command in force (zero once the watchdog fired),
collided and the clearance at t. So Truth.t == Truth.t_cmd marks the step a command
arrived, and Truth.t > Truth.t_cmd a step during a hold.
"""

import numpy as np

from channel.timing import ReceiverPolicy
from cpsnav.messages import Collision, Command, Odometry, Pose, Truth
from cpsnav.node import NS_PER_S, Delivery, Emit, seconds
from cpsnav.nodes.base import NodeContext, PureNode
from cpsnav.plant import Plant
from cpsnav.world import World


class PlantNode(PureNode):
    INPUTS = {"cmd": Command}
    OUTPUTS = {"pose": Pose, "odom": Odometry, "truth": Truth, "event": Collision}
    RATE_HZ = "robot.plant_rate_hz"
    ZERO_INPUTS = frozenset({"cmd"})

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx)
        config = ctx.scenario
        self.plant = Plant(config.robot, World(config.world, config.robot.radius))
        self._policy = ReceiverPolicy(ctx.receivers["cmd"], zero=(0.0, 0.0))
        self.command: Command | None = None  # the last command the actuator got
        self.t_cmd_ns: int | None = None
        self._events = 0

    def command_at(self, t_ns: int) -> tuple[float, float]:
        """The (v, w) the actuator applies from `t_ns` on (until the next step)."""
        last = None if self.command is None else (self.command.v, self.command.w)
        return self._policy.value(t_ns, last, self.t_cmd_ns)

    def _integrate(self, t0: int, t1: int) -> None:
        """Hold the command in force over (t0, t1], split where the watchdog fires."""
        cuts = [t0, t1]
        if self.command is not None:
            off = self._policy.zero_from(self.t_cmd_ns)
            if off is not None and t0 < off < t1:
                cuts.insert(1, off)
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            self.plant.step(*self.command_at(a), (b - a) / NS_PER_S)  # (1)

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        previous = self.advance(t_ns)
        if previous is not None:
            self._integrate(previous, t_ns)
        s = self.plant.state
        t = seconds(t_ns)
        out = [Emit("pose", Pose(t, s.x, s.y, s.theta)),
               Emit("odom", Odometry(t, s.x, s.y, s.theta, s.v, s.w))]
        events = self.plant.collisions[self._events:]
        self._events += len(events)
        cmd = self.newest(self.read(inbox)["cmd"], self.command)
        if cmd is not None:
            self.command, self.t_cmd_ns = cmd, t_ns
        v_cmd, w_cmd = self.command_at(t_ns)
        t_cmd = -1.0 if self.t_cmd_ns is None else seconds(self.t_cmd_ns)
        t_sent = -1.0 if self.command is None else self.command.t
        clearance = self.plant.clearance  # at (s.x, s.y): computed by the plant step
        out.append(Emit("truth", Truth(t, s.x, s.y, s.theta, s.v, s.w, t_cmd, t_sent, v_cmd,
                                       w_cmd, s.collided, clearance)))
        out += [Emit("event", Collision(e.time, e.x, e.y, e.obstacle)) for e in events]
        return out
