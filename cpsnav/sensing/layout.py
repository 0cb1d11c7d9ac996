"""Where each obstacle of a frame is drawn (camera.py, "Geometry"), compiled: one call for all.

State: none (numba keeps the compiled code on disk, `cache=True`).
Inputs: the frame's Hits (raycast.py), the cosine of each bin's azimuth, and the mount's
bounds per row and per column (camera.py; each negated where that makes it rise in v), the
bins of each row from right to left.
Output: the per-bin s of the column-covering obstacles (`column_s`, inf where none, written
in place), the rows [0, v_full) they can reach, the exact blocks as kernel.py takes them
(v0, v_face, v1, u0, u1, b0, b1, offset, span_row) with each top's height above the camera,
and per row of each block the columns it is drawn in (`spans`: two ranges per row, from
row span_row on; -1: its whole rectangle).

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
Per row (our addition, `_spans`), the same forward-distance bounds per chunk of CHUNK bins
(chunks on one grid of bins for every obstacle) narrow a block's columns to the bins whose
rays may meet it below its top and nearer than the floor. Where a nearer block is in front
of it (in every bin they share, its s_in at least the nearer one's) the columns in which
every ray surely comes down onto that nearer block, at its face or on its roof, before the
farther one's face are left out (`_shadow`); where the farther one is taller, the columns
in which every ray reaches its face before coming down to the nearer one's top, and does
not pass over it, are left out of the nearer one's (`_hidden`). In either case the one
left out is never the nearest. So a row of low walls one behind the other (seen from
above: drawn exactly) costs about one test per pixel, not one per wall, and overlapping low
boxes each taller than the one in front about as much. A column left out changes no pixel.
Blocks of fewer than SPAN_BINS bins keep their whole rectangle (less the shadow of a wide
one in front of them): for them the chunks cost more per row than the tests they save.
"""

import math

import numpy as np
from numba import njit

FLOOR_MARGIN = 1 - 1e-6  # float32 rounding: a pixel left out shows the floor either way
FACE_MARGIN = 1 + 1e-4  # far beyond float32 rounding
CHUNK = 16  # bins per chunk of the per-row column bounds (`_spans`)
SPAN_BINS = 2048  # an exact block with fewer bins is drawn in its whole rectangle (`_spans`)


