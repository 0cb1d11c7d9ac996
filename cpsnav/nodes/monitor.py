"""Monitor node: the burst-loss conditions (56)-(57) on ground truth, Section VI.

State: the controller's reference samples not yet superseded, the t_cmd of the last truth
sample, and the current hold (t0, errors (25) at t0, v_d and w_d at t0, the held w).
Inputs: `truth` (Truth, every plant step), `reference` (Reference, every controller step).
Outputs: `signals` (MonitorSample) for every truth sample during a hold (truth.t > t_cmd):
e1 with the right side of (56), both sides of (57), their verdicts, and at truth.t z1 (37),
the smallest eigenvalue of Theorem 1's Q and Theorem 2's assumption.
Parameters: scenario.controller.k1, k2 (the gains of (35)), robot.plant_rate_hz (its rate).

The reference at any time tau is the latest sample at or before tau propagated by (24) with
its (v_d, w_d): the trajectory the controller's own generator follows (bit for bit at the
controller's next step). A hold starts at the truth sample whose t_cmd is new and equals its
t (the plant marks the arrival so); when that sample is missing (a lossy truth edge) or no
reference precedes it, the hold is not evaluated and counted in `missed_holds`.
Assumes reference samples reach the monitor no later than the truth samples of their time
(true for the paper's graph, where both edges are ideal).
"""

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from cpsnav.control import ReferenceGenerator, surfaces, tracking_error
from cpsnav.messages import MonitorSample, Reference, Truth
from cpsnav.node import NS_PER_S, Delivery, Emit, to_ns
from cpsnav.nodes.base import NodeContext, PureNode
from cpsnav.stability import (
    Errors,
    burst_conditions,
    krasovskii_min_eigenvalue,
    theorem2_assumption,
    z1,
)


@dataclass(frozen=True)
class Hold:
    """The actuator's state when the last delivered command arrived, at t0."""

    t0_ns: int
    err: Errors  # (25) at t0
    vd: float
    wd: float
    w_held: float


class MonitorNode(PureNode):
    INPUTS = {"truth": Truth, "reference": Reference}
    OUTPUTS = {"signals": MonitorSample}
    RATE_HZ = "robot.plant_rate_hz"

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx)
        self.k1, self.k2 = ctx.scenario.controller.k1, ctx.scenario.controller.k2
        self.hold: Hold | None = None
        self.holds = 0
        self.missed_holds = 0
        self._refs: list[tuple[int, Reference]] = []  # sorted by time
        self._t_cmd = -1.0
        self._t_truth: int | None = None

    def reference_at(self, t_ns: int) -> tuple[tuple[float, float, float], float, float] | None:
        """(reference pose, v_d, w_d) at `t_ns`: (24) from the latest sample at or before it."""
        i = bisect_right(self._refs, t_ns, key=lambda r: r[0])
        if i == 0:
            return None
        t_ref, r = self._refs[i - 1]
        pose = ReferenceGenerator(r.x_d, r.y_d, r.theta_d).step(
            r.v_d, r.w_d, (t_ns - t_ref) / NS_PER_S
        )  # (24)
        return pose, r.v_d, r.w_d

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        self.advance(t_ns)
        msgs = self.read(inbox)
        for r in msgs["reference"]:
            t_ref = to_ns(r.t)
            self._refs.insert(bisect_right(self._refs, t_ref, key=lambda x: x[0]), (t_ref, r))
        out = []
        for truth in sorted(msgs["truth"], key=lambda m: m.t):
            tau = to_ns(truth.t)
            if self._t_truth is not None and tau <= self._t_truth:
                self.stale += 1
                continue
            self._t_truth = tau
            sample = self._check(truth, tau)
            if sample is not None:
                out.append(Emit("signals", sample))
        if self._t_truth is not None:  # keep the sample in force at the last truth and later
            keep = max(bisect_right(self._refs, self._t_truth, key=lambda r: r[0]) - 1, 0)
            del self._refs[:keep]
        return out

    def _check(self, truth: Truth, tau: int) -> MonitorSample | None:
        pose = (truth.x, truth.y, truth.theta)
        if truth.t_cmd != self._t_cmd:  # a command arrived: a new hold starts at t_cmd
            self._t_cmd, self.hold = truth.t_cmd, None
            if truth.t_cmd < 0:
                return None
            ref = self.reference_at(tau)
            if to_ns(truth.t_cmd) != tau or ref is None:
                self.missed_holds += 1
                return None
            ref_pose, vd, wd = ref
            self.hold = Hold(tau, tracking_error(pose, ref_pose), vd, wd, truth.w_cmd)  # (25)
            self.holds += 1
            return None
        hold = self.hold
        if hold is None or tau <= hold.t0_ns:
            return None
        ref = self.reference_at(tau)
        if ref is None:
            return None
        ref_pose, vd, wd = ref
        err = tracking_error(pose, ref_pose)  # (25)
        k1, k2 = self.k1, self.k2
        check = burst_conditions(hold.err, err, hold.vd, hold.wd, vd, wd, hold.w_held, k1, k2)
        s1, s2 = surfaces(*err)  # (28)
        z = z1(err[0], err[1])  # (37)
        return MonitorSample(
            t=truth.t,
            hold_s=(tau - hold.t0_ns) / NS_PER_S,
            e1=check.e1,
            rhs56=check.c56.rhs,
            ok56=check.c56.holds,  # (56)
            lhs57=check.c57.lhs,
            rhs57=check.c57.rhs,
            ok57=check.c57.holds,  # (57)
            z1=z,
            min_eig_q=krasovskii_min_eigenvalue(s1, s2, z, vd, wd, k1, k2),  # Theorem 1
            theorem2=theorem2_assumption(s1, s2, k1, k2),
        )
