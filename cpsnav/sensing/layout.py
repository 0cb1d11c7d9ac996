"""Where each obstacle of a frame is drawn (camera.py, "Geometry"), compiled: one call for all.

State: none (numba keeps the compiled code on disk, `cache=True`).
Inputs: the frame's Hits (raycast.py), the cosine of each bin's azimuth, and the mount's
bounds per row and per column (camera.py; each negated where that makes it rise in v), the
bins of each row from right to left.
Output: the per-bin s of the column-covering obstacles (`column_s`, inf where none, written
in place), the rows [0, v_full) they can reach, and the exact blocks as kernel.py takes them
(v0, v_face, v1, u0, u1, b0, b1, offset) with each top's height above the camera.

Each bound holds on its own; a block takes the tighter of two:
- forward distances: each row's rays lie in one plane through the camera that holds its
  lateral axis, so a row rises by one slope t_v = r_z / r_x per metre forward at every
  column. An obstacle's bins meet its footprint between the forward distances x_near and
  x_far (s_in cos(azimuth), s_out cos(azimuth) of the bins' centre rays); row v meets the
  floor, h below the camera, at x = h / -t_v and the height of its top (rise) at
  x = rise / t_v. A pixel takes its bin centre's s, so its own forward distance differs
  from the centre's by up to tan(azimuth) * step / 2 relative: `margin` covers that and
  float32 rounding, so that a row left out changes no pixel. Tight for faces across the
  view;
- horizontal distances s (s_near, s_far): per row the steepest ray and the farthest floor,
  per column of the block its outer ones. Tighter where an obstacle's columns hold few of
  its bins (towards the image's corners).
"""

import math

import numpy as np
from numba import njit

FLOOR_MARGIN = 1 - 1e-6  # float32 rounding: a pixel left out shows the floor either way
FACE_MARGIN = 1 + 1e-4  # far beyond float32 rounding


@njit(cache=True)
def layout(first, count, offset, height, s_near, s_far, s_in, s_out, cos_bins, mount_height,
           tan_el_max, margin, neg_slope, row_min_tan, row_max_floor_s, column_tan_el,
           column_floor_s, bin_rtl, column_s):
    """(v_full, blocks, rise) of the obstacles in `first`..`s_out`; fills `column_s`."""
    column_s[:] = math.inf
    blocks = np.empty((first.size, 8), np.int64)
    rise = np.empty(first.size)
    n_blocks, nearest_full, nearest_full_s = 0, math.inf, math.inf
    for k in range(first.size):
        if count[k] == 0:
            continue
        b0, b1, top = first[k], first[k] + count[k], height[k] - mount_height
        own_in = s_in[offset[k] : offset[k] + count[k]]
        x_near, x_far = _forward_range(own_in, s_out[offset[k] : offset[k] + count[k]],
                                       cos_bins[b0:b1])
        # Covers its columns if every pixel of its bins meets the near face below the top.
        worst = s_near[k] if tan_el_max <= 0 else s_far[k]  # the worst case of s_in
        if top >= tan_el_max * worst:  # (slices: indices known not negative, it vectorizes)
            columns = column_s[b0:b1]
            for j in range(count[k]):
                columns[j] = min(columns[j], own_in[j])
            nearest_full, nearest_full_s = min(nearest_full, x_near), min(nearest_full_s, s_near[k])
            continue
        v0, v_face, v1 = _forward_rows(top, x_near, x_far, margin, mount_height, neg_slope)
        block = _exact_block(top, s_near[k], s_far[k], b0, b1, v0, v_face, v1, row_min_tan,
                             row_max_floor_s, bin_rtl, column_tan_el, column_floor_s)
        if block[0] < block[2]:
            for i in range(7):
                blocks[n_blocks, i] = block[i]
            blocks[n_blocks, 7] = offset[k]
            rise[n_blocks] = top
            n_blocks += 1
    v_full = 0
    if nearest_full < math.inf:
        v_full = min(_rows_reaching(neg_slope, mount_height, nearest_full * (1 - margin)),
                     _last_row_reaching(row_max_floor_s, nearest_full_s))
    return v_full, blocks[:n_blocks], rise[:n_blocks]


@njit(cache=True)
def _forward_range(own_in, own_out, cos_bins):
    """The smallest forward distance at which the bins' centre rays enter, the largest at
    which they leave (bins they miss: s_in = inf, s_out = -inf)."""
    x_near, x_far = math.inf, -math.inf
    for j in range(own_in.size):
        x_near = min(x_near, own_in[j] * cos_bins[j])
        x_far = max(x_far, own_out[j] * cos_bins[j])
    return x_near, x_far


