"""Delay models: a constant plus jitter, drawn per sequence number.

State: none (draws are indexed by seq). Input: seq. Output: the delay in seconds (>= 0).
Parameters, by `kind`:
- constant: base_s.
- uniform: base_s + U[0, jitter_s).
- normal: N(base_s, sigma_s) truncated to [0, max_s] (max_s optional, > base_s).
- pareto: base_s + Pareto type I with `shape` (alpha) and `scale` (x_m): support [x_m, inf),
  mean x_m * alpha / (alpha - 1) for alpha > 1.

Draws come from `DrawStream(seed, link, "delays")` (uniform in [0, 1)) through the inverse CDF,
so the delay of message seq is a pure function of (seed, link, seq).
"""

import math

import numpy as np

from channel.seeding import DrawStream
from channel.specs import STD_NORMAL, ConstantDelay, DelaySpec, ParetoDelay, UniformDelay
from cpsnav.numerics import libm

_P_EPS = 1e-15  # keeps inverse-CDF arguments inside (0, 1)


def inverse_cdf(spec: DelaySpec, u: np.ndarray) -> np.ndarray:
    """Delays for uniform draws `u` in [0, 1)."""
    u = np.asarray(u, dtype=np.float64)
    if isinstance(spec, ConstantDelay):
        return np.full(u.shape, spec.base_s)
    if isinstance(spec, UniformDelay):
        return spec.base_s + spec.jitter_s * u
    if isinstance(spec, ParetoDelay):  # the C library's pow, not numpy's (cpsnav.numerics)
        return spec.base_s + spec.scale * libm(math.pow, 1.0 - u, -1.0 / spec.shape)
    a, b = spec.bounds()
    lo, hi = STD_NORMAL.cdf(a), STD_NORMAL.cdf(b)
    p = np.clip(lo + u * (hi - lo), _P_EPS, 1.0 - _P_EPS)
    z = np.array([STD_NORMAL.inv_cdf(float(x)) for x in p.ravel()]).reshape(u.shape)
    return np.clip(spec.base_s + spec.sigma_s * np.clip(z, a, b), 0.0, spec.max_s or math.inf)


class DelayModel:
    """The delay of each message of one link: `delay(seq)` in seconds."""

    def __init__(self, spec: DelaySpec, seed: int, link: str):
        self.spec = spec
        self._constant = spec.base_s if isinstance(spec, ConstantDelay) else None
        self._draws = DrawStream(seed, link, "delays")

    def delay(self, seq: int) -> float:
        if self._constant is not None:
            return self._constant
        return float(inverse_cdf(self.spec, np.array([self._draws.at(seq)]))[0])

    def many(self, seqs: np.ndarray) -> np.ndarray:
        """Delays of an array of sequence numbers."""
        return inverse_cdf(self.spec, self._draws.many(seqs))