@njit(cache=True)
def layout(first, count, offset, height, s_near, s_far, s_in, s_out, cos_bins, mount_height,
           tan_el_max, margin, neg_slope, row_min_tan, row_max_floor_s, column_tan_el,
           column_floor_s, bin_rtl, columns_of, column_s):
    """(v_full, blocks, rise, spans) of the obstacles in `first`..`s_out`; fills `column_s`.
    `columns_of`: cx, then fx r_x per row, then tan of each bin's lower edge (camera.py)."""
    column_s[:] = math.inf
    blocks = np.empty((first.size, 9), np.int64)
    rise = np.empty(first.size)
    chunk_start = np.zeros(first.size + 1, np.int64)  # each obstacle's chunks, packed
    for k in range(first.size):
        n_chunks = _chunk_count(first[k], count[k]) if count[k] >= SPAN_BINS else 0
        chunk_start[k + 1] = chunk_start[k] + n_chunks
    # Per chunk the smallest x of s_in, the largest and the smallest of s_out.
    near_x, far_x, exit_x, enter_x = np.empty((4, chunk_start[-1]))
    roofs = np.zeros(first.size, np.bool_)  # whose roof hides (_hides)
    lowest = math.inf  # the lowest top of an obstacle seen
    for k in range(first.size):
        if count[k] > 0:
            lowest = min(lowest, height[k])
    n_blocks, nearest_full, nearest_full_s = 0, math.inf, math.inf
    row_step = math.inf  # the smallest step of neg_slope from one row to the next
    if chunk_start[-1] > 0:
        for v in range(neg_slope.size - 1):
            row_step = min(row_step, neg_slope[v + 1] - neg_slope[v])
    for k in range(first.size):
        if count[k] == 0:
            continue
        b0, b1, top = first[k], first[k] + count[k], height[k] - mount_height
        own_in = s_in[offset[k] : offset[k] + count[k]]
        # Covers its columns if every pixel of its bins meets the near face below the top.
        worst = s_near[k] if tan_el_max <= 0 else s_far[k]  # the worst case of s_in
        if top >= tan_el_max * worst:  # (slices: indices known not negative, it vectorizes)
            columns = column_s[b0:b1]
            for j in range(count[k]):
                columns[j] = min(columns[j], own_in[j])
            nearest_full = min(nearest_full, _forward_near(own_in, cos_bins[b0:b1]))
            nearest_full_s = min(nearest_full_s, s_near[k])
            continue
        own_out, own_cos = s_out[offset[k] : offset[k] + count[k]], cos_bins[b0:b1]
        if count[k] >= SPAN_BINS:
            chunks = slice(chunk_start[k], chunk_start[k + 1])
            # Its roof's chunk minima only where it spans two rows or more (thin walls' not)
            mid = count[k] // 2
            roof = 0 < own_in[mid] < own_out[mid] and \
                -top * (1 / own_in[mid] - 1 / own_out[mid]) > 2 * row_step
            if roof or height[k] > lowest:  # (_hides, _hidden)
                x_near, x_far = _forward_range_roof(own_in, own_out, own_cos, b0 % CHUNK,
                                                    near_x[chunks], far_x[chunks],
                                                    exit_x[chunks], enter_x[chunks])
            else:  # a thin wall's roof, or the lowest: the face alone (_hides)
                x_near, x_far = _forward_range(own_in, own_out, own_cos, b0 % CHUNK,
                                               near_x[chunks], far_x[chunks])
                exit_x[chunks] = -math.inf
            roofs[k] = roof
        else:
            x_near, x_far = _forward_extent(own_in, own_out, own_cos)
        v0, v_face, v1 = _forward_rows(top, x_near, x_far, margin, mount_height, neg_slope)
        block = _exact_block(top, s_near[k], s_far[k], b0, b1, v0, v_face, v1, row_min_tan,
                             row_max_floor_s, bin_rtl, column_tan_el, column_floor_s)
        if block[0] < block[2]:
            for i in range(7):
                blocks[n_blocks, i] = block[i]
            blocks[n_blocks, 7] = offset[k]
            blocks[n_blocks, 8] = k  # (until _spans: the obstacle)
            rise[n_blocks] = top
            n_blocks += 1
    v_full = 0
    if nearest_full < math.inf:
        v_full = min(_rows_reaching(neg_slope, mount_height, nearest_full * (1 - margin)),
                     _last_row_reaching(row_max_floor_s, nearest_full_s))
    blocks, rise = blocks[:n_blocks], rise[:n_blocks]
    if chunk_start[-1] == 0:  # no block wide enough for spans
        blocks[:, 8] = -1
        return v_full, blocks, rise, np.empty((0, 4), np.int64)
    height = neg_slope.size
    columns_of = (columns_of[0], columns_of[1 : 1 + height], columns_of[1 + height :])
    spans = _spans(blocks, rise, s_near, chunk_start, near_x, far_x, exit_x, enter_x, roofs,
                   s_in, s_out, cos_bins, margin, mount_height, neg_slope, columns_of)
    return v_full, blocks, rise, spans


@njit(cache=True, inline="always")
def _chunk_count(b0, count):
    """How many chunks bins [b0, b0 + count) touch: chunks of CHUNK bins from bin 0 on, the
    same for every obstacle, so that two obstacles' chunks can be compared (`_behind`)."""
    return (b0 % CHUNK + count + CHUNK - 1) // CHUNK


@njit(cache=True, inline="always")
def _chunk_edge(b0, b1, c):
    """The first bin of chunk c of an obstacle's bins [b0, b1) (c = its chunk count: b1)."""
    return min(max(b0 - b0 % CHUNK + c * CHUNK, b0), b1)


