"""The per-pixel pass of a depth frame, compiled: compose, noise, range test, output format.

State: none (numba keeps the compiled code on disk, `cache=True`: a process compiles once per
machine, later ones load it).
Inputs (camera.py, layout.py and the cast, raycast.py, prepare them): per row the capped
floor depth and 1 / r_z; per pixel the azimuth bin and 1 / |r_xy|; per bin the nearest s of
the column-covering obstacles (inf where none) and the rows [0, v_full) they can reach; the
obstacles drawn exactly, one row of `blocks` each (v0, v_face, v1, u0, u1, b0, b1, offset,
span_row: their image rectangle, the first row that meets only the near face, their bins,
where their s_in, s_out start in the cast's packed arrays and their first row of `spans`,
the two column ranges each of their rows is drawn in; -1: the whole rectangle) with their
top's height above the camera (`rise`); standard normals per pixel (none: no noise); the
range limits lo < z <= hi; `dead`: rows from it on are 0 whatever they show.
Output: the frame in float32 metres or in uint16 millimetres, written into `out`.
One row at a time in a buffer of one row: the frame is one pass over memory. Float32 IEEE
operations in a fixed order, no fastmath, one thread: a frame depends neither on the CPU's
vector width nor on a thread count.
"""

import numpy as np
from numba import njit

from cpsnav.sensing.noise import SIGMA_COEFFS_M

C0, C1, C2 = (np.float32(c) for c in SIGMA_COEFFS_M)
MM_PER_M = np.float32(1000.0)
UINT16_MAX = np.float32(65535.0)
INF = np.float32(np.inf)
ZERO = np.float32(0.0)


@njit(cache=True, nogil=True)
def render_metres(out, dead, floor, inv_hnorm, bins, column_s, v_full, blocks, rise, spans,
                  s_in, s_out, inv_rz, rows_up, normals, lo, hi):
    """The frame in float32 metres into `out` (height x width)."""
    width = out.shape[1]
    for v in range(dead):
        row = out[v]
        _row(row, v, floor, inv_hnorm, bins, column_s, v_full, blocks, rise, spans, s_in,
             s_out, inv_rz, rows_up)
        if normals.size > 0:
            noise = normals[v * width : (v + 1) * width]
            for u in range(width):
                z = _noisy(row[u], noise[u])
                row[u] = z if lo < z <= hi else ZERO  # outside the range: invalid
        else:
            for u in range(width):
                z = row[u]
                row[u] = z if lo < z <= hi else ZERO
    out[dead:, :] = 0.0


@njit(cache=True, nogil=True)
def render_millimetres(out, dead, floor, inv_hnorm, bins, column_s, v_full, blocks, rise,
                       spans, s_in, s_out, inv_rz, rows_up, normals, lo, hi):
    """The frame in uint16 millimetres into `out`: rint(z * 1000) (float32 product, ties to
    even, as camera.to_millimetres)."""
    width = out.shape[1]
    row = np.empty(width, np.float32)
    for v in range(dead):
        _row(row, v, floor, inv_hnorm, bins, column_s, v_full, blocks, rise, spans, s_in,
             s_out, inv_rz, rows_up)
        mm = out[v]
        if normals.size > 0:
            noise = normals[v * width : (v + 1) * width]
            for u in range(width):
                mm[u] = _millimetres(_noisy(row[u], noise[u]), lo, hi)
        else:
            for u in range(width):
                mm[u] = _millimetres(row[u], lo, hi)
    out[dead:, :] = 0


@njit(cache=True, inline="always")
def _noisy(z, normal):
    """z + sigma_z(z) * n (noise.add_axial_noise)."""
    return z + ((C2 * z + C1) * z + C0) * normal


@njit(cache=True, inline="always")
def _millimetres(z, lo, hi):
    return np.uint16(min(np.rint(z * MM_PER_M), UINT16_MAX) if lo < z <= hi else ZERO)


@njit(cache=True)
def _row(row, v, floor, inv_hnorm, bins, column_s, v_full, blocks, rise, spans, s_in, s_out,
         inv_rz, rows_up):
    """Row v of the frame in metres into `row`, before the noise and the range test. (Rows
    and spans are taken as slices, so that every index is known not to be negative: numba
    then leaves out its wraparound select and the loops vectorize.)"""
    row[:] = floor[v]
    bins_v, inv_hnorm_v = bins[v], inv_hnorm[v]
    if v < v_full:  # the column-covering obstacles: depth = s(bin) / |r_xy|
        for u in range(row.size):
            row[u] = min(row[u], column_s[bins_v[u]] * inv_hnorm_v[u])
    for k in range(blocks.shape[0]):
        v0, v_face, v1 = blocks[k, 0], blocks[k, 1], blocks[k, 2]
        if v < v0 or v >= v1:
            continue
        b0, b1, offset = blocks[k, 5], blocks[k, 6], blocks[k, 7]
        n_bins = b1 - b0
        z_top = np.float32(rise[k] * inv_rz[v])  # the ray at the top's height
        near, far = s_in[offset : offset + n_bins], s_out[offset : offset + n_bins]
        if blocks[k, 8] < 0:  # narrow: its whole rectangle
            columns = blocks[k, 3:5]
        else:  # its spans (layout.py)
            columns = spans[blocks[k, 8] + v - v0]
        for part in range(0, columns.size, 2):
            u0, u1 = columns[part], columns[part + 1]
            span, span_bins, span_inv_hnorm = row[u0:u1], bins_v[u0:u1], inv_hnorm_v[u0:u1]
            for i in range(u1 - u0):
                b = span_bins[i] - b0
                if b < 0 or b >= n_bins:
                    continue
                z = near[b] * span_inv_hnorm[i]  # the near face
                if v < v_face:  # a ray that may meet the roof or pass over the obstacle
                    if v < rows_up:  # upward: the near face if it reaches it below the top
                        if z > z_top:
                            z = INF
                    elif z_top > far[b] * span_inv_hnorm[i]:
                        z = INF  # it comes down beyond the far edge: passes over
                    elif z_top > z:
                        z = z_top  # it comes down onto the roof
                span[i] = min(span[i], z)
