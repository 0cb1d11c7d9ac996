"""Numerics that give the same bits on every CPU (ours), for what enters a run's content hash.

numpy's float64 trigonometry, powers and logarithms are SIMD code chosen per CPU: on a
machine with AVX-512, np.arctan2, np.tan, np.power and np.log1p differ from the C library's
in the last bit for about 1-7 % of arguments, and equal it without AVX-512 (measured with
NPY_DISABLE_CPU_FEATURES). LAPACK's eigvalsh and numpy's matmul go through the BLAS
kernels OpenBLAS picks per CPU (OPENBLAS_CORETYPE), whose fused multiply-adds and orders of
summation differ. So a run's inputs are computed here with the C library's functions
(Python's math module, as the compiled kernels use them) and with plain float64 operations
in a fixed order, each rounded as IEEE 754 prescribes on every CPU.
"""

import math
from collections.abc import Callable

import numpy as np


def libm(function: Callable[..., float], *arrays) -> np.ndarray:
    """`function` (one of the math module's) elementwise over the broadcast `arrays`, as
    float64: the C library's result for every element, whatever SIMD the CPU has."""
    return np.frompyfunc(function, len(arrays), 1)(*arrays).astype(np.float64)


def _rotation(app: float, aqq: float, apq: float) -> tuple[float, float]:
    """(c, s) of the Jacobi rotation that zeroes apq (Golub and Van Loan, Algorithm 8.5.1)."""
    tau = (aqq - app) / (2.0 * apq)
    root = math.sqrt(1.0 + tau * tau)
    t = 1.0 / (tau + root) if tau >= 0.0 else -1.0 / (root - tau)
    c = 1.0 / math.sqrt(1.0 + t * t)
    return c, t * c


def smallest_eigenvalue_3x3(a00: float, a01: float, a02: float, a11: float, a12: float,
                            a22: float) -> float:
    """The smallest eigenvalue of the symmetric matrix [[a00, a01, a02], [a01, a11, a12],
    [a02, a12, a22]] by cyclic Jacobi rotations, within about 2e-15 of its largest
    eigenvalue's magnitude (LAPACK's eigvalsh: the same bound, checked against it in
    tests/test_numerics.py, repeated eigenvalues included); nan if an entry is not finite."""
    if not all(map(math.isfinite, (a00, a01, a02, a11, a12, a22))):
        return math.nan
    for _ in range(16):  # 3 x 3: converged after 3-5 sweeps
        if a01 != 0.0:
            c, s = _rotation(a00, a11, a01)
            a00, a11 = (c * c * a00 - 2.0 * c * s * a01 + s * s * a11,
                        s * s * a00 + 2.0 * c * s * a01 + c * c * a11)
            a02, a12 = c * a02 - s * a12, s * a02 + c * a12
            a01 = 0.0
        if a02 != 0.0:
            c, s = _rotation(a00, a22, a02)
            a00, a22 = (c * c * a00 - 2.0 * c * s * a02 + s * s * a22,
                        s * s * a00 + 2.0 * c * s * a02 + c * c * a22)
            a01, a12 = c * a01 - s * a12, s * a01 + c * a12
            a02 = 0.0
        if a12 != 0.0:
            c, s = _rotation(a11, a22, a12)
            a11, a22 = (c * c * a11 - 2.0 * c * s * a12 + s * s * a22,
                        s * s * a11 + 2.0 * c * s * a12 + c * c * a22)
            a01, a02 = c * a01 - s * a02, s * a01 + c * a02
            a12 = 0.0
        if abs(a01) + abs(a02) + abs(a12) <= 1e-17 * (abs(a00) + abs(a11) + abs(a22)):
            break
    return min(a00, a11, a22)