@njit(cache=True)
def _forward_range(own_in, own_out, cos_bins, base, near_x, far_x):
    """The smallest forward distance at which the bins' centre rays enter, the largest at
    which they leave (bins they miss: s_in = inf, s_out = -inf); the same per chunk into
    near_x, far_x (the bins' first lies `base` bins into its chunk). (Four running minima
    and maxima per chunk, not one: a minimum does not depend on the order it is taken in,
    and four run at once.)"""
    for c in range(near_x.size):
        o, end = max(c * CHUNK - base, 0), min(c * CHUNK + CHUNK - base, own_in.size)
        n0 = n1 = n2 = n3 = math.inf
        f0 = f1 = f2 = f3 = -math.inf
        if end - o == CHUNK:
            for j in range(o, o + CHUNK, 4):
                n0, f0 = min(n0, own_in[j] * cos_bins[j]), max(f0, own_out[j] * cos_bins[j])
                n1 = min(n1, own_in[j + 1] * cos_bins[j + 1])
                f1 = max(f1, own_out[j + 1] * cos_bins[j + 1])
                n2 = min(n2, own_in[j + 2] * cos_bins[j + 2])
                f2 = max(f2, own_out[j + 2] * cos_bins[j + 2])
                n3 = min(n3, own_in[j + 3] * cos_bins[j + 3])
                f3 = max(f3, own_out[j + 3] * cos_bins[j + 3])
        else:
            for j in range(o, end):
                n0, f0 = min(n0, own_in[j] * cos_bins[j]), max(f0, own_out[j] * cos_bins[j])
        near_x[c], far_x[c] = min(min(n0, n1), min(n2, n3)), max(max(f0, f1), max(f2, f3))
    return _overall_range(near_x, far_x)


@njit(cache=True, inline="always")
def _overall_range(near_x, far_x):
    """The smallest of near_x and the largest of far_x: the whole obstacle's per-chunk range."""
    x_near, x_far = math.inf, -math.inf
    for c in range(near_x.size):
        x_near, x_far = min(x_near, near_x[c]), max(x_far, far_x[c])
    return x_near, x_far


@njit(cache=True)
def _forward_range_roof(own_in, own_out, cos_bins, base, near_x, far_x, exit_x, enter_x):
    """_forward_range, and per chunk into exit_x the smallest forward distance at which the
    bins' centre rays leave, into enter_x the largest at which they enter (two running
    extremes of each at once: more would spill). A function of its own: one loop for both,
    with the roof's extremes optional, ran about 10 us a frame slower on the plain path."""
    for c in range(near_x.size):
        o, end = max(c * CHUNK - base, 0), min(c * CHUNK + CHUNK - base, own_in.size)
        n0 = n1 = e0 = e1 = math.inf
        f0 = f1 = g0 = g1 = -math.inf
        if end - o == CHUNK:
            for j in range(o, o + CHUNK, 2):
                p0, p1 = own_in[j] * cos_bins[j], own_in[j + 1] * cos_bins[j + 1]
                x0, x1 = own_out[j] * cos_bins[j], own_out[j + 1] * cos_bins[j + 1]
                n0, n1, g0, g1 = min(n0, p0), min(n1, p1), max(g0, p0), max(g1, p1)
                f0, f1, e0, e1 = max(f0, x0), max(f1, x1), min(e0, x0), min(e1, x1)
        else:
            for j in range(o, end):
                p0, x0 = own_in[j] * cos_bins[j], own_out[j] * cos_bins[j]
                n0, g0, f0, e0 = min(n0, p0), max(g0, p0), max(f0, x0), min(e0, x0)
        near_x[c], far_x[c] = min(n0, n1), max(f0, f1)
        exit_x[c], enter_x[c] = min(e0, e1), max(g0, g1)
    return _overall_range(near_x, far_x)


