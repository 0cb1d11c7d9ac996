"""A proportional tracking law (ours, not from the paper): an example of a user controller
law, `controller: {law: "examples.proportional:Proportional", params: {kx: ..}}`
(configs/examples/proportional_law.yaml).

State: none. Inputs: the errors (x_e, y_e, theta_e) of (25) (robot minus reference, in the
robot frame: x_e > 0 means the robot is ahead of the reference) and (v_d, w_d).
Outputs: (v, w). Parameters: gains kx [1/s], ky [rad/(m s)], kth [1/s], all > 0.

  v = v_d cos(theta_e) - kx x_e
  w = w_d - ky y_e - kth theta_e
Along (26) this gives dx_e/dt = w y_e - kx x_e and, for small errors at constant v_d > 0,
y_e'' + kth y_e' + ky v_d y_e = 0: stable, though with no lateral action at v_d = 0.
"""

import math


class Proportional:
    memoryless = True  # a pure function of its inputs

    def __init__(self, kx: float = 1.0, ky: float = 4.0, kth: float = 3.0):
        for name, gain in (("kx", kx), ("ky", ky), ("kth", kth)):
            if not (math.isfinite(gain) and gain > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {gain!r}")
        self.kx, self.ky, self.kth = float(kx), float(ky), float(kth)

    def command(self, xe: float, ye: float, te: float, vd: float, wd: float) -> tuple[float, float]:
        v = vd * math.cos(te) - self.kx * xe
        w = wd - self.ky * ye - self.kth * te
        return v, w
