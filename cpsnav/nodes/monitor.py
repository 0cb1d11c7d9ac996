"""Monitor node: Section VI on ground truth, every plant step, and a verdict per loss hold.

Inputs: `truth` (Truth, every plant step), `reference` (Reference, every controller step).
Outputs: `signals` (MonitorSample) for every truth sample with a reference before it, and
`holds` (LossHold) once per loss hold. Parameters: scenario.monitor (loss_hold_factor,
boundary_layer, eps_abs, eps_rel), scenario.controller.k1, k2 (the gains of (35), whatever
the law), the rate of the node feeding `reference` (the command period), the run's end.

The reference at any time tau is the latest sample at or before tau propagated by (24) with
its (v_d, w_d): the trajectory the controller's own generator follows. A hold starts at the
truth sample whose t_cmd is new and equals its t (the plant marks the arrival so) and holds
the command stamped t_cmd_sent; its state at that instant (errors (25), v_d, w_d, v, w) is
the controller's Reference stamped so (cpsnav.loss_holds.CommandState). The hold's steps are
the truth samples after its start up to and including the next arrival (the last state the
held command produced). When the arrival sample or that Reference is missing (a lossy truth
edge), the hold is not judged and is counted in `missed_holds`.

A hold is a loss hold when it lasts longer than loss_hold_factor command periods. That is
known only once it is that long, so the samples of a hold are held back until it is (at most
loss_hold_factor periods); then each is emitted with `loss` set. The watchdog's zero
(receiver hold_then_zero) shows as a Truth command other than the held one: from that
truth sample on, the steps are void. A loss hold's LossHold is emitted when |s1| and |s2|
are both back inside the boundary layer after it (recovery_s) or at the run's last step
(recovery nan). Theorem 1 is checked pointwise (min eig Q > 0 at the state), which is not
the paper's condition over an interval.
Assumes reference samples reach the monitor no later than the truth samples of their time
(true for the paper's graph, where both edges are ideal).
"""

import math
from bisect import bisect_left, bisect_right
from typing import Any

import numpy as np

from cpsnav.control import ReferenceGenerator, surfaces, tracking_error
from cpsnav.graph import end_ns
from cpsnav.loss_holds import CommandState, HoldTally, StepChecks, judge
from cpsnav.messages import LossHold, MonitorSample, Reference, Truth
from cpsnav.node import NS_PER_S, Delivery, Emit, step_times, to_ns
from cpsnav.nodes.base import NodeContext, PureNode
from cpsnav.stability import (
    krasovskii_min_eigenvalue,
    surface_rates,
    theorem2_assumption,
    z1,
    z1_rate_of,
)

NAN = math.nan
_UNJUDGED = dict(judged=False, loss=False, void=False, hold_start_s=NAN, dt_s=NAN, e1=NAN,
                 rhs56=NAN, lhs57=NAN, rhs57=NAN, ds1=NAN, rhs54=NAN, ds2=NAN, rhs55=NAN,
                 signed1=NAN, signed2=NAN, margin_paper=NAN, margin_reaching=NAN,
                 margin_signed=NAN, fail_paper=False, fail_reaching=False, fail_signed=False)


def _judged_fields(checks: StepChecks | None, start_ns: int, dt_s: float) -> dict[str, Any]:
    out = dict(_UNJUDGED, judged=True, void=checks is None, hold_start_s=start_ns / NS_PER_S,
               dt_s=dt_s)
    if checks is None:
        return out
    p, (c54, c55), (c1, c2) = checks.paper, checks.reaching, checks.signed
    out.update(e1=p.e1, rhs56=p.c56.rhs, lhs57=p.c57.lhs, rhs57=p.c57.rhs, ds1=c54.lhs,
               rhs54=c54.rhs, ds2=c55.lhs, rhs55=c55.rhs,
               signed1=NAN if c1 is None else c1.lhs, signed2=NAN if c2 is None else c2.lhs)
    for name, margin in checks.margin.items():
        out[f"margin_{name}"], out[f"fail_{name}"] = margin, checks.failed[name]
    return out