@njit(cache=True)
def _forward_extent(own_in, own_out, cos_bins):
    """_forward_range without the chunks."""
    n0 = n1 = math.inf
    f0 = f1 = -math.inf
    full = own_in.size - own_in.size % 2
    for j in range(0, full, 2):
        n0, f0 = min(n0, own_in[j] * cos_bins[j]), max(f0, own_out[j] * cos_bins[j])
        n1 = min(n1, own_in[j + 1] * cos_bins[j + 1])
        f1 = max(f1, own_out[j + 1] * cos_bins[j + 1])
    for j in range(full, own_in.size):
        n0, f0 = min(n0, own_in[j] * cos_bins[j]), max(f0, own_out[j] * cos_bins[j])
    return min(n0, n1), max(f0, f1)


@njit(cache=True)
def _forward_near(own_in, cos_bins):
    """The smallest forward distance at which the bins' centre rays enter (_forward_range)."""
    n0 = n1 = n2 = n3 = math.inf
    full = own_in.size - own_in.size % 4
    for j in range(0, full, 4):
        n0, n1 = min(n0, own_in[j] * cos_bins[j]), min(n1, own_in[j + 1] * cos_bins[j + 1])
        n2, n3 = min(n2, own_in[j + 2] * cos_bins[j + 2]), min(n3, own_in[j + 3] * cos_bins[j + 3])
    for j in range(full, own_in.size):
        n0 = min(n0, own_in[j] * cos_bins[j])
    return min(min(n0, n1), min(n2, n3))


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


@njit(cache=True)
def _spans(blocks, rise, s_near, chunk_start, near_x, far_x, exit_x, enter_x, roofs, s_in,
           s_out, cos_bins,
           margin, mount_height, neg_slope, columns_of):
    """Per row of each block, the columns it is drawn in: two ranges (u0, u1, u2, u3) per
    row, the block's rows at span_row (set into blocks[:, 8], which holds the obstacle
    until then; -1: its whole rectangle).
    The blocks are taken nearest s_near first; each one's shadow (`_shadow`) leaves columns
    out of the next one's rows if that one lies behind it (`_behind`). A block of fewer
    than SPAN_BINS bins (narrow) has no chunks: it casts no shadow, and is drawn in its
    whole rectangle less the previous one's shadow if it lies behind that one, in its
    whole rectangle (-1) if not: there the chunks' cost per row exceeds the tests they save."""
    height = neg_slope.size
    row_of = np.empty(blocks.shape[0] + 1, np.int64)
    row_of[0] = 0
    for i in range(blocks.shape[0]):
        row_of[i + 1] = row_of[i] + blocks[i, 2] - blocks[i, 0]
    spans = np.empty((row_of[-1], 4), np.int64)
    order = np.argsort(s_near[blocks[:, 8]], kind="mergesort")  # ties: the cast's order
    shadow = np.zeros((height, 2), np.int64)  # the previous block's, per row (empty: 0, 0)
    most = 0
    for i in range(blocks.shape[0]):
        most = max(most, _chunk_count(blocks[i, 5], blocks[i, 6] - blocks[i, 5]))
    work = np.empty((6, most))  # running bounds (_rows, _shadow, _hidden), what hides
    drawn = np.zeros(blocks.shape[0], np.bool_)  # by its spans
    behind = False  # whether the block lies behind the previous one (`_behind`)
    for i in range(order.size):
        k = order[i]
        v0, v_face, v1, u0, u1, b0, b1 = blocks[k, 0], blocks[k, 1], blocks[k, 2], blocks[k, 3], \
            blocks[k, 4], blocks[k, 5], blocks[k, 6]
        c0, c1 = chunk_start[blocks[k, 8]], chunk_start[blocks[k, 8] + 1]
        own = spans[row_of[k] : row_of[k + 1]]
        if c0 == c1:  # narrow
            if behind:
                _rectangle_rows(own, v0, u0, u1, shadow)
                drawn[k] = True
            behind = False
            continue
        drawn[k] = True
        chunks = slice(c0, c1)
        _rows(own, v0, v_face, u0, u1, b0, b1, rise[k], near_x[chunks], far_x[chunks],
              shadow if behind else shadow[:0], margin, mount_height, neg_slope, columns_of,
              work)
        behind = False
        if i + 1 < order.size:  # the rows both have
            n = order[i + 1]
            r0, r1 = max(v0, blocks[n, 0]), min(v1, blocks[n, 2])
            behind = r0 < r1 and _behind(blocks[n], blocks[k], s_in, s_out)
            if behind:
                hides = near_x[chunks]  # its face (a thin wall's roof adds nothing)
                if roofs[blocks[k, 8]]:
                    hides = _hides(work[4, : c1 - c0], blocks[k], blocks[n], near_x, exit_x,
                                   c0, chunk_start[blocks[n, 8]], chunk_start[blocks[n, 8] + 1],
                                   s_in, cos_bins)
                shadow[blocks[n, 0] : blocks[n, 2]] = 0
                _shadow(shadow[r0:r1], r0, v_face, b0, b1, rise[k], hides, margin, neg_slope,
                        columns_of, work)
    hidden = np.empty((height, 2), np.int64)  # (_hidden)
    for i in range(order.size - 1):  # a taller one behind may hide this one's far part
        k, n = order[i], order[i + 1]
        far_c0, far_c1 = chunk_start[blocks[n, 8]], chunk_start[blocks[n, 8] + 1]
        if drawn[k] and far_c0 < far_c1 and rise[n] > rise[k]:
            _hidden(spans[row_of[k] : row_of[k + 1]], blocks[k], blocks[n], rise[k], rise[n],
                    enter_x[far_c0:far_c1], exit_x[far_c0:far_c1], margin, neg_slope,
                    columns_of, work, hidden)
    for i in range(blocks.shape[0]):
        blocks[i, 8] = row_of[i] if drawn[i] else -1
    return spans


