"""2D ray cast of obstacle footprints from the camera's floor point over a fan of azimuths.

Inputs: the obstacles (world frame, convex footprints: box and wall polygons, cylinder
circles), the robot pose (x, y, theta) and the azimuth grid of the camera (robot frame,
counter-clockwise from the heading). Outputs: per obstacle the azimuth bins it may span and,
for each of those bins' centre rays, the horizontal entry and exit distances s_in, s_out
(inf / -inf where the ray misses; s_in = 0 if the camera stands inside the footprint;
s_out computed when first asked for); obstacles outside every bin's reach are left out.
Parameters: none beyond the grid.
Seen from outside and not across +-pi (the usual case), an obstacle takes exactly the bins
whose centres lie inside its angular span, and each of them hits: no miss test.
"""

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from cpsnav.config import Box, Cylinder, Wall
from cpsnav.geometry import footprint_polygon


@dataclass(frozen=True, eq=False)
class AzimuthGrid:
    """Bin j is centred on azimuth `start + j * step`; `directions_t` holds its unit vector."""

    start: float
    step: float
    count: int
    directions_t: np.ndarray  # (2, count): cos and sin of the bin centres

    @classmethod
    def spanning(cls, lo: float, hi: float, count: int) -> "AzimuthGrid":
        """`count` bins whose first and last centres are `lo` and `hi`."""
        step = (hi - lo) / (count - 1)
        centres = lo + step * np.arange(count)
        return cls(lo, step, count, np.vstack([np.cos(centres), np.sin(centres)]))

    def index(self, azimuth: np.ndarray) -> np.ndarray:
        """The bin of each azimuth (nearest centre)."""
        return np.clip(np.rint((azimuth - self.start) / self.step), 0, self.count - 1).astype(
            np.intp
        )

    def bin_range(self, lo: float, hi: float) -> tuple[int, int]:
        """The half-open bin range whose centres may lie in [lo, hi] (one bin of slack each
        side); an interval crossing +-pi (marked by an infinite bound) takes every bin."""
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return 0, self.count
        b0 = math.floor((lo - self.start) / self.step)
        b1 = math.ceil((hi - self.start) / self.step) + 1
        return min(max(b0, 0), self.count), min(max(b1, 0), self.count)

    def inner_range(self, lo: float, hi: float) -> tuple[int, int]:
        """The half-open bin range whose centres lie in [lo, hi] (finite bounds)."""
        b0 = math.ceil((lo - self.start) / self.step)
        b1 = math.floor((hi - self.start) / self.step) + 1
        return min(max(b0, 0), self.count), min(max(b1, 0), self.count)

    def sees(self, lo: float, hi: float) -> bool:
        """Whether a bin centre may lie in [lo, hi] (shorter than pi, bounds possibly beyond
        +-pi) or in a full turn of it, one bin of slack each side."""
        turns = (-2 * math.pi, 0.0, 2 * math.pi)
        return any(b0 < b1 for b0, b1 in (self.bin_range(lo + t, hi + t) for t in turns))


@dataclass(frozen=True)
class Hits:
    """Ray-cast result of one obstacle over bins [first, first + len(s_in)). The exit
    distances s_out are computed when first asked for: only an obstacle drawn exactly (short,
    or seen from below its top) needs them."""

    first: int
    s_in: np.ndarray
    height: float
    s_near: float  # smallest s_in of the hit bins
    s_far: float  # at least the largest s_out of the hit bins (the farthest footprint point)
    exits: Callable[[], np.ndarray] = field(repr=False)

    @functools.cached_property
    def s_out(self) -> np.ndarray:
        return self.exits()


