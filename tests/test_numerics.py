"""A run gives the same bits whatever SIMD and BLAS kernels the CPU gets (cpsnav.numerics):
checked by running one scenario under the kernels of other CPUs on this one."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from cpsnav.numerics import libm, smallest_eigenvalue_3x3


def _symmetric(rng: np.random.Generator, repeated: bool) -> np.ndarray:
    m = rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-3, 3)
    m = m + m.T
    if repeated:  # the two smallest eigenvalues equal to 1e-9
        w, v = np.linalg.eigh(m)
        w[1] = w[0] * (1.0 + 1e-9 * rng.normal())
        m = (v * w) @ v.T
        m = (m + m.T) / 2.0
    return m


@pytest.mark.parametrize("repeated", [False, True])
def test_the_smallest_eigenvalue_is_lapacks_within_its_error_bound(repeated):
    rng = np.random.default_rng(7)
    for _ in range(5000):
        m = _symmetric(rng, repeated)
        reference = np.linalg.eigvalsh(m)
        got = smallest_eigenvalue_3x3(*m[0], m[1, 1], m[1, 2], m[2, 2])
        assert abs(got - reference[0]) <= 4e-15 * np.abs(reference).max(), (m, got, reference)


def test_the_smallest_eigenvalue_of_special_matrices():
    assert smallest_eigenvalue_3x3(3.0, 0.0, 0.0, -2.0, 0.0, 5.0) == -2.0  # diagonal
    assert smallest_eigenvalue_3x3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0) == 0.0
    assert smallest_eigenvalue_3x3(2.0, 1.0, 0.0, 2.0, 0.0, 7.0) == pytest.approx(1.0, abs=1e-15)
    assert math.isnan(smallest_eigenvalue_3x3(1.0, math.inf, 0.0, 1.0, 0.0, 1.0))
    assert math.isnan(smallest_eigenvalue_3x3(1.0, 0.0, 0.0, math.nan, 0.0, 1.0))


def test_libm_is_the_math_modules_function_elementwise():
    x = np.random.default_rng(3).uniform(-3, 3, size=(7, 5))
    y = np.linspace(0.5, 2.0, 5)
    got = libm(math.atan2, x, y)
    assert got.dtype == np.float64 and got.shape == (7, 5)
    assert got.tolist() == [[math.atan2(a, b) for a, b in zip(row, y, strict=True)] for row in x]
    assert libm(math.tan, x).tolist() == [[math.tan(a) for a in row] for row in x]


# Every path numerics covers: the camera (its set-up), boxes at a yaw and a wall (their
# footprints), the fuzzy speed, the monitor's eigenvalue, a Pareto delay and a timed loss model
_RUN = """
import sys
import cpsnav
config = cpsnav.load_scenario(sys.argv[1], run={"duration_s": 4.0})
data = config.model_dump(by_alias=True)
data["world"]["obstacles"] += [
    {"kind": "box", "center": [1.6, -0.6], "size": [0.3, 0.4], "height": 0.5, "yaw_deg": 33.0},
    {"kind": "wall", "start": [2.2, 1.0], "end": [3.1, 0.7], "thickness": 0.1, "height": 0.3}]
for edge in data["graph"]["edges"]:
    if edge["to"] == "guidance.frame":
        edge["channel"] = {"loss": [], "delay": {"kind": "pareto", "shape": 2.5, "scale": 0.002}}
    if edge["to"] == "plant.cmd":
        edge["channel"] = {"loss": [{"kind": "timed_gilbert_elliott", "mean_good_s": 0.8,
                                     "mean_bad_s": 0.2}]}
summary = cpsnav.run(type(config).model_validate(data), sys.argv[2], transport="inproc")
assert summary.completed, summary.error
print(summary.content_hash)
"""
FIG20 = os.path.join(os.path.dirname(__file__), "..", "configs", "paper",
                     "fig20_burst_loss.yaml")
_NO_SIMD = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"  # numpy: its SSE baseline only
_CV_NO_SIMD = "SSE4.1,SSE4.2,POPCNT,AVX,FP16,AVX2,AVX_VNNI,AVX512F,AVX512-SKX,AVX512-CLX"


def _content_hash(tmp_path, name: str, env: dict[str, str]) -> str:
    done = subprocess.run([sys.executable, "-c", _RUN, FIG20, str(tmp_path / name)],
                          env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.strip()


def test_a_run_is_the_same_under_other_cpus_kernels(tmp_path):
    """numpy and OpenCV without any SIMD above SSE3, OpenBLAS's kernels of an old and of a
    recent CPU without AVX-512, numba compiling for a generic x86-64 (no AVX, no FMA): one
    hash."""
    hashes = {
        "this CPU": _content_hash(tmp_path, "here", {}),
        "no SIMD, Prescott BLAS": _content_hash(tmp_path, "old", {
            "NPY_DISABLE_CPU_FEATURES": _NO_SIMD, "OPENCV_CPU_DISABLE": _CV_NO_SIMD,
            "OPENBLAS_CORETYPE": "Prescott"}),
        "Haswell BLAS": _content_hash(tmp_path, "haswell", {"OPENBLAS_CORETYPE": "Haswell"}),
        "generic numba": _content_hash(tmp_path, "generic", {
            "NUMBA_CPU_NAME": "generic", "NUMBA_CACHE_DIR": str(tmp_path / "numba")}),
    }
    assert len(set(hashes.values())) == 1, json.dumps(hashes, indent=1)