@njit(cache=True)
def _rectangle_rows(spans, v0, u0, u1, shadow):
    """The columns of rows [v0, v0 + len(spans)) of a narrow block (`_spans`): [u0, u1)
    less the columns in `shadow` (per row)."""
    for r in range(spans.shape[0]):
        s0, s1 = shadow[v0 + r, 0], shadow[v0 + r, 1]
        if s0 >= s1:
            s0, s1 = u1, u1
        spans[r, 0], spans[r, 1] = u0, max(u0, min(u1, s0))
        spans[r, 2], spans[r, 3] = min(u1, max(u0, s1)), u1


@njit(cache=True)
def _rows(spans, v0, v_face, u0, u1, b0, b1, rise, near_x, far_x, shadow, margin,
          mount_height, neg_slope, columns_of, work):
    """The columns of rows [v0, v0 + len(spans)) of one block (`_spans`) into `spans`: in
    [u0, u1), those of the chunks whose rays may meet the block below its top (a row above
    v_face: a chunk whose largest x of s_out, by the margin, reaches the row's x at the
    top's height) and nearer than the floor (its smallest x of s_in, by the margin, before
    the row's floor), the columns in `shadow` (per row; none if empty) left out."""
    n, grow, shrink = near_x.size, 1 + margin, 1 - margin
    cx, scale, tan_edge = columns_of
    # Running bounds: chunks [0, c] hold a far_x of at least top_lo[c], [c, n) top_hi[c];
    # chunks [0, c] a near_x of at most floor_lo[c], [c, n) floor_hi[c].
    top_lo, top_hi, floor_lo, floor_hi = work[0, :n], work[1, :n], work[2, :n], work[3, :n]
    top_lo[0], floor_lo[0] = far_x[0], near_x[0]
    for c in range(1, n):
        top_lo[c], floor_lo[c] = max(top_lo[c - 1], far_x[c]), min(floor_lo[c - 1], near_x[c])
    top_hi[n - 1], floor_hi[n - 1] = far_x[n - 1], near_x[n - 1]
    for c in range(n - 2, -1, -1):
        top_hi[c], floor_hi[c] = max(top_hi[c + 1], far_x[c]), min(floor_hi[c + 1], near_x[c])
    # Chunks [top_a, top_b) can meet the top (they widen down the rows), [floor_a, floor_b)
    # lie nearer than the floor (they narrow).
    top_a, top_b, floor_a, floor_b = n, 0, 0, n
    for r in range(spans.shape[0]):
        v = v0 + r
        slope = neg_slope[v]
        a, b = 0, n
        if slope > 0:  # a downward row
            if v < v_face and rise < 0:
                top_a, top_b = _widen(top_a, top_b, top_lo, top_hi, grow, -rise / slope, True)
                a, b = top_a, top_b
            x_floor = mount_height / slope
            while floor_a < n and not floor_lo[floor_a] * shrink < x_floor:
                floor_a += 1
            while floor_b > 0 and not floor_hi[floor_b - 1] * shrink < x_floor:
                floor_b -= 1
            a, b = max(a, floor_a), min(b, floor_b)
        c0, c1 = u0, u0
        if a < b:  # the chunks' columns (bins rise right to left), a column wider each side
            c0 = _columns_below(cx, scale[v], tan_edge[_chunk_edge(b0, b1, b)]) - 1
            c1 = _columns_below(cx, scale[v], tan_edge[_chunk_edge(b0, b1, a)]) + 1
            c0 = min(max(u0, c0), u1)
            c1 = max(min(u1, c1), c0)
        s0, s1 = (shadow[v, 0], shadow[v, 1]) if shadow.size else (c1, c1)
        if s0 >= s1:
            s0, s1 = c1, c1
        spans[r, 0], spans[r, 1] = c0, max(c0, min(c1, s0))
        spans[r, 2], spans[r, 3] = min(c1, max(c0, s1)), c1


