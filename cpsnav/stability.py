"""Stability checks of Section VI: z1 (37), (42), Theorem 1's Krasovskii Q, Theorem 2's
assumption, the burst-loss conditions (56)-(57), the reaching conditions (54)-(55) and our
sign-correct form of them. Pure functions, no state.

Inputs: tracking errors (25), desired speeds (v_d, w_d), the held command during a loss, the
applied speeds, and the gains k1, k2 of (35). Outputs: numbers, matrices and Conditions
lhs <= rhs with their margin rhs - lhs.

What the derivation gives where the print differs (checked in tests/test_stability.py):
- J, row 3: from (42), df3/ds1 = -w_d + k2 B_s + 2 v_d C_s - k1 A_s. The printed J has only
  -w_d + k2 B_s there; (45) uses the full entry (its factor w_d - k2 B_s - 2 v_d C_s + k1 A_s).
  `jacobian` uses the derived entry. (The text's f3 with "- 2 v_d sin + 2 v_d sin" is garbled;
  (42) is used.)
- (44): the second leading minor of Q is 4 k1 k2 A_s D_s - k1^2 A_s^2 (the print drops the
  square on A_s); det Q equals (45) with its first term doubled, 2 (w_d - k2 B_s)[...].
- (48)-(49): a closing bracket is missing after y_e(t + dt); with it restored they are (31)
  with (26) at t + dt under the held v(t), w(t), and substituting (46)-(47) gives (50)-(53)
  exactly. So (51) and (53) hold only when the held (v, w) were computed by (35) at t from the
  same errors; the monitor takes t as the command's own instant and the errors the controller
  computed then, so that they do.
- (54)-(57) are blind to the sign of s. The reaching law (36) is an equality; its one-sided
  form must bound d|s1|/dt. For s1 < 0, tanh s1 < 0 and (54) reads ds1/dt <= k1 |tanh s1|,
  which every ds1/dt <= 0 satisfies: s1 may run away from 0 at any speed. (56) is (54) with
  (51) substituted and inherits it; (55) and (57) likewise for s2. `signed_conditions` (ours)
  is the one-sided form that means convergence: sgn(s1) (ds1/dt + k1 tanh s1) <= 0 and
  sgn(s2) (ds2/dt - k1 tanh s1 + k2 tanh s2) <= 0.
"""

import math
from dataclasses import dataclass

import numpy as np

from cpsnav.control.smc import surfaces
from cpsnav.control.tracking import error_dynamics
from cpsnav.numerics import smallest_eigenvalue_3x3

Errors = tuple[float, float, float]


def z1(xe: float, ye: float) -> float:
    """z1 = x_e + y_e, (37)."""
    return xe + ye


def z1_rate(s1: float, s2: float, z: float, vd: float, wd: float, k1: float, k2: float) -> float:
    """dz1/dt under (35), (42). On s1 = s2 = 0 it is -w_d z1."""
    return (
        -wd * (z + s1) + k2 * (z + s1) * math.tanh(s2) + 2.0 * vd * math.sin(s1 + s2)
        - k1 * math.tanh(s1)
    )  # (42)


def jacobian(
    s1: float, s2: float, z: float, vd: float, wd: float, k1: float, k2: float
) -> np.ndarray:
    """J of f = (ds1/dt, ds2/dt, dz1/dt) from (36) and (42) with respect to (s1, s2, z1)."""
    a_s = 1.0 / math.cosh(s1) ** 2
    b_s = math.tanh(s2)
    c_s = math.cos(s1 + s2)
    d_s = 1.0 / math.cosh(s2) ** 2
    e_s = z + s1
    return np.array(
        [
            [-k1 * a_s, 0.0, 0.0],
            [k1 * a_s, -k2 * d_s, 0.0],
            [-wd + k2 * b_s + 2.0 * vd * c_s - k1 * a_s, k2 * e_s * d_s + 2.0 * vd * c_s,
             -wd + k2 * b_s],
        ]
    )


def krasovskii_q(
    s1: float, s2: float, z: float, vd: float, wd: float, k1: float, k2: float
) -> np.ndarray:
    """Q = -(J^T P + P J) with P = I (Theorem 1)."""
    j = jacobian(s1, s2, z, vd, wd, k1, k2)
    return -(j.T + j)


def krasovskii_min_eigenvalue(
    s1: float, s2: float, z: float, vd: float, wd: float, k1: float, k2: float
) -> float:
    """Smallest eigenvalue of Q: Theorem 1's condition holds at this state when it is > 0
    (the same bits on every CPU, cpsnav.numerics)."""
    (q00, q01, q02), (_, q11, q12), (_, _, q22) = krasovskii_q(s1, s2, z, vd, wd, k1,
                                                               k2).tolist()
    return smallest_eigenvalue_3x3(q00, q01, q02, q11, q12, q22)


def theorem2_assumption(s1: float, s2: float, k1: float, k2: float) -> bool:
    """Theorem 2's assumption |k1 tanh s1| > |k2 tanh s2|."""
    return abs(k1 * math.tanh(s1)) > abs(k2 * math.tanh(s2))


