"""Baseline: an UNVERIFIED kinematic SMC after the surfaces that NOTES.md attributes to
J.-M. Yang and J.-H. Kim, IEEE Trans. Robotics and Automation 15(3):578-587, 1999. This is NOT
a checked implementation of that paper: do not label its results "Yang & Kim (1999)".

State: the commanded linear speed v (integrated from dv/dt) and the last applied w, which
stand for the robot's measured speeds. Inputs: OUR errors (x_e, y_e, theta_e) of (25), (v_d, w_d)
and, optionally, dv_d/dt (default 0). Outputs: (v, w), one call per control period.
Parameters: k0, k1, k2 > 0 (surfaces), q1, q2 > 0 (proportional reaching), p1, p2 > 0
(switching reaching), period_s > 0.

Provenance. Only the surfaces and the reaching law come from a source, and that source is the
one-line summary in ../shared/paper/NOTES.md, not the paper:
  s1 = dx/dt + k1 x,  s2 = dy/dt + k2 y + k0 sgn(y) theta,  ds/dt = -Q s - P sgn(s),
with Q = diag(q1, q2), P = diag(p1, p2). Everything below is ours: the choice of Kanayama's
error e = R(theta)(p_r - p) = -(x_e, y_e, theta_e), with
  dx/dt = y w - v + v_r cos(theta),  dy/dt = -x w + v_r sin(theta),  dtheta/dt = w_r - w,
and the solution of the reaching law for the commands (ds1/dt for dv/dt, ds2/dt through
dtheta/dt = w_r - w for w):
  dv/dt = q1 s1 + p1 sgn(s1) + k1 dx/dt + y dw/dt + w dy/dt + dv_r/dt cos(theta)
          - v_r (w_r - w) sin(theta)
  w_c = w_r + [q2 s2 + p2 sgn(s2) + k2 dy/dt - w dx/dt - x dw/dt + dv_r/dt sin(theta)]
        / (v_r cos(theta) + k0 sgn(y)).
Also ours: w, dw/dt in the law are the last applied w and 0 (w held over a period); the gain
values (no published values were read); leaving out the paper's torque (dynamic) layer.
Unverified against the paper: the error convention, the sign in front of k0, the equation
numbers, the published control law and gains. The search tool's stored copies of Solea,
Filipescu & Nunes (Scribd; reported to build on these surfaces) and of Mu, Yan, Spurgeon & Mao,
IJMIC 2017 (docslib; a different kinematic SMC) give only their opening text, not the equations.
Behaviour: on the four Section VII cases (cpsnav/paper/sim.py, 20 s) |y_e| ends near 1-3 m:
it does not converge. Whether that is the method or our derivation is unknown.
"""

import math

from cpsnav.control.smc import _check_gain


def _sgn(a: float) -> float:
    return float((a > 0.0) - (a < 0.0))


class YangKimSMC:
    """Unverified SMC on the NOTES.md Yang & Kim surfaces; stateful: one `command` per period."""

    memoryless = False  # holds v and the last (v, w): evaluate once per control period

    def __init__(
        self,
        k0: float = 10.0,
        k1: float = 1.0,
        k2: float = 0.5,
        q1: float = 2.0,
        q2: float = 0.5,
        p1: float = 0.5,
        p2: float = 0.2,
        period_s: float = 0.1,
    ):
        gains = dict(k0=k0, k1=k1, k2=k2, q1=q1, q2=q2, p1=p1, p2=p2, period_s=period_s)
        for name, value in gains.items():
            setattr(self, name, _check_gain(name, value))
        self.reset()

    def reset(self, v: float = 0.0, w: float = 0.0) -> None:
        """Start from the robot speeds (v, w) (Section VII: v(0) = w(0) = 0)."""
        self.v, self.w = float(v), float(w)

    def _terms(self, xe: float, ye: float, te: float, vd: float) -> tuple[float, ...]:
        """Kanayama's error (x, y, theta), its rates dx/dt, dy/dt at the held (v, w), and s1, s2."""
        x, y, th = -xe, -ye, -te  # Kanayama's error, as Yang & Kim use it
        xdot = y * self.w - self.v + vd * math.cos(th)
        ydot = -x * self.w + vd * math.sin(th)
        s1 = xdot + self.k1 * x
        s2 = ydot + self.k2 * y + self.k0 * _sgn(y) * th
        return x, y, th, xdot, ydot, s1, s2

    def surfaces(self, xe: float, ye: float, te: float, vd: float) -> tuple[float, float]:
        """Yang & Kim's (s1, s2) at the current state (its v, w), from our errors (25)."""
        return self._terms(xe, ye, te, vd)[5:]

    def command(
        self,
        xe: float,
        ye: float,
        te: float,
        vd: float,
        wd: float,
        vd_dot: float = 0.0,
    ) -> tuple[float, float]:
        """(v, w) to apply for the next period; advances the internal v by one period.

        `vd_dot` is dv_d/dt (default 0); dw_d/dt does not enter the law.
        """
        x, y, th, xdot, ydot, s1, s2 = self._terms(xe, ye, te, vd)
        v, w, w_dot = self.v, self.w, 0.0
        den = vd * math.cos(th) + self.k0 * _sgn(y)
        num = self.q2 * s2 + self.p2 * _sgn(s2) + self.k2 * ydot - w * xdot - x * w_dot
        w_c = wd + (num + vd_dot * math.sin(th)) / den if den != 0.0 else wd
        v_dot = (
            self.q1 * s1 + self.p1 * _sgn(s1) + self.k1 * xdot + y * w_dot + w * ydot
            + vd_dot * math.cos(th) - vd * (wd - w) * math.sin(th)
        )
        self.v, self.w = v + v_dot * self.period_s, w_c
        return v, w_c
