"""The 2D ray cast of a frame (raycast.py), compiled: every obstacle in one call.

State: none (numba keeps the compiled code on disk, `cache=True`).
Inputs: the footprints (polygons: corners, outward edge normals n_i and offsets c_i of the
half-planes n_i . p <= c_i; circles: centres, radii), the pose, the azimuth grid (start,
step, unit vectors of the bin centres). Output: the Hits arrays, written in place (per
obstacle first bin, bin count, offset into the packed s_in / s_out, s_near, s_far).
Robot frame: p_robot = (p - t) @ rot, rot = [[cos, -sin], [sin, cos]] (robot -> world).
Every dot product of two 2-vectors is a0 * b0 + a1 * b1: two products and a sum, each
rounded (float64 IEEE, no fastmath, so no fused multiply-add): the cast depends neither on
a BLAS nor on the CPU. Trigonometry from the C library (math.atan2, math.asin), as Python's.
Division as IEEE (and numpy) define it (error_model="numpy": 1 / 0 is inf, no Python
ZeroDivisionError check, which would keep the loops over bins from vectorizing).
"""

import math

import numpy as np
from numba import njit

TAU = 2 * math.pi
INSIDE_OFFSET = -1e-12  # a front edge through the camera: its offset, kept negative


@njit(cache=True, error_model="numpy")
def cast(vertices, normals, offsets, centres, radii, x, y, theta, start, step, directions,
         first, count, offset, s_near, s_far, s_in, s_out):
    """The hits of polygons 0..P-1, then circles P..P+C-1, into the arrays after `directions`."""
    c, s = math.cos(theta), math.sin(theta)
    used = 0  # packed bins so far
    for k in range(vertices.shape[0]):
        offset[k] = used
        _polygon(vertices[k], normals[k], offsets[k], x, y, c, s, start, step, directions,
                 k, first, count, s_near, s_far, s_in[used:], s_out[used:])
        used += count[k]
    for i in range(centres.shape[0]):
        k = vertices.shape[0] + i
        offset[k] = used
        _circle(centres[i, 0] - x, centres[i, 1] - y, radii[i], c, s, start, step, directions,
                k, first, count, s_near, s_far, s_in[used:], s_out[used:])
        used += count[k]


@njit(cache=True, error_model="numpy")
def _polygon(vertices, normals, offsets, x, y, c, s, start, step, directions, k, first, count,
             s_near, s_far, s_in, s_out):
    """Polygon k. Ray r d meets edge line i at r = 1 / q_i, q_i = (n_i . d) / c_i: it enters
    through the front edges (those whose half-plane excludes the camera; q > 0 needed for
    all) and leaves through the back edges (q > 0)."""
    count[k] = 0
    angles = np.empty(4)
    scaled = np.empty((4, 2))  # n_i / c_i in the robot frame, the front edges first
    farthest = 0.0
    n_front = 0
    for i in range(4):
        dx, dy = vertices[i, 0] - x, vertices[i, 1] - y
        cx, cy = dx * c + dy * s, dy * c - dx * s
        angles[i] = math.atan2(cy, cx)
        farthest = max(farthest, math.hypot(cx, cy))
        if offsets[i] - (normals[i, 0] * x + normals[i, 1] * y) <= 0:
            n_front += 1
    if n_front == 4:  # (a bounded polygon has an edge facing away)
        return
    front_row, back_row = 0, n_front
    for i in range(4):
        n0, n1 = normals[i, 0], normals[i, 1]
        off = offsets[i] - (n0 * x + n1 * y)
        if off <= 0:
            row, off = front_row, min(off, INSIDE_OFFSET)
            front_row += 1
        else:
            row = back_row
            back_row += 1
        scaled[row, 0] = (n0 * c + n1 * s) / off
        scaled[row, 1] = (n1 * c - n0 * s) / off
    lo, hi = angles.min(), angles.max()
    if n_front and hi - lo < math.pi:  # seen from outside, not across +-pi
        b0, b1 = _inner_range(lo, hi, start, step, directions.shape[1])
        if b0 < b1:  # every centre ray here hits
            entry = np.empty(b1 - b0)
            _polygon_spans(scaled, n_front, directions[0, b0:b1], directions[1, b0:b1], entry,
                           s_out)
            _seen(k, b0, b1 - b0, _pack(entry, s_in), farthest, first, count, s_near, s_far)
        return
    if n_front:  # across +-pi, behind the robot: skipped if out of view
        for i in range(4):
            if angles[i] < 0:
                angles[i] += TAU
        back_lo, back_hi = angles.min(), angles.max()
        if back_hi - back_lo < math.pi and not _sees(back_lo, back_hi, start, step,
                                                     directions.shape[1]):
            return
    # Every bin, misses tested (camera inside: it enters at s = 0).
    near, far, hit_any = math.inf, -math.inf, False
    for j in range(directions.shape[1]):
        q_in, q_out = _q_range(scaled, n_front, directions[0, j], directions[1, j])
        hit = (q_in > 0 and q_out <= q_in) if n_front else q_out > 0
        if hit:
            s_in[j], s_out[j] = 1.0 / q_in, 1.0 / q_out
            near, far, hit_any = min(near, 1.0 / q_in), max(far, 1.0 / q_out), True
        else:
            s_in[j], s_out[j] = math.inf, -math.inf
    if hit_any:
        _seen(k, 0, directions.shape[1], near, far, first, count, s_near, s_far)