@njit(cache=True)
def _shadow(shadow, v0, v_face, b0, b1, rise, hides, margin, neg_slope, columns_of, work):
    """Per row of one block (rows [v0, v0 + len(shadow))), the columns (u0, u1) in which the
    next block never shows: rows from v_face on, every bin (every ray meets this block's
    near face below its top); above them, in a downward row, the chunks whose `hides`
    (_behind), by the margin, lies beyond the row's x at the top's height, around the chunk
    where it is largest: there every ray comes down onto this block, at its face or its
    roof, nearer than the next one's face."""
    n, shrink = hides.size, 1 - margin
    cx, scale, tan_edge = columns_of
    left, right = work[0, :n], work[1, :n]
    peak = _outward_bounds(hides, left, right, True)
    a, b = peak + 1, peak  # chunks [a, b): widen down the rows
    for r in range(shadow.shape[0]):
        v = v0 + r
        slope = neg_slope[v]
        if v >= v_face:
            a, b = 0, n
        elif rise < 0 and slope > 0:
            a, b = _widen(a, b, left, right, shrink, -rise / slope, True)
        if a < b:  # the chunks' columns, a column narrower each side
            shadow[r, 0] = _columns_below(cx, scale[v], tan_edge[_chunk_edge(b0, b1, b)]) + 1
            shadow[r, 1] = _columns_below(cx, scale[v], tan_edge[_chunk_edge(b0, b1, a)]) - 1


@njit(cache=True)
def _behind(far_block, near_block, s_in, s_out):
    """Whether, in every bin the two blocks share, the far one's s_in is at least the near
    one's, and the near one's s_out at least its s_in (so a ray meeting the near one below
    its top and before its far edge meets it nearer than any point of the far one)."""
    b0, b1 = max(far_block[5], near_block[5]), min(far_block[6], near_block[6])
    if b0 >= b1:
        return False
    far_in = s_in[far_block[7] + b0 - far_block[5] : far_block[7] + b1 - far_block[5]]
    near_in = s_in[near_block[7] + b0 - near_block[5] : near_block[7] + b1 - near_block[5]]
    near_out = s_out[near_block[7] + b0 - near_block[5] : near_block[7] + b1 - near_block[5]]
    bad = 0
    for j in range(far_in.size):
        bad += (far_in[j] < near_in[j]) | (near_out[j] < near_in[j])
    return bad == 0


