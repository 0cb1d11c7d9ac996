"""Axial depth noise of the Kinect v2 (Fankhauser et al., ICAR 2015).

State: none (NoiseBank: its bank and Generator). Inputs: a depth map z (metres, camera z) and
standard normals n per pixel. Output: the map with z + sigma_z(z) * n (the camera adds it in
its compiled pass, kernel.py; `add_axial_noise` is the same in numpy, in place).
Parameters: sigma_z [mm] = 1.5 - 0.5 z + 0.3 z^2 (z in m; the angle term is left out).

Drawing the normals (217k per frame; Generator.standard_normal takes about 2 ms, the whole
frame budget) comes in two kinds, both seeded only from the Generator handed in:
- `standard_normals(rng, n)`: fresh per frame, by inverse-CDF lookup: 16-bit uniform integers
  index the 65536 equiprobable normal quantiles (rescaled to unit variance): a normal
  discretised to 65536 levels, truncated at about +-4.3 sigma, independent across pixels and
  frames (about 0.6 ms);
- `NoiseBank(rng)`: a bank of float32 standard normals drawn once from `rng`; each frame takes
  a window at a random offset drawn from the same `rng` (free). Pixels within a frame are
  independent; frames are shifted windows of one sequence, so they are not independent of
  each other (a known simplification, cheap enough for every frame).
Both state the largest |normal| they can give (`NoiseBank.bound`, `standard_normals_bound()`):
the camera skips the bottom rows that no noise within it can bring into range (they are 0).
"""

import functools
from statistics import NormalDist

import numpy as np

SIGMA_COEFFS_M = (1.5e-3, -0.5e-3, 0.3e-3)  # sigma_z = c0 + c1 z + c2 z^2, metres
KINECT_PIXELS = 512 * 424


def axial_sigma(z: np.ndarray | float) -> np.ndarray | float:
    """Standard deviation of the axial noise (metres) at depth z (metres)."""
    c0, c1, c2 = SIGMA_COEFFS_M
    return c0 + (c1 + c2 * z) * z


@functools.cache
def normal_table() -> np.ndarray:
    """The 65536 equiprobable standard-normal quantiles (float32, unit variance, sorted)."""
    dist = NormalDist()
    half = np.array([dist.inv_cdf((k + 0.5) / 65536) for k in range(32768)])
    table = np.concatenate([half, -half[::-1]])
    table /= np.sqrt(np.mean(table * table))
    return table.astype(np.float32)


@functools.cache
def standard_normals_bound() -> float:
    """The largest |normal| `standard_normals` can give (the table's last quantile)."""
    return float(np.abs(normal_table()).max())


def standard_normals(rng: np.random.Generator, n: int) -> np.ndarray:
    """`n` fresh draws of the discretised standard normal (float32), all from `rng`."""
    return np.take(normal_table(), rng.integers(0, 65536, size=n, dtype=np.uint16))


class NoiseBank:
    """Pre-drawn standard normals; `normals(n)` is a window at an offset drawn from `rng`."""

    def __init__(self, rng: np.random.Generator, frames: int = 4, frame_size: int = KINECT_PIXELS):
        self._rng = rng
        self._bank = rng.standard_normal(frames * frame_size, dtype=np.float32)
        self.bound = float(np.abs(self._bank).max())  # no window holds a larger |normal|

    def normals(self, n: int) -> np.ndarray:
        """`n` standard normals (a read-only view into the bank)."""
        if n > self._bank.size:
            raise ValueError(f"the bank holds {self._bank.size} normals, {n} asked for")
        start = int(self._rng.integers(0, self._bank.size - n + 1))
        view = self._bank[start : start + n]
        view.flags.writeable = False
        return view


def add_axial_noise(depth: np.ndarray, normals: np.ndarray) -> None:
    """depth += sigma_z(depth) * normals in place (float32 arrays of one shape), in float32
    operations in the order the camera's kernel (kernel.py) takes them: its reference."""
    c0, c1, c2 = (np.float32(c) for c in SIGMA_COEFFS_M)
    depth += ((c2 * depth + c1) * depth + c0) * normals