@njit(cache=True, error_model="numpy")
def _polygon_spans(scaled, n_front, cos_j, sin_j, entry, s_out):
    """s_in (float64, into `entry`) and s_out of bins that all hit, their unit vectors
    (cos_j, sin_j), 1 to 3 front edges: the coefficients as scalars and no reduction across
    bins, so that the loop vectorizes."""
    x0, y0, x1, y1 = scaled[0, 0], scaled[0, 1], scaled[1, 0], scaled[1, 1]
    x2, y2, x3, y3 = scaled[2, 0], scaled[2, 1], scaled[3, 0], scaled[3, 1]
    front1, front2 = n_front > 1, n_front > 2  # row 0 is a front edge, row 3 a back edge
    for j in range(cos_j.size):
        d0, d1 = cos_j[j], sin_j[j]
        q0, q1, q2, q3 = x0 * d0 + y0 * d1, x1 * d0 + y1 * d1, x2 * d0 + y2 * d1, x3 * d0 + y3 * d1
        q_in = min(q0, q1 if front1 else math.inf, q2 if front2 else math.inf)
        q_out = max(-math.inf if front1 else q1, -math.inf if front2 else q2, q3)
        entry[j], s_out[j] = 1.0 / q_in, 1.0 / q_out


@njit(cache=True, error_model="numpy")
def _pack(entry, s_in):
    """s_in in float32 from `entry`; returns its smallest (float64) value. (Four running
    minima, not one: a minimum does not depend on the order it is taken in, and four run at
    once.)"""
    n0 = n1 = n2 = n3 = math.inf
    full = entry.size - entry.size % 4
    for j in range(0, full, 4):
        s_in[j], s_in[j + 1], s_in[j + 2], s_in[j + 3] = entry[j], entry[j + 1], entry[j + 2], \
            entry[j + 3]
        n0, n1 = min(n0, entry[j]), min(n1, entry[j + 1])
        n2, n3 = min(n2, entry[j + 2]), min(n3, entry[j + 3])
    for j in range(full, entry.size):
        s_in[j] = entry[j]
        n0 = min(n0, entry[j])
    return min(min(n0, n1), min(n2, n3))