@njit(cache=True)
def _hides(hides, near_block, far_block, near_x, exit_x, c0, far_c0, far_c1, s_in, cos_bins):
    """Per chunk of a block (its chunks [c0, ...) in near_x and exit_x) that lies in front
    of a farther one (`_behind`; its chunks [far_c0, far_c1), none if narrow), a forward
    distance such that a ray of the chunk that reaches the near block's top's height
    before it meets the near block below its top and before its far edge, nearer than any
    point of the far one: the larger of its smallest x of s_in (its face, below its top)
    and the smallest of its own s_out and the far one's s_in (its face or its roof, in
    front of the far one's face). Where the far one has no bins: inf. (Our addition: the
    roof hides too, not only the face.)"""
    b0, far_b0, far_b1 = near_block[5], far_block[5], far_block[6]
    far_in = np.full(hides.size, math.inf)  # per chunk the far one's smallest x of s_in
    if far_c0 < far_c1:  # its own chunks, on the same grid of bins
        shift = b0 // CHUNK - far_b0 // CHUNK  # chunk c is the far one's chunk c + shift
        for c in range(max(0, -shift), min(hides.size, far_c1 - far_c0 - shift)):
            far_in[c] = near_x[far_c0 + c + shift]
    else:  # narrow: from its bins
        own_in = s_in[far_block[7] : far_block[7] + far_b1 - far_b0]
        for b in range(max(b0, far_b0), min(near_block[6], far_b1)):
            c = b // CHUNK - b0 // CHUNK
            far_in[c] = min(far_in[c], own_in[b - far_b0] * cos_bins[b])
    for c in range(hides.size):
        hides[c] = max(near_x[c0 + c], min(exit_x[c0 + c], far_in[c]))
    return hides


@njit(cache=True)
def _hidden(spans, near_block, far_block, rise, far_rise, far_enter_x, far_exit_x, margin,
            neg_slope, columns_of, work, hidden):
    """Leaves out of a block's spans (rows [v0, v0 + len(spans))) the columns in which the
    next one, taller (far_rise > rise) and with chunks, surely hides it: in a downward row
    above the block's v_face, the chunks (of the block's bins, all of them the far one's)
    whose far one's largest x of s_in (far_enter_x, over all its bins of the chunk), by the
    margin, lies before the row's x at the block's top (so the ray is at the far one's
    face, or above it, before it comes down to the block: the block's value is at least
    its top's depth, z_top, and the far one's face nearer) and whose far one's smallest x
    of s_out (far_exit_x), by the margin, lies beyond the row's x at the far one's top
    (rows before the far one's v_face; so the ray does not pass over it: its value is its
    face or its top's depth, nearer than z_top), around the chunks where each holds
    widest. A row whose columns would then need three ranges keeps its own. (Our
    addition: the spans' shadows are cast the other way too.)"""
    v0, v_face, v1, b0, b1 = near_block[0], near_block[1], near_block[2], near_block[5], \
        near_block[6]
    far_v0, far_v_face, far_v1, far_b0, far_b1 = far_block[0], far_block[1], far_block[2], \
        far_block[5], far_block[6]
    r0, r1 = max(v0, far_v0), min(min(v_face, v1), far_v1)
    if r0 >= r1:
        return
    n, grow, shrink = _chunk_count(b0, b1 - b0), 1 + margin, 1 - margin
    enter, leave = work[4, :n], work[5, :n]  # per chunk: far s_in's largest x, s_out's least
    shift = b0 // CHUNK - far_b0 // CHUNK  # chunk c is the far one's chunk c + shift
    for c in range(n):  # (the far one's chunk holds the block's bins of it, and may more)
        lo, hi = _chunk_edge(b0, b1, c), _chunk_edge(b0, b1, c + 1)
        enter[c], leave[c] = math.inf, -math.inf
        if far_b0 <= lo and hi <= far_b1:
            enter[c], leave[c] = far_enter_x[c + shift], far_exit_x[c + shift]
    cx, scale, tan_edge = columns_of
    # Down the rows, the chunks [a, b) not passed over widen around the largest `leave`
    # (rows from far_v_face on: all); up the rows, those behind the far face around the
    # smallest `enter`.
    left, right = work[0, :n], work[1, :n]
    peak = _outward_bounds(leave, left, right, True)
    a, b = peak + 1, peak
    for v in range(r0, r1):
        slope = neg_slope[v]
        if slope > 0 and v >= far_v_face:
            a, b = 0, n
        elif slope > 0:
            a, b = _widen(a, b, left, right, shrink, -far_rise / slope, True)
        hidden[v, 0], hidden[v, 1] = (a, b) if slope > 0 else (0, 0)
    peak = _outward_bounds(enter, left, right, False)
    a, b = peak + 1, peak
    for v in range(r1 - 1, r0 - 1, -1):
        slope = neg_slope[v]
        if slope <= 0:
            break
        # the row's x at the block's top rises up the rows
        a, b = _widen(a, b, left, right, grow, -rise / slope, False)
        lo, hi = max(a, hidden[v, 0]), min(b, hidden[v, 1])
        if lo >= hi:
            continue
        # The chunks' columns, a column narrower each side, out of the row's two ranges.
        q0 = _columns_below(cx, scale[v], tan_edge[_chunk_edge(b0, b1, hi)]) + 1
        q1 = _columns_below(cx, scale[v], tan_edge[_chunk_edge(b0, b1, lo)]) - 1
        if q0 < q1:
            _leave_out(spans[v - v0], q0, q1)