class _State:
    """The truth against the reference at one plant step: errors (25), (v_d, w_d) there,
    the surfaces (28) and z1 (37)."""

    def __init__(self, err: tuple[float, float, float], vd: float, wd: float):
        self.err, self.vd, self.wd = err, vd, wd
        self.s = surfaces(*err)  # (28)
        self.z1 = z1(err[0], err[1])  # (37)


class _Hold:
    """The hold in force: its arrival, its tally (None: not judged, a missed hold), whether
    it is a loss hold (None: not known yet) and its samples held back until that is known."""

    def __init__(self, start_ns: int, tally: HoldTally | None):
        self.start_ns, self.tally = start_ns, tally
        self.loss: bool | None = None
        self.waiting: list[dict[str, Any]] = []


class MonitorNode(PureNode):
    INPUTS = {"truth": Truth, "reference": Reference}
    OUTPUTS = {"signals": MonitorSample, "holds": LossHold}
    RATE_HZ = "robot.plant_rate_hz"

    def __init__(self, ctx: NodeContext):
        super().__init__(ctx)
        config = ctx.scenario
        self.config = config.monitor
        self.gains = (config.controller.k1, config.controller.k2)
        command_hz = ctx.input_rates.get("reference", config.controller.rate_hz)
        self.loss_after_ns = round(self.config.loss_hold_factor * NS_PER_S / command_hz)
        self.last_step_ns = step_times(ctx.rate_hz, end_ns(config))[-1]
        self.hold: _Hold | None = None
        self.missed_holds = 0
        self._ended: list[HoldTally] = []  # loss holds waiting for their recovery
        self._refs: list[tuple[int, Reference]] = []  # sorted by time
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

    def _command_state(self, t_sent: float) -> CommandState | None:
        """The controller's state when it computed the command stamped `t_sent`."""
        t_ns = to_ns(t_sent)
        i = bisect_left(self._refs, t_ns, key=lambda r: r[0])
        if i == len(self._refs) or self._refs[i][0] != t_ns:
            return None
        r = self._refs[i][1]
        return CommandState(t_ns, (r.x_e, r.y_e, r.theta_e), r.v_d, r.w_d, r.v, r.w)

    def step(self, t_ns: int, inbox: list[Delivery], rng: np.random.Generator) -> list[Emit]:
        self.advance(t_ns)
        msgs = self.read(inbox)
        for r in msgs["reference"]:
            t_ref = to_ns(r.t)
            self._refs.insert(bisect_right(self._refs, t_ref, key=lambda x: x[0]), (t_ref, r))
        out: list[Emit] = []
        for truth in sorted(msgs["truth"], key=lambda m: m.t):
            tau = to_ns(truth.t)
            if self._t_truth is not None and tau <= self._t_truth:
                self.stale += 1
                continue
            self._t_truth = tau
            out += self._on_truth(truth, tau)
        if t_ns >= self.last_step_ns:
            out += self._finish(t_ns)
        self._prune()
        return out

    def _prune(self) -> None:
        """Keep the references in force at the last truth and later, and those from the held
        command's instant on (a later command is not older)."""
        if self._t_truth is None:
            return
        keep = bisect_right(self._refs, self._t_truth, key=lambda r: r[0]) - 1
        hold = self.hold
        if hold is not None and hold.tally is not None:
            keep = min(keep, bisect_left(self._refs, hold.tally.cmd.t_ns, key=lambda r: r[0]))
        del self._refs[:max(keep, 0)]

    def _on_truth(self, truth: Truth, tau: int) -> list[Emit]:
        hold = self.hold
        arrival = truth.t_cmd >= 0 and (hold is None or to_ns(truth.t_cmd) != hold.start_ns)
        ref = self.reference_at(tau)
        out: list[Emit] = []
        state = None
        if ref is not None:
            state = _State(tracking_error((truth.x, truth.y, truth.theta), ref[0]), *ref[1:])
            out += self._file(self._sample(truth, tau, state, hold, arrival), hold)
        if arrival:
            out += self._close(hold)
            self._open(truth, tau, state)
        if state is not None:
            out += self._recovered(tau, state)
        return out

    def _sample(self, truth: Truth, tau: int, state: "_State", hold: _Hold | None,
                arrival: bool) -> dict[str, Any]:
        """The MonitorSample fields of `truth`, judged in `hold` when it is one."""
        err, vd, wd, (s1, s2), z = state.err, state.vd, state.wd, state.s, state.z1
        k1, k2 = self.gains
        applied = (truth.v, truth.w)
        sample = dict(
            t=truth.t, s1=s1, s2=s2, z1=z, z1_rate=z1_rate_of(err, *applied, vd, wd),
            z1_rate_42=-wd * z,  # (42) on s1 = s2 = 0
            min_eig_q=krasovskii_min_eigenvalue(s1, s2, z, vd, wd, k1, k2),  # Theorem 1
            theorem2=theorem2_assumption(s1, s2, k1, k2), **_UNJUDGED)
        if hold is None or hold.tally is None or tau <= hold.start_ns:
            return sample
        tally = hold.tally
        if tally.watchdog_ns is None and not arrival and (truth.v_cmd, truth.w_cmd) != (
                tally.cmd.v, tally.cmd.w):
            tally.watchdog_ns = tau  # the actuator's zero from here on: void
        checks = None
        if tally.watchdog_ns is None:
            rates = surface_rates(err, *applied, vd, wd)  # (26) at the applied speeds
            checks = judge(tally.cmd, tau, err, vd, wd, rates, self.gains, self.config)
        tally.add(tau, checks, state.s, applied, z)
        sample.update(_judged_fields(checks, hold.start_ns,
                                     (tau - tally.cmd.t_ns) / NS_PER_S))
        if hold.loss is None and tau - hold.start_ns > self.loss_after_ns:
            hold.loss = True
        return sample

    def _file(self, sample: dict[str, Any], hold: _Hold | None) -> list[Emit]:
        """Emit `sample` now, or hold it back with its hold's until the hold's kind is known."""
        if not sample["judged"]:
            return [Emit("signals", MonitorSample(**sample))]
        hold.waiting.append(sample)
        return self._release(hold) if hold.loss is not None else []

    def _release(self, hold: _Hold) -> list[Emit]:
        out = [Emit("signals", MonitorSample(**dict(s, loss=hold.loss))) for s in hold.waiting]
        hold.waiting = []
        return out

    def _close(self, hold: _Hold | None) -> list[Emit]:
        """End `hold` at its last judged step: a loss hold waits for its recovery."""
        if hold is None or hold.tally is None:
            return []
        if hold.loss is None:
            hold.loss = False
        out = self._release(hold)
        if hold.loss:
            self._ended.append(hold.tally)
        return out

    def _open(self, truth: Truth, tau: int, state: "_State | None") -> None:
        cmd = self._command_state(truth.t_cmd_sent) if to_ns(truth.t_cmd) == tau else None
        if cmd is None or state is None:
            self.missed_holds += 1
            self.hold = _Hold(to_ns(truth.t_cmd), None)
        else:
            self.hold = _Hold(tau, HoldTally(cmd, tau, state.z1))

    def _recovered(self, tau: int, state: "_State") -> list[Emit]:
        """The ended loss holds' records once |s1|, |s2| are inside the boundary layer."""
        layer = self.config.boundary_layer
        if not self._ended or max(abs(state.s[0]), abs(state.s[1])) > layer:
            return []
        out = [Emit("holds", t.record(tau, (tau - t.end_ns) / NS_PER_S)) for t in self._ended]
        self._ended = []
        return out

    def _finish(self, t_ns: int) -> list[Emit]:
        """At the run's last step: the hold in force ends, and every loss hold not yet
        recovered is emitted with recovery nan."""
        hold = self.hold
        out: list[Emit] = []
        if hold is not None and hold.tally is not None:
            if hold.loss is None:
                hold.loss = hold.tally.length_ns > self.loss_after_ns
            out += self._close(hold)
        self.hold = None
        out += [Emit("holds", t.record(t_ns, NAN)) for t in self._ended]
        self._ended = []
        return out