@njit(cache=True, error_model="numpy")
def _q_range(scaled, n_front, d0, d1):
    """The smallest q of the front edges (inf if none) and the largest of the back edges,
    for the unit vector (d0, d1)."""
    q_in, q_out = math.inf, -math.inf
    for row in range(4):
        q = scaled[row, 0] * d0 + scaled[row, 1] * d1
        if row < n_front:
            q_in = min(q_in, q)
        else:
            q_out = max(q_out, q)
    return q_in, q_out


@njit(cache=True, error_model="numpy")
def _circle(dx, dy, radius, c, s, start, step, directions, k, first, count, s_near, s_far,
            s_in, s_out):
    """Circle k, its centre at (dx, dy) from the camera (world axes). Along a unit ray d the
    circle spans p -+ sqrt(p^2 - (dist^2 - r^2)), p = centre . d."""
    count[k] = 0
    cx, cy = dx * c + dy * s, dy * c - dx * s
    dist = math.hypot(cx, cy)
    outside = dist > radius
    mid = math.atan2(cy, cx)
    half = math.asin(radius / dist if outside else 1.0)
    lo, hi = mid - half, mid + half
    beyond = dist * dist - radius * radius
    if outside and -math.pi < lo and hi < math.pi:
        b0, b1 = _inner_range(lo, hi, start, step, directions.shape[1])
        if b0 < b1:  # every centre ray here hits
            entry = np.empty(b1 - b0)
            cos_j, sin_j = directions[0, b0:b1], directions[1, b0:b1]
            for j in range(b1 - b0):
                p = cx * cos_j[j] + cy * sin_j[j]
                root = math.sqrt(abs(p * p - beyond))
                entry[j], s_out[j] = p - root, p + root
            _seen(k, b0, b1 - b0, _pack(entry, s_in), dist + radius, first, count, s_near,
                  s_far)
        return
    if outside and not _sees(lo, hi, start, step, directions.shape[1]):  # across +-pi
        return
    near, far, hit_any = math.inf, -math.inf, False
    for j in range(directions.shape[1]):
        p = cx * directions[0, j] + cy * directions[1, j]
        q = p * p - beyond
        root = math.sqrt(abs(q))
        if q >= 0 and p + root > 0:
            s_in[j], s_out[j] = max(p - root, 0.0), p + root
            near, far, hit_any = min(near, max(p - root, 0.0)), max(far, p + root), True
        else:
            s_in[j], s_out[j] = math.inf, -math.inf
    if hit_any:
        _seen(k, 0, directions.shape[1], near, far, first, count, s_near, s_far)


@njit(cache=True, error_model="numpy")
def _seen(k, b0, n, near, far, first, count, s_near, s_far):
    first[k], count[k], s_near[k], s_far[k] = b0, n, near, far


@njit(cache=True, error_model="numpy")
def _inner_range(lo, hi, start, step, bins):
    """The half-open bin range whose centres lie in [lo, hi] (finite bounds)."""
    b0 = math.ceil((lo - start) / step)
    b1 = math.floor((hi - start) / step) + 1
    return min(max(b0, 0), bins), min(max(b1, 0), bins)


@njit(cache=True, error_model="numpy")
def _bin_range(lo, hi, start, step, bins):
    """The half-open bin range whose centres may lie in [lo, hi] (one bin of slack each
    side); an interval crossing +-pi (marked by an infinite bound) takes every bin."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return 0, bins
    b0 = math.floor((lo - start) / step)
    b1 = math.ceil((hi - start) / step) + 1
    return min(max(b0, 0), bins), min(max(b1, 0), bins)


@njit(cache=True, error_model="numpy")
def _sees(lo, hi, start, step, bins):
    """Whether a bin centre may lie in [lo, hi] (shorter than pi, bounds possibly beyond
    +-pi) or in a full turn of it, one bin of slack each side."""
    for turn in (-TAU, 0.0, TAU):
        b0, b1 = _bin_range(lo + turn, hi + turn, start, step, bins)
        if b0 < b1:
            return True
    return False