@njit(cache=True)
def _outward_bounds(values, left, right, largest):
    """From the chunk where `values` is largest (`largest`; else least) outward: left[c] the
    least (else largest) of values over chunks [c, peak], right[c] over [peak, c]. Returns
    peak."""
    peak = np.argmax(values) if largest else np.argmin(values)
    left[peak] = right[peak] = values[peak]
    for c in range(peak - 1, -1, -1):
        left[c] = min(left[c + 1], values[c]) if largest else max(left[c + 1], values[c])
    for c in range(peak + 1, values.size):
        right[c] = min(right[c - 1], values[c]) if largest else max(right[c - 1], values[c])
    return peak


@njit(cache=True, inline="always")
def _widen(a, b, left, right, factor, x, largest):
    """Chunks [a, b), widened while the bound of the next chunk out (left[a - 1], right[b];
    e.g. _outward_bounds') times `factor` is at least x (`largest`; else at most x)."""
    n = right.size
    if largest:
        while a > 0 and left[a - 1] * factor >= x:
            a -= 1
        while b < n and right[b] * factor >= x:
            b += 1
    else:
        while a > 0 and left[a - 1] * factor <= x:
            a -= 1
        while b < n and right[b] * factor <= x:
            b += 1
    return a, b


@njit(cache=True)
def _leave_out(row, q0, q1):
    """Columns [q0, q1) out of a spans row's two ranges, unless that needs three."""
    kept = 0
    out = row[3]  # (an empty range: out, out)
    p0 = p1 = p2 = p3 = out
    for part in range(0, 4, 2):
        x, y = row[part], row[part + 1]
        for lo, hi in ((x, min(y, q0)), (max(x, q1), y)):
            if lo < hi:
                if kept == 0:
                    p0, p1 = lo, hi
                elif kept == 1:
                    p2, p3 = lo, hi
                kept += 1
    if kept <= 2:
        row[0], row[1], row[2], row[3] = p0, p1, p2, p3


@njit(cache=True, inline="always")
def _columns_below(cx, scale, tan_edge):
    """The first column (from the left) of a row whose bin lies below B, from the row's
    fx r_x (`scale`) and the tangent of B's lower edge: one right of cx - scale tan_edge.
    Exact but for float rounding, far below a column: the callers widen by one."""
    return math.floor(cx - scale * tan_edge) + 1