@njit(cache=True)
def _rows_reaching(neg_slope, mount_height, x):
    """Rows [0, result) that meet the floor beyond forward distance x (or never)."""
    if x <= 0:
        return neg_slope.size
    return np.searchsorted(neg_slope, mount_height / x, side="left")


@njit(cache=True)
def _forward_rows(rise, x_near, x_far, margin, mount_height, neg_slope):
    """(v0, v_face, v1) from the forward distances: rows [v0, v1) can show the obstacle, from
    v_face on every ray meets the near face below its top."""
    x_near, x_far = x_near * (1 - margin), x_far * (1 + margin)  # any pixel's, at most
    # From the first row that can meet the top (below the camera: at the far end; above it:
    # the upward rays, at the near end) ...
    if rise < 0:
        v0 = np.searchsorted(neg_slope, -rise / x_far, side="left")
    elif x_near > 0:
        v0 = np.searchsorted(neg_slope, -rise / x_near, side="left")
    else:  # camera inside
        v0 = 0
    # ... to the last whose floor lies beyond the obstacle's nearest point.
    v1 = _rows_reaching(neg_slope, mount_height, x_near)
    # Face only: top above the camera, every downward row; below it, the rows below the top
    # edge at the nearest point (by the margin again).
    if rise >= 0:
        v_face = np.searchsorted(neg_slope, 0.0, side="left")
    elif x_near > 0:
        v_face = np.searchsorted(neg_slope, -rise * (1 + margin) / x_near, side="left")
    else:  # camera inside: no such rows
        v_face = v1
    return v0, v_face, v1


@njit(cache=True)
def _exact_block(rise, s_near, s_far, b0, b1, v0, v_face, v1, row_min_tan, row_max_floor_s,
                 bin_rtl, column_tan_el, column_floor_s):
    """(v0, v_face, v1, u0, u1, b0, b1): the image rectangle an obstacle drawn exactly can
    occupy and its first face-only row (v0 >= v1: nowhere), the rows from the forward
    distances (v0, v_face, v1) narrowed by the same bounds in horizontal distances, which
    are tighter where the obstacle's columns hold few of its bins."""
    nowhere = (0, 0, 0, 0, 0, b0, b1)
    # Rows: from the steepest ray that can still pass above the base and meet the top ...
    tan_hi = rise / s_far if rise < 0 else rise / max(s_near, 1e-9)
    v0 = max(v0, np.searchsorted(row_min_tan, -tan_hi, side="left"))
    # ... to the last row whose floor reaches beyond the obstacle's nearest point ...
    v1 = min(v1, _last_row_reaching(row_max_floor_s, s_near))
    if v0 >= v1:
        return nowhere
    u0, u1 = _columns(bin_rtl, b0, b1, v0, v1)
    if u0 >= u1:
        return nowhere
    # ... in the obstacle's columns, whose farthest floor is at the outer one.
    reach = -s_near * FLOOR_MARGIN
    v1 = min(v1, max(np.searchsorted(column_floor_s[u0], reach),
                     np.searchsorted(column_floor_s[u1 - 1], reach)))
    if v0 >= v1:
        return nowhere
    u0, u1 = _columns(bin_rtl, b0, b1, v0, v1)
    # Face only (tan(elevation) <= rise / s_near; steepest where |r_xy| is smallest).
    if rise >= 0:
        steep = 0.0  # any downward ray meets the face below its top
    elif s_near > 0:
        steep = rise / s_near * FACE_MARGIN
    else:  # camera inside: no such rows
        steep = -math.inf
    v_face = min(v_face, max(np.searchsorted(column_tan_el[u0], -steep),
                             np.searchsorted(column_tan_el[u1 - 1], -steep)))
    return v0, min(max(v_face, v0), v1), v1, u0, u1, b0, b1


@njit(cache=True)
def _last_row_reaching(row_max_floor_s, s):
    """Rows [0, result) have a pixel whose floor lies beyond horizontal distance s."""
    return np.searchsorted(row_max_floor_s, -s, side="right")


@njit(cache=True)
def _columns(bin_rtl, b0, b1, v0, v1):
    """Columns [u0, u1) holding every pixel of rows [v0, v1) whose bin is in [b0, b1): bins
    rise right to left along each row, and lines of equal azimuth are straight in the image
    (vertical world lines), so a bin range's columns are widest at the end rows."""
    width = bin_rtl.shape[1]
    j0_a, j1_a = np.searchsorted(bin_rtl[v0], b0), np.searchsorted(bin_rtl[v0], b1)
    j0_b, j1_b = np.searchsorted(bin_rtl[v1 - 1], b0), np.searchsorted(bin_rtl[v1 - 1], b1)
    return max(width - max(j1_a, j1_b) - 1, 0), min(width - min(j0_a, j0_b) + 1, width)
