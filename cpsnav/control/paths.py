"""Predefined reference speeds (Section VII): t -> (v_d, w_d, dv_d/dt).

`random_path(seed)`: v_d = 1 + 0.5 sin(f0 t + p0), w_d = sum of three sines with amplitudes in
[0.1, 0.4] rad/s, frequencies in [0.2, 1.0] rad/s and phases drawn from
np.random.default_rng(seed); smooth, with an analytic dv_d/dt. `constant_path(v_d, w_d)`.
`script_path(script)`: the path a scenario's guidance.script names.
"""

import math
from collections.abc import Callable

import numpy as np

from cpsnav.config import ConstantScript, RandomScript

Speeds = Callable[[float], tuple[float, float, float]]  # t -> (v_d, w_d, dv_d/dt)


def constant_path(vd: float, wd: float) -> Speeds:
    return lambda t: (vd, wd, 0.0)


def random_path(seed: int) -> Speeds:
    """Smooth seeded (v_d, w_d): v_d = 1 + 0.5 sin(f0 t + p0), w_d = sum of three sines."""
    rng = np.random.default_rng(seed)
    f0, p0 = rng.uniform(0.2, 1.0), rng.uniform(0.0, 2.0 * math.pi)
    amps = rng.uniform(0.1, 0.4, 3)
    freqs = rng.uniform(0.2, 1.0, 3)
    phases = rng.uniform(0.0, 2.0 * math.pi, 3)
    terms = [(float(a), float(f), float(p)) for a, f, p in zip(amps, freqs, phases, strict=True)]

    def speeds(t: float) -> tuple[float, float, float]:
        vd = 1.0 + 0.5 * math.sin(f0 * t + p0)
        wd = sum(a * math.sin(f * t + p) for a, f, p in terms)
        return vd, wd, 0.5 * f0 * math.cos(f0 * t + p0)

    return speeds


def script_path(script: ConstantScript | RandomScript) -> Speeds:
    if isinstance(script, ConstantScript):
        return constant_path(script.v_d, script.w_d)
    return random_path(script.seed)
