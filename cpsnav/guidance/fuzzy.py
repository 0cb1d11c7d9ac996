"""Fuzzy linear-velocity guidance (4), Section III C, with the shapes of NOTES.md.

State: none. Input: a depth (metres, as the Kinect reports it: z along the optical axis, not
the range): by guidance.speed_input, a low percentile of the ROI's obstacle depths (ours, the
default) or the paper's depth at the image centre; open space is passed as INPUT_MAX. Output:
v_d (m/s).
Parameters (fixed by the paper's Tables I-II and its 0.212 m/s example):
- inputs: Near (0, 0.75, 1.5) with a shoulder below 0.75, Closer (0.75, 1.5, 2.25),
  Far (1.5, 2.25, 3.0) with a shoulder above 2.25, so every depth fires a rule;
- outputs: Slow shoulder (0, 0, 0.15), Medium (0.075, 0.15, 0.225), Fast shoulder
  (0.15, 0.3, 0.3);
- rules Near -> Slow, Closer -> Medium, Far -> Fast; Mamdani min implication, max
  aggregation, centroid (4) over 101 evenly spaced samples of [0, 0.3] (0.21217 at 2 m).
"""

import math

import numpy as np

INPUT_MAX = 3.0  # m, top of the input range; used for open space
OUTPUT_SAMPLES = np.linspace(0.0, 0.3, 101)  # m/s


def _ramp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """0 below lo, 1 above hi, linear between."""
    return np.clip((x - lo) / (hi - lo), 0.0, 1.0)


def _triangle(x: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    return np.minimum(_ramp(x, a, b), 1.0 - _ramp(x, b, c))


def input_memberships(depth_m: np.ndarray | float) -> dict[str, np.ndarray]:
    """Membership of depth in Near, Closer, Far (Table I, Fig. 8a)."""
    z = np.asarray(depth_m, dtype=float)
    return {
        "near": 1.0 - _ramp(z, 0.75, 1.5),
        "closer": _triangle(z, 0.75, 1.5, 2.25),
        "far": _ramp(z, 1.5, 2.25),
    }


def output_memberships(speed: np.ndarray) -> dict[str, np.ndarray]:
    """Membership of a speed in Slow, Medium, Fast (Table II, Fig. 8b)."""
    v = np.asarray(speed, dtype=float)
    return {
        "slow": 1.0 - _ramp(v, 0.0, 0.15),
        "medium": _triangle(v, 0.075, 0.15, 0.225),
        "fast": _ramp(v, 0.15, 0.3),
    }


_OUT = output_memberships(OUTPUT_SAMPLES)
_RULES = (("near", "slow"), ("closer", "medium"), ("far", "fast"))


def fuzzy_speed_array(depth_m: np.ndarray) -> np.ndarray:
    """Vectorised `fuzzy_speed` over an array of depths (for plots)."""
    z = np.asarray(depth_m, dtype=float)
    if np.any(np.isnan(z)) or np.any(z < 0):
        raise ValueError(f"depth must be a non-negative number of metres (value: {z!r})")
    mu_in = input_memberships(z[..., None])
    aggregated = np.zeros(z.shape + OUTPUT_SAMPLES.shape)
    for rule_in, rule_out in _RULES:
        np.maximum(aggregated, np.minimum(mu_in[rule_in], _OUT[rule_out]), out=aggregated)
    # (4) centroid, sampled; every depth fires at least one rule, so the sum is positive.
    # Both sums correctly rounded (math.fsum, ours): the same bits on every CPU, which a
    # BLAS dot product or numpy's SIMD reduction does not promise (cpsnav.numerics)
    rows = aggregated.reshape(-1, OUTPUT_SAMPLES.size)
    products = (rows * OUTPUT_SAMPLES).tolist()  # Python floats: fsum takes them fastest
    centroids = [math.fsum(p) / math.fsum(r) for p, r in zip(products, rows.tolist(),
                                                              strict=True)]
    return np.array(centroids).reshape(z.shape)


def fuzzy_speed(depth_m: float) -> float:
    """Desired linear velocity v_d (m/s) for the input depth (metres), (4)."""
    return float(fuzzy_speed_array(np.array([depth_m], dtype=float))[0])
