"""2D ray cast of obstacle footprints from the camera's floor point over a fan of azimuths.

Inputs: the obstacles (world frame, convex footprints: box and wall polygons, cylinder
circles), the robot pose (x, y, theta) and the azimuth grid of the camera (robot frame,
counter-clockwise from the heading). Outputs (`Hits`): per obstacle the azimuth bins it may
span and, for each of those bins' centre rays, the horizontal entry and exit distances s_in,
s_out (inf / -inf where the ray misses; s_in = 0 if the camera stands inside the footprint);
obstacles outside every bin's reach get no bins.
Parameters: none beyond the grid.
Seen from outside and not across +-pi (the usual case), an obstacle takes exactly the bins
whose centres lie inside its angular span, and each of them hits: no miss test.
The cast of a frame is one compiled call for all obstacles (raycast_kernel.py), in float64
IEEE operations in a fixed order: it depends neither on the CPU's BLAS nor on its vector
width.
"""

import importlib
import math
from dataclasses import dataclass

import numpy as np

from cpsnav.config import Box, Cylinder, Wall
from cpsnav.geometry import footprint_polygon
from cpsnav.numerics import libm


@dataclass(frozen=True, eq=False)
class AzimuthGrid:
    """Bin j is centred on azimuth `start + j * step`; `directions_t` holds its unit vector."""

    start: float
    step: float
    count: int
    directions_t: np.ndarray  # (2, count): cos and sin of the bin centres

    @classmethod
    def spanning(cls, lo: float, hi: float, count: int) -> "AzimuthGrid":
        """`count` bins whose first and last centres are `lo` and `hi` (their unit vectors by
        the C library's cos and sin, cpsnav.numerics)."""
        step = (hi - lo) / (count - 1)
        centres = lo + step * np.arange(count)
        directions = np.vstack([libm(math.cos, centres), libm(math.sin, centres)])
        return cls(lo, step, count, directions)

    def index(self, azimuth: np.ndarray) -> np.ndarray:
        """The bin of each azimuth (nearest centre)."""
        return np.clip(np.rint((azimuth - self.start) / self.step), 0, self.count - 1).astype(
            np.intp
        )


@dataclass(frozen=True, eq=False)
class Hits:
    """The cast of every obstacle of a FootprintSet from one pose, one entry per obstacle
    (polygons, then circles): bins [first, first + count) (count 0: not seen), their s_in and
    s_out at [offset, offset + count) of the packed float32 arrays, the obstacle's height,
    s_near (the smallest s_in) and s_far (at least the largest s_out: the farthest footprint
    point). Overwritten by the set's next cast."""

    first: np.ndarray
    count: np.ndarray
    offset: np.ndarray
    height: np.ndarray
    s_near: np.ndarray
    s_far: np.ndarray
    s_in: np.ndarray
    s_out: np.ndarray


class FootprintSet:
    """The obstacles' footprints for one azimuth grid, stacked for one compiled cast per frame.

    Polygons (boxes, walls: 4 corners each) are half-planes n_i . p <= c_i; cylinders are
    circles. Built once per obstacle list; its Hits buffers are reused by every cast.
    """

    def __init__(self, obstacles: list[Box | Cylinder | Wall], grid: AzimuthGrid):
        polys = [o for o in obstacles if not isinstance(o, Cylinder)]
        circles = [o for o in obstacles if isinstance(o, Cylinder)]
        corners = [footprint_polygon(o) for o in polys]  # counter-clockwise (geometry.py)
        self.vertices = np.array(corners, dtype=float).reshape(len(polys), 4, 2)
        edges = np.roll(self.vertices, -1, axis=1) - self.vertices
        self.normals = np.ascontiguousarray(np.stack([edges[..., 1], -edges[..., 0]], axis=-1))
        self.offsets = (self.normals[..., 0] * self.vertices[..., 0]  # outward; each product
                        + self.normals[..., 1] * self.vertices[..., 1])  # rounded: numerics
        self.centres = np.array([o.center for o in circles], dtype=float).reshape(-1, 2)
        self.radii = np.array([o.radius for o in circles], dtype=float)
        self.grid = grid
        n = len(obstacles)
        heights = [o.height for o in polys] + [o.height for o in circles]
        self._hits = Hits(
            first=np.zeros(n, np.int64), count=np.zeros(n, np.int64),
            offset=np.zeros(n, np.int64), height=np.array(heights, dtype=float),
            s_near=np.zeros(n), s_far=np.zeros(n),
            s_in=np.empty(n * grid.count, np.float32), s_out=np.empty(n * grid.count, np.float32),
        )
        # numba comes with the first render (camera.py): imported here, as the kernel there.
        self._kernel = importlib.import_module("cpsnav.sensing.raycast_kernel")

    def cast(self, pose: tuple[float, float, float]) -> Hits:
        """The hits of every obstacle seen from `pose`."""
        x, y, theta = pose
        grid, h = self.grid, self._hits
        self._kernel.cast(self.vertices, self.normals, self.offsets, self.centres, self.radii,
                          x, y, theta, grid.start, grid.step, grid.directions_t,
                          h.first, h.count, h.offset, h.s_near, h.s_far, h.s_in, h.s_out)
        return h
