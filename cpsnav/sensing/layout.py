"""Where each obstacle of a frame is drawn (camera.py, "Geometry"), compiled: one call for all.

State: none (numba keeps the compiled code on disk, `cache=True`).
Inputs: the frame's Hits (raycast.py) and the mount's per-row and per-column bounds
(camera.py, all rising along their axis): the steepest ray's -tan(elevation) and the
farthest floor's -s per row, the same per column, and the bins of each row from right to
left. Output: the per-bin s of the column-covering obstacles (`column_s`, inf where none,
written in place), the rows [0, v_full) they can reach, and the exact blocks as kernel.py
takes them (v0, v_face, v1, u0, u1, b0, b1, offset) with each top's height above the camera.
"""

import math

import numpy as np
from numba import njit

FLOOR_MARGIN = 1 - 1e-6  # float32 rounding: a pixel left out shows the floor either way
FACE_MARGIN = 1 + 1e-4  # far beyond float32 rounding


@njit(cache=True)
def layout(first, count, offset, height, s_near, s_far, s_in, mount_height, tan_el_max,
           row_min_tan, row_max_floor_s, bin_rtl, column_tan_el, column_floor_s, column_s):
    """(v_full, blocks, rise) of the obstacles in `first`..`s_in`; fills `column_s`."""
    column_s[:] = math.inf
    blocks = np.empty((first.size, 8), np.int64)
    rise = np.empty(first.size)
    n_blocks, nearest_full = 0, math.inf
    for k in range(first.size):
        if count[k] == 0:
            continue
        b0, b1, top = first[k], first[k] + count[k], height[k] - mount_height
        # Covers its columns if every pixel of its bins meets the near face below the top.
        worst = s_near[k] if tan_el_max <= 0 else s_far[k]  # the worst case of s_in
        if top >= tan_el_max * worst:  # (slices: indices known not negative, it vectorizes)
            columns, own = column_s[b0:b1], s_in[offset[k] : offset[k] + count[k]]
            for j in range(count[k]):
                columns[j] = min(columns[j], own[j])
            nearest_full = min(nearest_full, s_near[k])
            continue
        block = _exact_block(top, s_near[k], s_far[k], b0, b1, row_min_tan, row_max_floor_s,
                             bin_rtl, column_tan_el, column_floor_s)
        if block[0] < block[2]:
            for i in range(7):
                blocks[n_blocks, i] = block[i]
            blocks[n_blocks, 7] = offset[k]
            rise[n_blocks] = top
            n_blocks += 1
    v_full = _last_row_reaching(row_max_floor_s, nearest_full) if nearest_full < math.inf else 0
    return v_full, blocks[:n_blocks], rise[:n_blocks]


@njit(cache=True)
def _last_row_reaching(row_max_floor_s, s):
    """Rows [0, result) have a pixel whose floor lies beyond horizontal distance s."""
    return np.searchsorted(row_max_floor_s, -s, side="right")


@njit(cache=True)
def _exact_block(rise, s_near, s_far, b0, b1, row_min_tan, row_max_floor_s, bin_rtl,
                 column_tan_el, column_floor_s):
    """(v0, v_face, v1, u0, u1, b0, b1): the image rectangle an obstacle drawn exactly can
    occupy and its first face-only row (v0 >= v1: nowhere)."""
    nowhere = (0, 0, 0, 0, 0, b0, b1)
    # Rows: from the steepest ray that can still pass above the base and meet the top ...
    tan_hi = rise / s_far if rise < 0 else rise / max(s_near, 1e-9)
    v0 = np.searchsorted(row_min_tan, -tan_hi, side="left")
    # ... to the last row whose floor reaches beyond the obstacle's nearest point ...
    v1 = _last_row_reaching(row_max_floor_s, s_near)
    if v0 >= v1:
        return nowhere
    # Columns holding every pixel of rows [v0, v1) whose bin is in [b0, b1): bins rise right
    # to left along each row, a bin range's columns are widest at the end rows.
    width = bin_rtl.shape[1]
    j0_a, j1_a = np.searchsorted(bin_rtl[v0], b0), np.searchsorted(bin_rtl[v0], b1)
    j0_b, j1_b = np.searchsorted(bin_rtl[v1 - 1], b0), np.searchsorted(bin_rtl[v1 - 1], b1)
    u0 = max(width - max(j1_a, j1_b) - 1, 0)
    u1 = min(width - min(j0_a, j0_b) + 1, width)
    if u0 >= u1:
        return nowhere
    # ... in the obstacle's columns, whose farthest floor is at the outer one.
    reach = -s_near * FLOOR_MARGIN
    v1 = max(np.searchsorted(column_floor_s[u0], reach),
             np.searchsorted(column_floor_s[u1 - 1], reach))
    if v0 >= v1:
        return nowhere
    # The first row from which on every ray meets the near face below its top at any of the
    # obstacle's distances (tan(elevation) <= rise / s_near; steepest where |r_xy| is
    # smallest): the face, nothing else. The rows above may meet the roof or pass over.
    if rise >= 0:
        steep = 0.0  # any downward ray meets the face below its top
    elif s_near > 0:
        steep = rise / s_near * FACE_MARGIN
    else:  # camera inside: no such rows
        steep = -math.inf
    v_face = max(np.searchsorted(column_tan_el[u0], -steep),
                 np.searchsorted(column_tan_el[u1 - 1], -steep))
    return v0, min(max(v_face, v0), v1), v1, u0, u1, b0, b1
