"""Low-pass filter on the desired speeds, between guidance and controller (ours, not from the
paper): an example of a user node kind, `kind: "examples.lowpass:LowPass"` in graph.nodes
(configs/examples/lowpass_filter.yaml).

State: the filtered (v_d, w_d), the newest Desired received and the previous step time.
Inputs: `desired` (Desired). Outputs: `desired` (Desired: the filtered v_d, w_d with x_c and
facing of the newest input) at every step from the first input on; nothing before it.
Parameters: `time_constant_s` tau > 0 (default 0.3 s); the rate is scenario.guidance.rate_hz
unless the graph node gives rate_hz.

Step t: y += alpha (u - y), alpha = 1 - exp(-dt / tau) (the exact discretisation of
tau y' = u - y for u held over dt, the time since the previous step); the first input passes
through unfiltered.
"""

import math

import numpy as np

from cpsnav.config import PositiveFloat
from cpsnav.configbase import Strict
from cpsnav.messages import Desired
from cpsnav.node import NS_PER_S, Delivery, Emit, seconds
from cpsnav.nodes import PureNode


class LowPass(PureNode):
    INPUTS = {"desired": Desired}
    OUTPUTS = {"desired": Desired}
    RATE_HZ = "guidance.rate_hz"

    class Params(Strict):
        time_constant_s: PositiveFloat = 0.3

    def __init__(self, ctx):
        super().__init__(ctx)
        self.tau = ctx.params.time_constant_s
        self.latest: Desired | None = None  # the newest input
        self.v: float | None = None  # the filtered v_d, w_d
        self.w = 0.0

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        previous = self.advance(t_ns)
        msg = self.newest(self.read(inbox)["desired"], self.latest)
        if msg is not None:
            self.latest = msg
        if self.latest is None:
            return []
        if self.v is None:  # the first input passes through
            self.v, self.w = self.latest.v_d, self.latest.w_d
        else:
            alpha = 1.0 - math.exp(-(t_ns - previous) / NS_PER_S / self.tau)
            self.v += alpha * (self.latest.v_d - self.v)
            self.w += alpha * (self.latest.w_d - self.w)
        out = Desired(seconds(t_ns), self.v, self.w, self.latest.x_c, self.latest.facing)
        return [Emit("desired", out)]
