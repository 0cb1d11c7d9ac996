"""Synthetic Kinect v2 depth camera on the robot (Section III A, Fig. 4-5; NOTES.md).

State: none per frame; the per-pixel geometry of the mount is computed once.
Inputs: the robot's true pose (x, y, theta), the obstacles, an optional noise source (a
numpy Generator or a NoiseBank).
Output: a float32 depth map (height x width) in metres (`render`), or the same frame in the
wire format, uint16 millimetres (`render_mm`, as `to_millimetres(render(...))`); depth is z
along the optical axis (as the Kinect reports it, not the range along the ray); invalid
pixels are 0 (no surface or outside [min_range, max_range]).
Parameters (SensorConfig): image size, intrinsics fx, fy, cx, cy, range limits, mount height
h and downward tilt. The camera sits at the robot's (x, y) (the paper takes robot and camera
frames to coincide), h above the floor, pitched down by tilt_deg; image u right, v down.

Geometry: obstacles are vertical prisms on a flat floor. Per pixel the ray with camera z = 1
is precomputed in the robot frame, with its azimuth bin (a fine grid, `azimuth_bins` over
the field of view), its horizontal norm |r_xy| (depth = s / |r_xy| for a hit at horizontal
distance s) and the exact floor depth. A frame casts the footprints in 2D for the bins they
span (s_in, s_out per bin; raycast.py) and decides per obstacle how it is drawn (layout.py;
both compiled, one call per frame for all obstacles):
- the obstacles tall enough to cover their bins' whole columns: their s per bin (the minimum
  where they overlap), taken over the image rows they can reach;
- any other (short, or seen from below the top): exactly, inside the image rectangle it can
  occupy (rows from the first that can meet its top down to the last whose floor lies beyond
  its nearest point, in forward or in horizontal distance: layout.py): near face below its
  top edge, its roof where the ray comes down onto it; the rectangle's rows that descend too
  steeply to pass over the face anywhere take the face only, the others test for the roof
  and for rays passing over.
One compiled pass over the pixels (kernel.py) then composes each row (the floor depth, the
minimum with the obstacles), adds the noise, tests the range and writes metres or
millimetres. Any surface a pixel sees is nearer than its floor, so the floor bounds which
bottom rows are 0 whatever they show (the floor nearer than min_range by more than the noise
source's largest normal can lift it): the pass skips them.
The azimuth grid is the only approximation: a pixel takes its bin centre's hit distance (with
4096 bins over about 102 degrees: vertical edges within half a bin, 0.012 degrees; a face's
depth within tan(azimuth) * step / 2 relative, at most about 2.7e-4 at the image corners).
A camera reuses scratch buffers (the cast's, the per-bin s): one instance must not render
from two threads at once.
"""

import functools
import importlib
import math
from collections.abc import Sequence

import cv2
import numpy as np

from cpsnav.config import Box, Cylinder, SensorConfig, Wall
from cpsnav.errors import ConfigError
from cpsnav.numerics import libm
from cpsnav.sensing.noise import NoiseBank, axial_sigma, standard_normals, standard_normals_bound
from cpsnav.sensing.raycast import AzimuthGrid, FootprintSet

Obstacle = Box | Cylinder | Wall
MM_PER_M = 1000.0
NO_NORMALS = np.empty(0, np.float32)  # no noise (read-only, as a NoiseBank's windows)
NO_NORMALS.flags.writeable = False