def held_surface_rates(
    err: Errors, vd: float, wd: float, v_held: float, w_held: float
) -> tuple[float, float]:
    """(ds1/dt, ds2/dt) while the actuator holds (v, w): (48)-(49) with the bracket restored."""
    xe, ye, te = err
    ds1 = w_held * (xe + ye) - vd * (math.cos(te) + math.sin(te)) + v_held  # (48)
    ds2 = -w_held * (xe + ye) - v_held + w_held + vd * (math.cos(te) + math.sin(te)) - wd  # (49)
    return ds1, ds2


def e1(err_t: Errors, err_dt: Errors, vd_t: float, vd_dt: float, w_held: float) -> float:
    """e1(dt) as written after (51)."""
    xe0, ye0, te0 = err_t
    xe1, ye1, te1 = err_dt
    return (
        w_held * (ye1 + xe1) - vd_dt * (math.cos(te1) + math.sin(te1))
        - w_held * (ye0 + xe0) + vd_t * (math.cos(te0) + math.sin(te0))
    )


def e2(wd_t: float, wd_dt: float) -> float:
    """e2(dt) = -w_d(t + dt) + w_d(t), after (53)."""
    return -wd_dt + wd_t


def surface_rates(err: Errors, v: float, w: float, vd: float, wd: float) -> tuple[float, float]:
    """(ds1/dt, ds2/dt) of the surfaces (28) along (26) at the speeds (v, w) applied."""
    dxe, dye, dte = error_dynamics(*err, v, w, vd, wd)  # (26)
    return dxe - dye, -dxe + dye + dte  # (28)


def z1_rate_of(err: Errors, v: float, w: float, vd: float, wd: float) -> float:
    """dz1/dt = dx_e/dt + dy_e/dt along (26) at the speeds (v, w) applied, (37)."""
    dxe, dye, _ = error_dynamics(*err, v, w, vd, wd)  # (26)
    return dxe + dye


@dataclass(frozen=True)
class Condition:
    """One inequality lhs <= rhs: (54)-(57) or a signed check."""

    lhs: float
    rhs: float

    @property
    def holds(self) -> bool:
        return self.lhs <= self.rhs

    @property
    def margin(self) -> float:
        """rhs - lhs: how far from failing (< 0: failing)."""
        return self.rhs - self.lhs

    def fails(self, eps_abs: float, eps_rel: float) -> bool:
        """lhs exceeds rhs by more than eps_abs + eps_rel (|lhs| + |rhs|)."""
        return self.lhs - self.rhs > eps_abs + eps_rel * (abs(self.lhs) + abs(self.rhs))


def reaching_conditions(err_dt: Errors, ds1: float, ds2: float, k1: float,
                        k2: float) -> tuple[Condition, Condition]:
    """(54) ds1/dt <= -k1 tanh s1 and (55) ds2/dt <= k1 tanh s1 - k2 tanh s2, at t + dt."""
    s1, s2 = surfaces(*err_dt)  # (28)
    t1, t2 = math.tanh(s1), math.tanh(s2)
    return Condition(ds1, -k1 * t1), Condition(ds2, k1 * t1 - k2 * t2)  # (54), (55)


def signed_conditions(err_dt: Errors, ds1: float, ds2: float, k1: float, k2: float,
                      layer: float) -> tuple[Condition | None, Condition | None]:
    """Ours: sgn(s1) (ds1/dt + k1 tanh s1) <= 0 and sgn(s2) (ds2/dt - k1 tanh s1 + k2 tanh s2)
    <= 0, (36) as a bound on d|s_i|/dt; None for s_i inside the boundary layer |s_i| <= layer."""
    s1, s2 = surfaces(*err_dt)  # (28)
    t1, t2 = math.tanh(s1), math.tanh(s2)
    c1 = Condition(math.copysign(1.0, s1) * (ds1 + k1 * t1), 0.0)  # (36), first row
    c2 = Condition(math.copysign(1.0, s2) * (ds2 - k1 * t1 + k2 * t2), 0.0)  # (36), second row
    return (c1 if abs(s1) > layer else None), (c2 if abs(s2) > layer else None)


@dataclass(frozen=True)
class BurstCheck:
    """e1, e2 and the two conditions (56), (57) over one hold of length dt."""

    e1: float
    e2: float
    c56: Condition
    c57: Condition


def burst_conditions(
    err_t: Errors,
    err_dt: Errors,
    vd_t: float,
    wd_t: float,
    vd_dt: float,
    wd_dt: float,
    w_held: float,
    k1: float,
    k2: float,
) -> BurstCheck:
    """(56) e1 <= k1 [tanh s1(t) - tanh s1(t+dt)] and
    (57) e2 - e1 <= k1 [tanh s1(t+dt) - tanh s1(t)] + k2 [tanh s2(t) - tanh s2(t+dt)].

    `err_t`, `err_dt`: (x_e, y_e, theta_e) at the last delivered command t and at t + dt;
    `w_held`: the angular command applied since t.
    """
    s1a, s2a = surfaces(*err_t)
    s1b, s2b = surfaces(*err_dt)
    t1a, t1b, t2a, t2b = math.tanh(s1a), math.tanh(s1b), math.tanh(s2a), math.tanh(s2b)
    a = e1(err_t, err_dt, vd_t, vd_dt, w_held)
    b = e2(wd_t, wd_dt)
    return BurstCheck(
        e1=a,
        e2=b,
        c56=Condition(a, k1 * (t1a - t1b)),  # (56)
        c57=Condition(b - a, k1 * (t1b - t1a) + k2 * (t2a - t2b)),  # (57)
    )
