"""Holds of the actuator: the three checks at one plant step, and what one hold adds up to.

A hold keeps one command, from its arrival (start) to the next arrival. Section VI's t is the
command's own instant t_cmd, with the errors (25), (v_d, w_d) and the command (46)-(47) the
controller computed then (CommandState); t + dt is each plant step of the hold, on ground
truth against the reference (24). The checks at t + dt (cpsnav.stability):
- `paper`: (56) and (57) exactly as printed, with the held v(t), w(t);
- `reaching`: (54) and (55) on the true state, ds/dt from (26) at the speeds applied;
- `signed` (ours): sgn(s_i) times the reaching law's residual <= 0, outside the boundary
  layer.
A check's margin is the smallest rhs - lhs of its inequalities (nan when none is judged); it
fails at a step when one of them fails beyond the tolerance (Condition.fails).
"""

import math
from dataclasses import dataclass

from cpsnav.config import MonitorConfig
from cpsnav.messages import LossHold
from cpsnav.node import NS_PER_S
from cpsnav.stability import (
    BurstCheck,
    Condition,
    Errors,
    burst_conditions,
    reaching_conditions,
    signed_conditions,
)

CHECKS = ("paper", "reaching", "signed")
NAN = math.nan


@dataclass(frozen=True)
class CommandState:
    """What the controller computed at the held command's instant t (its Reference)."""

    t_ns: int
    err: Errors  # (25), from the controller's odometry
    vd: float
    wd: float
    v: float  # (46)
    w: float  # (47)


@dataclass(frozen=True)
class StepChecks:
    """The checks at one plant step t + dt of a hold."""

    dt_s: float
    paper: BurstCheck
    reaching: tuple[Condition, Condition]
    signed: tuple[Condition | None, Condition | None]
    margin: dict[str, float]
    failed: dict[str, bool]


def _verdict(conditions: tuple[Condition | None, ...],
             config: MonitorConfig) -> tuple[float, bool]:
    judged = [c for c in conditions if c is not None]
    if not judged:
        return NAN, False
    return (min(c.margin for c in judged),
            any(c.fails(config.eps_abs, config.eps_rel) for c in judged))


def judge(cmd: CommandState, t_ns: int, err: Errors, vd: float, wd: float,
          rates: tuple[float, float], gains: tuple[float, float],
          config: MonitorConfig) -> StepChecks:
    """The three checks at t + dt = `t_ns`: true errors `err`, (v_d, w_d) there, the surface
    rates (ds1/dt, ds2/dt) at the applied speeds, the gains (k1, k2) of (35)."""
    k1, k2 = gains
    paper = burst_conditions(cmd.err, err, cmd.vd, cmd.wd, vd, wd, cmd.w, k1, k2)  # (56)-(57)
    reaching = reaching_conditions(err, *rates, k1, k2)  # (54)-(55)
    signed = signed_conditions(err, *rates, k1, k2, config.boundary_layer)  # ours
    verdicts = {"paper": _verdict((paper.c56, paper.c57), config),
                "reaching": _verdict(reaching, config),
                "signed": _verdict(signed, config)}
    return StepChecks((t_ns - cmd.t_ns) / NS_PER_S, paper, reaching, signed,
                      {k: v[0] for k, v in verdicts.items()},
                      {k: v[1] for k, v in verdicts.items()})


def _nan_min(a: float, b: float) -> float:
    return b if math.isnan(a) else min(a, b)


def _nan_max(a: float, b: float) -> float:
    return b if math.isnan(a) else max(a, b)


class HoldTally:
    """One hold's judged steps, added up: per check the dt of the first failure and the
    smallest margin (void steps, after the watchdog fired, count for neither), the range of
    the applied speeds, peak |s1|, |s2|, z1 at the start and the end."""

    def __init__(self, cmd: CommandState, start_ns: int, z1_start: float):
        self.cmd, self.start_ns, self.z1_start = cmd, start_ns, z1_start
        self.end_ns = start_ns
        self.z1_end = z1_start
        self.samples = self.void_samples = 0
        self.watchdog_ns: int | None = None
        self.v_range = self.w_range = (NAN, NAN)
        self.peak = [0.0, 0.0]
        self.first_fail = dict.fromkeys(CHECKS, NAN)
        self.min_margin = dict.fromkeys(CHECKS, NAN)
        self.min_margin_at = dict.fromkeys(CHECKS, NAN)

    def add(self, t_ns: int, checks: StepChecks | None, s: tuple[float, float],
            applied: tuple[float, float], z1: float) -> None:
        """One plant step of the hold; `checks` None: void (the watchdog's zero in force)."""
        self.end_ns, self.z1_end, self.samples = t_ns, z1, self.samples + 1
        v, w = applied
        self.v_range = (_nan_min(self.v_range[0], v), _nan_max(self.v_range[1], v))
        self.w_range = (_nan_min(self.w_range[0], w), _nan_max(self.w_range[1], w))
        self.peak = [max(self.peak[0], abs(s[0])), max(self.peak[1], abs(s[1]))]
        if checks is None:
            self.void_samples += 1
            return
        for name in CHECKS:
            margin = checks.margin[name]
            if checks.failed[name] and math.isnan(self.first_fail[name]):
                self.first_fail[name] = checks.dt_s
            best = self.min_margin[name]
            if not math.isnan(margin) and (math.isnan(best) or margin < best):
                self.min_margin[name], self.min_margin_at[name] = margin, checks.dt_s

    @property
    def length_ns(self) -> int:
        return self.end_ns - self.start_ns

    def record(self, t_ns: int, recovery_s: float) -> LossHold:
        """The LossHold of this hold, complete at `t_ns` (recovered after `recovery_s`, nan
        if not within the run)."""
        watchdog_s = NAN if self.watchdog_ns is None else (
            (self.watchdog_ns - self.start_ns) / NS_PER_S)
        per_check = []
        for name in CHECKS:
            per_check += [self.first_fail[name], self.min_margin[name], self.min_margin_at[name]]
        return LossHold(
            t_ns / NS_PER_S, self.cmd.t_ns / NS_PER_S, self.start_ns / NS_PER_S,
            self.length_ns / NS_PER_S, self.cmd.v, self.cmd.w, *self.v_range, *self.w_range,
            self.watchdog_ns is not None, watchdog_s, self.samples, self.void_samples,
            *per_check, *self.peak, self.z1_start, self.z1_end, recovery_s)