class FootprintSet:
    """The obstacles' footprints, stacked for a batched robot-frame transform per frame.

    Polygons (boxes, walls: 4 corners each) are half-planes n_i . p <= c_i; cylinders are
    circles. Built once per obstacle list.
    """

    def __init__(self, obstacles: list[Box | Cylinder | Wall]):
        polys = [o for o in obstacles if not isinstance(o, Cylinder)]
        circles = [o for o in obstacles if isinstance(o, Cylinder)]
        corners = [footprint_polygon(o) for o in polys]  # counter-clockwise (geometry.py)
        self.vertices = np.array(corners, dtype=float).reshape(len(polys), 4, 2)
        edges = np.roll(self.vertices, -1, axis=1) - self.vertices
        self.normals = np.stack([edges[..., 1], -edges[..., 0]], axis=-1)  # outward
        self.offsets = np.einsum("pij,pij->pi", self.normals, self.vertices)
        self.poly_heights = [o.height for o in polys]
        self._rows = np.arange(len(polys))[:, None]  # to sort each polygon's edges
        self.centres = np.array([o.center for o in circles], dtype=float).reshape(-1, 2)
        self.radii = np.array([o.radius for o in circles], dtype=float)
        self.circle_heights = [o.height for o in circles]

    def cast(self, pose: tuple[float, float, float], grid: AzimuthGrid) -> list[Hits]:
        """Hits of every obstacle seen from `pose` (obstacles missed by every ray left out)."""
        x, y, theta = pose
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, -s], [s, c]])  # robot -> world; world -> robot is (p - t) @ rot
        t = np.array([x, y])
        hits = []
        if self.poly_heights:
            hits += self._cast_polygons(rot, t, grid)
        if self.circle_heights:
            hits += self._cast_circles((self.centres - t) @ rot, grid)
        return hits

    def _cast_polygons(self, rot: np.ndarray, t: np.ndarray, grid: AzimuthGrid) -> list[Hits]:
        corners = (self.vertices - t) @ rot
        normals = self.normals @ rot
        offsets = self.offsets - self.normals @ t
        front = offsets <= 0  # edges whose half-plane excludes the camera
        angles = np.arctan2(corners[..., 1], corners[..., 0])
        # Ray s * d meets edge line i at s = 1 / q_i, q_i = (n_i . d) / c_i: it enters through
        # the front edges (q > 0 needed for all) and leaves through the back edges (q > 0).
        # Rows sorted front edges first, so that each reduction takes a slice.
        order = np.argsort(~front, axis=1, kind="stable")
        scaled = normals / np.where(front, np.minimum(offsets, -1e-12), offsets)[..., None]
        scaled = scaled[self._rows, order]
        farthest = np.hypot(corners[..., 0], corners[..., 1]).max(axis=1).tolist()
        out = []
        rows = zip(angles.tolist(), front.sum(axis=1).tolist(), strict=True)
        for k, (corner_angles, n_front) in enumerate(rows):
            if n_front == 4:  # (a bounded polygon has an edge facing away)
                continue
            lo, hi = min(corner_angles), max(corner_angles)
            if n_front and hi - lo < math.pi:  # seen from outside, not across +-pi
                b0, b1 = grid.inner_range(lo, hi)  # every centre ray here hits
                if b0 < b1:
                    q = scaled[k] @ grid.directions_t[:, b0:b1]  # (edges, bins)
                    s_in = np.reciprocal(q[:n_front].min(axis=0))
                    out.append(Hits(
                        b0, s_in, self.poly_heights[k], float(s_in.min()), farthest[k],
                        exits=functools.partial(_exits, q[n_front:]),
                    ))
                continue
            if n_front:  # across +-pi, behind the robot: skipped if out of view
                back_lo, back_hi = _span_from_zero(corner_angles)
                if back_hi - back_lo < math.pi and not grid.sees(back_lo, back_hi):
                    continue
            hits = _cast_all_bins(scaled[k], n_front, grid, self.poly_heights[k])
            if hits is not None:
                out.append(hits)
        return out

    def _cast_circles(self, centres: np.ndarray, grid: AzimuthGrid) -> list[Hits]:
        dist = np.hypot(centres[:, 0], centres[:, 1])
        radii = self.radii
        outside = dist > radii
        ref = np.arctan2(centres[:, 1], centres[:, 0])
        half = np.arcsin(np.where(outside, radii / np.where(outside, dist, 1.0), 1.0))
        spans = zip(ref.tolist(), half.tolist(), outside.tolist(), strict=True)
        out = []
        for k, (mid, half_k, seen_from_outside) in enumerate(spans):
            lo, hi = mid - half_k, mid + half_k
            if seen_from_outside and -math.pi < lo and hi < math.pi:
                b0, b1 = grid.inner_range(lo, hi)  # every centre ray here hits
                if b0 < b1:
                    p = centres[k] @ grid.directions_t[:, b0:b1]  # along the ray to the closest
                    root = np.sqrt(np.abs(p * p - (dist[k] ** 2 - radii[k] ** 2)))
                    s_in = p - root
                    out.append(Hits(
                        b0, s_in, self.circle_heights[k], float(s_in.min()),
                        float(dist[k] + radii[k]), exits=functools.partial(np.add, p, root),
                    ))
                continue
            if seen_from_outside and not grid.sees(lo, hi):  # across +-pi, out of view
                continue
            p = centres[k] @ grid.directions_t
            q = p * p - (dist[k] ** 2 - radii[k] ** 2)
            root = np.sqrt(np.abs(q))
            hit = (q >= 0) & (p + root > 0)
            if hit.any():
                s_in = np.where(hit, np.maximum(p - root, 0.0), np.inf)
                s_out = np.where(hit, p + root, -np.inf)
                out.append(_hits(0, s_in, s_out, self.circle_heights[k]))
        return out


def _cast_all_bins(scaled: np.ndarray, n_front: int, grid: AzimuthGrid, height: float
                   ) -> Hits | None:
    """One polygon over every bin (camera inside it, or it spans +-pi), misses tested.
    `scaled`: its q coefficients per edge, the n_front front edges first."""
    q = scaled @ grid.directions_t
    q_out = q[n_front:].max(axis=0)
    if n_front:
        q_in = q[:n_front].min(axis=0)
        hit = (q_in > 0) & (q_out <= q_in)
    else:  # camera inside: it enters at s = 0
        q_in, hit = np.full(grid.count, np.inf), q_out > 0
    if not hit.any():
        return None
    s_in = np.divide(1.0, q_in, out=np.full(grid.count, np.inf), where=hit)
    s_out = np.divide(1.0, q_out, out=np.full(grid.count, -np.inf), where=hit)
    return _hits(0, s_in, s_out, height)


def _exits(q_back: np.ndarray) -> np.ndarray:
    """s_out of bins that all hit, from q of the back edges (s = 1 / q)."""
    return np.reciprocal(q_back.max(axis=0))


def _span_from_zero(angles: list[float]) -> tuple[float, float]:
    """The smallest and largest of `angles` taken in [0, 2 pi)."""
    turned = [a + 2 * math.pi if a < 0 else a for a in angles]
    return min(turned), max(turned)


def _hits(b0: int, s_in: np.ndarray, s_out: np.ndarray, height: float) -> Hits:
    """Hits over bins [b0, b0 + len(s_in)); a missed bin has s_in = inf, s_out = -inf."""
    return Hits(
        first=b0, s_in=s_in, height=height, s_near=float(s_in.min()),
        s_far=float(s_out.max()), exits=lambda: s_out,
    )