class DepthCamera:
    """Kinect v2 depth renderer for one mount; `render` gives one frame."""

    def __init__(self, config: SensorConfig, azimuth_bins: int = 4096):
        if azimuth_bins < 16:
            raise ConfigError(f"azimuth_bins must be >= 16 (value: {azimuth_bins})")
        self.config = config
        h, w = config.height, config.width
        phi = math.radians(config.tilt_deg)
        a = (np.arange(w) - config.cx) / config.fx  # camera x (right) per unit z
        b = (np.arange(h) - config.cy) / config.fy  # camera y (down) per unit z
        # The ray of each pixel in the robot frame (x forward, y left, z up), camera z = 1.
        rx = (math.cos(phi) - b * math.sin(phi))[:, None]
        ry = -a[None, :]
        rz = -(b * math.cos(phi) + math.sin(phi))  # per row
        if rx.min() <= 0:
            raise ConfigError(
                f"sensor.tilt_deg: the renderer needs every pixel ray to point forward; "
                f"the lowest row looks behind the robot (value: {config.tilt_deg}, allowed: "
                f"< {math.degrees(math.atan(1 / b.max())):.1f} for these intrinsics)"
            )
        hnorm = np.sqrt(rx * rx + ry * ry)
        self._inv_hnorm = (1.0 / hnorm).astype(np.float32)
        with np.errstate(divide="ignore"):
            floor_row = np.where(rz < 0, config.mount_height / -rz, np.inf)  # z_floor = h / -r_z
        self._floor = np.repeat(floor_row[:, None], w, axis=1).astype(np.float32)
        cap = np.float32(2.0 * config.max_range)  # finite stand-in for "no surface"
        self._floor_capped = np.minimum(floor_row.astype(np.float32), cap)  # per row
        self._inv_rz = 1.0 / np.where(rz != 0, rz, -1e-12)  # a horizontal ray counts as down
        # the C library's atan2 and tan (not numpy's, which are SIMD code on some CPUs and
        # differ in the last bit there: cpsnav.numerics); set-up only: a camera is built in
        # about 31 ms instead of 13
        azimuth = libm(math.atan2, np.broadcast_to(ry, hnorm.shape),
                       np.broadcast_to(rx, hnorm.shape))
        self._grid = AzimuthGrid.spanning(float(azimuth.min()), float(azimuth.max()), azimuth_bins)
        self._bin = self._grid.index(azimuth).astype(np.int32)
        tan_el = rz[:, None] / hnorm
        self._tan_el_max = float(tan_el.max())
        # The exact path's rows (layout.py): each row's slope per metre forward, negated
        # (rising in v); a pixel's forward distance is its bin centre's within
        # tan(azimuth) * step / 2 relative: a margin of a whole step, and 1e-5 for rounding.
        self._neg_slope = -rz / rx[:, 0]
        # |tan| is largest at an end of the azimuths (all within (-pi/2, pi/2): rx > 0)
        tan_max = max(abs(math.tan(float(azimuth.min()))), abs(math.tan(float(azimuth.max()))))
        self._forward_margin = tan_max * self._grid.step + 1e-5
        self._cos_bins = np.ascontiguousarray(self._grid.directions_t[0])
        # The same in horizontal distances (all monotone in v): steepest ray, farthest floor.
        self._row_min_tan = -tan_el.min(axis=1)  # negated: rising in v
        self._column_tan_el = -np.ascontiguousarray(tan_el.T)  # per column, rising in v
        floor_s = self._floor * hnorm  # the floor's horizontal distance per pixel
        self._row_max_floor_s = -floor_s.max(axis=1)  # negated: rising in v
        self._column_floor_s = -np.ascontiguousarray(floor_s.T)  # per column, rising in v
        self._rows_up = int(np.count_nonzero(rz > 0))  # upward rays: the first rows
        # Bins rise right to left along each row; lines of equal azimuth are straight in the
        # image (vertical world lines), so a bin range's columns are widest at the end rows.
        self._bin_rtl = np.ascontiguousarray(self._bin[:, ::-1])
        # A row's columns whose bin is at least B: u <= cx - fx r_x tan(the lower edge of
        # B) (layout.py's spans: within a column of it, as they take it). One array (cx,
        # fx r_x per row, the tangents per bin edge): a compiled call takes an array faster
        # than a tuple.
        edges = self._grid.start + (np.arange(azimuth_bins + 1) - 0.5) * self._grid.step
        self._columns_of = np.concatenate([[config.cx], config.fx * rx[:, 0],
                                           libm(math.tan, edges)])
        self._lo = np.nextafter(np.float32(config.min_range), np.float32(0))  # keep min_range
        self._hi = np.float32(config.max_range)
        self._column_s = np.full(azimuth_bins, np.inf, dtype=np.float32)
        self._dead: dict[float, int] = {}  # per noise bound
        self._cache: tuple[tuple[Obstacle, ...], FootprintSet] | None = None
        # The floor alone, as a render without obstacles and noise gives it (no arithmetic:
        # the range test of the capped floor): a camera that never renders (the guidance's)
        # never loads the compiled modules (numba: about 110 MiB and 0.5 s per process).
        floor = self._floor_capped
        ground_row = np.where((self._lo < floor) & (floor <= self._hi), floor, np.float32(0))
        self._ground = np.repeat(ground_row[:, None], w, axis=1)

    @property
    def shape(self) -> tuple[int, int]:
        return self.config.height, self.config.width

    def load_compiled(self) -> None:
        """Load the compiled millimetre render now (numba: about 0.5 s in a process, the
        first time; compiled once per checkout), not in the first frame: a node that renders
        calls it when it is built, so that its steps' times are the frames' own."""
        self._render_into(np.empty(self.shape, np.uint16), (0.0, 0.0, 0.0), [], None)

    def ground_depth(self) -> np.ndarray:
        """The ground-only depth map of this mount (Fig. 5a), range-limited, noise-free."""
        return self._ground.copy()

    def floor_depth(self) -> np.ndarray:
        """The exact floor depth per pixel before range limits (inf: the ray misses it)."""
        return self._floor.copy()

    def render(
        self,
        pose: tuple[float, float, float],
        obstacles: Sequence[Obstacle],
        rng: np.random.Generator | NoiseBank | None = None,
    ) -> np.ndarray:
        """One depth frame (float32 metres, 0 = invalid) at `pose` among `obstacles`.

        Axial noise when `config.noise` is on and `rng` is given: a Generator draws fresh
        normals per frame (inverse-CDF lookup, noise.py); a NoiseBank (pre-drawn from its
        Generator, a random window per frame) is faster. `rng=None`: no noise.
        """
        return self._render_into(np.empty(self.shape, np.float32), pose, obstacles, rng)

    def render_mm(
        self,
        pose: tuple[float, float, float],
        obstacles: Sequence[Obstacle],
        rng: np.random.Generator | NoiseBank | None = None,
    ) -> np.ndarray:
        """`to_millimetres(render(...))`: the frame in the wire format (uint16 millimetres),
        converted in the same pass."""
        return self._render_into(np.empty(self.shape, np.uint16), pose, obstacles, rng)

    def _render_into(
        self,
        out: np.ndarray,
        pose: tuple[float, float, float],
        obstacles: Sequence[Obstacle],
        rng: np.random.Generator | NoiseBank | None,
    ) -> np.ndarray:
        """`render` into `out` (float32: metres, uint16: millimetres); returns it."""
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        hits = self._footprints(obstacles).cast(pose)
        col = self._column_s  # inf outside the column-covering obstacles' bins
        kernel, layout = _compiled()
        v_full, blocks, rise, spans = layout.layout(
            hits.first, hits.count, hits.offset, hits.height, hits.s_near, hits.s_far,
            hits.s_in, hits.s_out, self._cos_bins, self.config.mount_height,
            self._tan_el_max, self._forward_margin, self._neg_slope, self._row_min_tan,
            self._row_max_floor_s, self._column_tan_el, self._column_floor_s, self._bin_rtl,
            self._columns_of, col)
        normals, bound = NO_NORMALS, 0.0  # bound: the largest |normal| the source can give
        if rng is not None and self.config.noise:
            n = out.size
            if isinstance(rng, NoiseBank):
                normals, bound = rng.normals(n), rng.bound
            else:
                normals, bound = standard_normals(rng, n), standard_normals_bound()
                normals.flags.writeable = False  # one compiled kernel for both kinds
        frame = kernel.render_metres if out.dtype == np.float32 else kernel.render_millimetres
        frame(out, self._dead_row(bound), self._floor_capped, self._inv_hnorm, self._bin, col,
              v_full, blocks, rise, spans, hits.s_in, hits.s_out, self._inv_rz, self._rows_up,
              normals, self._lo, self._hi)
        return out

    # --- composition --------------------------------------------------------------------

    def _footprints(self, obstacles: Sequence[Obstacle]) -> FootprintSet:
        """World-frame footprints, cached while the same (immutable) obstacles come in."""
        key, prepared = self._cache or ((), None)
        same = prepared is not None and len(key) == len(obstacles) and all(
            a is b for a, b in zip(key, obstacles, strict=True)
        )
        if not same:
            key, prepared = tuple(obstacles), FootprintSet(list(obstacles), self._grid)
            self._cache = (key, prepared)
        return prepared

    def _dead_row(self, bound: float) -> int:
        """Rows [result, height) show 0 whatever surface they see, for noise up to `bound`
        sigma: any surface a pixel sees is nearer than its floor, and z + sigma_z(z) * bound
        rises with z, so the floor's bound holds (with 0.1 mm)."""
        if bound not in self._dead:
            floor = self._floor_capped.astype(float)  # per row, falling; finite
            reach = floor + axial_sigma(floor) * bound
            self._dead[bound] = int(np.searchsorted(-reach, -(float(self._lo) - 1e-4)))
        return self._dead[bound]


def to_millimetres(depth: np.ndarray) -> np.ndarray:
    """A float32 depth image in metres to the sensor's wire format: uint16 millimetres,
    rint(depth * 1000) (float32 product, ties to even), saturated to [0, 65535]; 0 stays 0."""
    if depth.ndim != 2 or depth.dtype != np.float32:
        raise ValueError(f"to_millimetres takes a 2D float32 image ({depth.dtype}, {depth.shape})")
    return cv2.multiply(depth, MM_PER_M, dtype=cv2.CV_16U)


def from_millimetres(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres back to float32 metres."""
    return depth_mm.astype(np.float32) * np.float32(1.0 / MM_PER_M)


@functools.cache
def _compiled():
    """The compiled modules (kernel.py, layout.py; raycast_kernel.py comes with the first
    FootprintSet), imported at the first render: numba is loaded only by a process that
    renders."""
    return (importlib.import_module("cpsnav.sensing.kernel"),
            importlib.import_module("cpsnav.sensing.layout"))
