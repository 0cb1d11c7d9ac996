"""Numerics that give the same bits on every CPU (ours), for what enters a run's content hash.

numpy's float64 trigonometry, powers and logarithms are SIMD code chosen per CPU: on a
machine with AVX-512, np.arctan2, np.tan, np.power and np.log1p differ from the C library's
in the last bit for about 0.5-7 % of arguments, and equal it without AVX-512 (measured with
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


def _zeroed(app: float, aqq: float, apq: float, apr: float, aqr: float
            ) -> tuple[float, float, float, float]:
    """The Jacobi rotation in the plane (p, q) that zeroes a_pq (Golub and Van Loan,
    Algorithm 8.5.1): the new a_pp, a_qq, a_pr, a_qr, r being the third index."""
    tau = (aqq - app) / (2.0 * apq)
    root = math.sqrt(1.0 + tau * tau)
    t = 1.0 / (tau + root) if tau >= 0.0 else -1.0 / (root - tau)
    c = 1.0 / math.sqrt(1.0 + t * t)
    s = t * c
    return (c * c * app - 2.0 * c * s * apq + s * s * aqq,
            s * s * app + 2.0 * c * s * apq + c * c * aqq,
            c * apr - s * aqr, s * apr + c * aqr)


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
            a00, a11, a02, a12 = _zeroed(a00, a11, a01, a02, a12)
            a01 = 0.0
        if a02 != 0.0:
            a00, a22, a01, a12 = _zeroed(a00, a22, a02, a01, a12)
            a02 = 0.0
        if a12 != 0.0:
            a11, a22, a01, a02 = _zeroed(a11, a22, a12, a01, a02)
            a12 = 0.0
        if abs(a01) + abs(a02) + abs(a12) <= 1e-17 * (abs(a00) + abs(a11) + abs(a22)):
            break
    return min(a00, a11, a22)
