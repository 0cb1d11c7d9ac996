"""Synthetic Kinect v2 depth camera on the robot (Section III A, Fig. 4-5; NOTES.md).

State: none per frame; the per-pixel geometry of the mount (and the floor's noise sigma_z) is
computed once.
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
span (s_in, s_out per bin) and composes the per-pixel minimum of floor and obstacles:
- the obstacles tall enough to cover their bins' whole columns: their s per bin (the minimum
  where they overlap), one gather over the image rows they can reach;
- any other (short, or seen from below the top): exactly, inside the image rectangle it can
  occupy (rows down to the last whose floor, in its outer column, lies beyond the obstacle's
  nearest point): near face below its top edge, its roof where the ray comes down onto it;
  the rectangle's rows that descend too steeply to pass over the face anywhere take the face
  in one gather, only the others test for the roof and for rays passing over.
Rows whose floor ends before the nearest obstacle show only the floor: they take the floor
depth, and its sigma_z for the noise, straight from the mount's precomputed maps. Any surface
a pixel sees is nearer than its floor, so the floor also bounds where the range test can
change a pixel (it runs only there) and which bottom rows are 0 whatever they show (the floor
nearer than min_range by more than the noise source's largest normal can lift it).
The azimuth grid is the only approximation: a pixel takes its bin centre's hit distance (with
4096 bins over about 102 degrees: vertical edges within half a bin, 0.012 degrees; a face's
depth within tan(azimuth) * step / 2 relative, at most about 2.7e-4 at the image corners).
A camera reuses scratch buffers: one instance must not render from two threads at once.
"""

import math
from collections.abc import Sequence

import cv2
import numpy as np

from cpsnav.config import Box, Cylinder, SensorConfig, Wall
from cpsnav.errors import ConfigError
from cpsnav.sensing.noise import (
    NoiseBank,
    add_axial_noise,
    axial_sigma,
    axial_sigma_map,
    standard_normals,
    standard_normals_bound,
)
from cpsnav.sensing.raycast import AzimuthGrid, FootprintSet, Hits

Obstacle = Box | Cylinder | Wall
MM_PER_M = 1000.0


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
        self._rz = rz
        hnorm = np.sqrt(rx * rx + ry * ry)
        self._inv_hnorm = (1.0 / hnorm).astype(np.float32)
        with np.errstate(divide="ignore"):
            floor_row = np.where(rz < 0, config.mount_height / -rz, np.inf)  # z_floor = h / -r_z
        self._floor = np.repeat(floor_row[:, None], w, axis=1).astype(np.float32)
        cap = np.float32(2.0 * config.max_range)  # finite stand-in for "no surface"
        self._floor_capped = np.minimum(self._floor, cap)
        self._floor_sigma = axial_sigma_map(self._floor_capped, np.empty_like(self._floor_capped))
        self._inv_rz = 1.0 / np.where(rz != 0, rz, -1e-12)  # a horizontal ray counts as down
        azimuth = np.arctan2(np.broadcast_to(ry, hnorm.shape), np.broadcast_to(rx, hnorm.shape))
        self._grid = AzimuthGrid.spanning(float(azimuth.min()), float(azimuth.max()), azimuth_bins)
        self._bin = self._grid.index(azimuth)
        tan_el = rz[:, None] / hnorm
        self._tan_el_max = float(tan_el.max())
        # Per row bounds for the exact path (both monotone in v): steepest ray, farthest floor.
        self._row_min_tan = tan_el.min(axis=1)
        self._column_tan_el = -np.ascontiguousarray(tan_el.T)  # per column, rising in v
        floor_s = self._floor * hnorm  # the floor's horizontal distance per pixel
        self._row_max_floor_s = floor_s.max(axis=1)
        self._column_floor_s = -np.ascontiguousarray(floor_s.T)  # per column, rising in v
        self._rows_up = int(np.count_nonzero(rz > 0))  # upward rays: the first rows
        # Bins rise right to left along each row; lines of equal azimuth are straight in the
        # image (vertical world lines), so a bin range's columns are widest at the end rows.
        self._bin_rtl = np.ascontiguousarray(self._bin[:, ::-1])
        lo = np.nextafter(np.float32(config.min_range), np.float32(0))  # keep z == min_range
        self._lo, self._hi = float(lo), float(np.float32(config.max_range))
        self._ground = self._apply_range(self._floor_capped.copy())
        self._column_s = np.full(azimuth_bins, np.inf, dtype=np.float32)
        self._flat = tuple(np.empty(h * w, np.float32) for _ in range(3))  # scratch
        self._metres = np.empty((h, w), np.float32)  # render_mm's frame before conversion
        self._column_in = np.full(azimuth_bins, np.inf, dtype=np.float32)
        self._column_out = np.full(azimuth_bins, -np.inf, dtype=np.float32)
        self._cache: tuple[tuple[Obstacle, ...], FootprintSet] = ((), FootprintSet([]))
        self._limits: dict[float, tuple[int, int, int]] = {}  # per noise bound

    @property
    def shape(self) -> tuple[int, int]:
        return self.config.height, self.config.width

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
        its metres composed in a scratch buffer."""
        return to_millimetres(self._render_into(self._metres, pose, obstacles, rng))

    def _render_into(
        self,
        depth: np.ndarray,
        pose: tuple[float, float, float],
        obstacles: Sequence[Obstacle],
        rng: np.random.Generator | NoiseBank | None,
    ) -> np.ndarray:
        """`render` into the float32 image `depth`; returns it."""
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        hits = self._footprints(obstacles).cast(pose, self._grid)
        full, exact = [], []
        for h in hits:
            if self._covers_columns(h):
                full.append(h)
            elif (block := self._exact_block(h)) is not None:
                exact.append((h, block))
        # Rows [v1, height) show only the floor: below every obstacle's rows.
        v_full = self._last_row_reaching(min(h.s_near for h in full)) if full else 0
        v1 = max([v_full, *(block[0].stop for _, block in exact)])
        self._full_columns(full, v_full, depth[:v1])
        for h, block in exact:
            self._draw_exact(depth, h, block)
        noisy = rng is not None and self.config.noise
        bound = 0.0  # the largest |normal| the noise source can give
        if noisy:
            bound = rng.bound if isinstance(rng, NoiseBank) else standard_normals_bound()
        # Rows [dead, height) are invalid whatever they show: left out of the noise and range.
        far, near, dead = self._row_limits(bound)
        depth[dead:] = 0.0
        v1 = min(v1, dead)
        top, floor_rows = depth[:v1], slice(v1, dead)
        if not noisy:
            np.copyto(depth[floor_rows], self._floor_capped[floor_rows])
            return self._apply_range_rows(depth, v1, (far, near, dead))
        n = depth.size
        normals = rng.normals(n) if isinstance(rng, NoiseBank) else standard_normals(rng, n)
        normals = normals.reshape(depth.shape)
        scratch = self._flat[0].reshape(depth.shape)
        if v1 > 0:
            add_axial_noise(top, normals[:v1], scratch[:v1])
        if v1 < dead:  # the floor's sigma_z is the mount's: computed once
            add_axial_noise(
                self._floor_capped[floor_rows], normals[floor_rows], scratch[floor_rows],
                sigma=self._floor_sigma[floor_rows], out=depth[floor_rows],
            )
        return self._apply_range_rows(depth, v1, (far, near, dead))

    # --- composition --------------------------------------------------------------------

    def _footprints(self, obstacles: Sequence[Obstacle]) -> FootprintSet:
        """World-frame footprints, cached while the same (immutable) obstacles come in."""
        key, prepared = self._cache
        same = len(key) == len(obstacles) and all(
            a is b for a, b in zip(key, obstacles, strict=True)
        )
        if not same:
            key, prepared = tuple(obstacles), FootprintSet(list(obstacles))
            self._cache = (key, prepared)
        return prepared

    def _covers_columns(self, hits: Hits) -> bool:
        """True if every pixel of the obstacle's bins meets its near face below the top."""
        s = hits.s_near if self._tan_el_max <= 0 else hits.s_far  # the worst case of s_in
        return hits.height - self.config.mount_height >= self._tan_el_max * s

    def _full_columns(self, full: list[Hits], v1: int, top: np.ndarray) -> None:
        """Floor and the column-covering obstacles into `top`, the image's first rows:
        depth = min(floor, s(bin) / |r_xy|), one gather over the rows [0, v1) they can reach
        (whole rows: a contiguous index block, which np.take does not copy)."""
        np.copyto(top[v1:], self._floor_capped[v1 : len(top)])
        if v1 == 0:
            return
        col = self._column_s  # inf outside the bins being drawn
        for hits in full:
            seg = col[hits.first : hits.first + len(hits.s_in)]
            np.minimum(seg, hits.s_in, out=seg)
        z = self._flat[0][: v1 * self.config.width].reshape(v1, self.config.width)
        np.take(col, self._bin[:v1], out=z, mode="clip")  # bins are in range (rows: contiguous)
        col.fill(np.inf)
        cv2.multiply(z, self._inv_hnorm[:v1], dst=z)
        cv2.min(z, self._floor_capped[:v1], dst=top[:v1])

    def _columns(self, b0: int, b1: int, v0: int, v1: int) -> tuple[int, int]:
        """Columns [u0, u1) holding every pixel of rows [v0, v1) whose bin is in [b0, b1)."""
        w = self.config.width
        ends = [(np.searchsorted(self._bin_rtl[r], b0), np.searchsorted(self._bin_rtl[r], b1))
                for r in (v0, v1 - 1)]
        u0 = max(w - max(j1 for _, j1 in ends) - 1, 0)
        u1 = min(w - min(j0 for j0, _ in ends) + 1, w)
        return u0, u1

    def _row_limits(self, bound: float) -> tuple[int, int, int]:
        """(far, near, dead) for noise up to `bound` sigma: rows [0, far) may see beyond
        max_range; floor rows from `near` on may come below min_range; rows [dead, height)
        show 0 whatever surface they see. Any surface a pixel sees is nearer than its floor,
        and z +- sigma_z(z) * bound rises with z, so the floor's bounds hold (with 0.1 mm)."""
        if bound not in self._limits:
            floor = self._floor_capped[:, 0].astype(float)  # per row, falling; finite
            spread = axial_sigma(floor) * bound
            self._limits[bound] = (
                int(np.searchsorted(-(floor + spread), -(self._hi - 1e-4))),
                int(np.searchsorted(-(floor - spread), -(self._lo + 1e-4))),
                int(np.searchsorted(-(floor + spread), -(self._lo - 1e-4))),
            )
        return self._limits[bound]

    def _last_row_reaching(self, s: float) -> int:
        """Rows [0, result) have a pixel whose floor lies beyond horizontal distance s."""
        return int(np.searchsorted(-self._row_max_floor_s, -s, side="right"))

    def _exact_block(self, hits: Hits) -> tuple[slice, slice] | None:
        """The image rectangle an obstacle drawn exactly can occupy (None: nowhere)."""
        rise = hits.height - self.config.mount_height  # top edge relative to the camera
        s_near, s_far = hits.s_near, hits.s_far
        # Rows: from the steepest ray that can still pass above the base and meet the top ...
        tan_hi = rise / s_far if rise < 0 else rise / max(s_near, 1e-9)
        v0 = int(np.searchsorted(-self._row_min_tan, -tan_hi, side="left"))
        # ... to the last row whose floor reaches beyond the obstacle's nearest point ...
        v1 = self._last_row_reaching(s_near)
        if v0 >= v1:
            return None
        u0, u1 = self._columns(hits.first, hits.first + len(hits.s_in), v0, v1)
        if u0 >= u1:
            return None
        # ... in the obstacle's columns, whose farthest floor is at the outer one (the margin
        # covers float32 rounding: a pixel left out shows the floor either way).
        reach = -s_near * (1 - 1e-6)
        v1 = int(max(np.searchsorted(self._column_floor_s[u], reach) for u in (u0, u1 - 1)))
        return (slice(v0, v1), slice(u0, u1)) if v0 < v1 else None

    def _draw_exact(self, depth: np.ndarray, hits: Hits, block: tuple[slice, slice]) -> None:
        """Min an obstacle into `depth` pixel-exactly inside its `block` (_exact_block)."""
        rise = hits.height - self.config.mount_height
        (v0, v1), (u0, u1) = (block[0].start, block[0].stop), (block[1].start, block[1].stop)
        b0, b1 = hits.first, hits.first + len(hits.s_in)
        # Rows [v_face, v1) descend steeply enough to meet the near face below its top at any
        # of the obstacle's distances (tan(elevation) <= rise / s_near, with a margin far
        # beyond float32 rounding; steepest where |r_xy| is smallest): the face, nothing else.
        if rise >= 0:
            steep = 0.0  # any downward ray meets the face below its top
        elif hits.s_near > 0:
            steep = rise / hits.s_near * (1 + 1e-4)
        else:  # camera inside: no such rows
            steep = -math.inf
        v_face = max(np.searchsorted(self._column_tan_el[u], -steep) for u in (u0, u1 - 1))
        v_face = int(min(max(v_face, v0), v1))
        self._column_in[b0:b1] = hits.s_in
        if v_face < v1:
            face = (slice(v_face, v1), block[1])
            z = self._flat[0][: (v1 - v_face) * (u1 - u0)].reshape(v1 - v_face, u1 - u0)
            np.take(self._column_in, self._bin[face], out=z, mode="clip")  # bins are in range
            cv2.multiply(z, self._inv_hnorm[face], dst=z)  # depth = s / |r_xy|
            cv2.min(depth[face], z, dst=depth[face])
        if v0 < v_face:
            self._draw_face_and_roof(depth, hits, (slice(v0, v_face), block[1]))
        self._column_in[b0:b1] = np.inf

    def _draw_face_and_roof(self, depth: np.ndarray, hits: Hits, block: tuple[slice, slice]
                            ) -> None:
        """The exact path's rows where a ray may meet the roof or pass over the obstacle
        (`_column_in` holds the obstacle's s_in)."""
        rise = hits.height - self.config.mount_height
        v0, v1 = block[0].start, block[0].stop
        b0, b1 = hits.first, hits.first + len(hits.s_in)
        shape = (v1 - v0, block[1].stop - block[1].start)
        col_in, col_out = self._column_in, self._column_out
        col_out[b0:b1] = hits.s_out
        z_in, z_out, roof = (buf[: shape[0] * shape[1]].reshape(shape) for buf in self._flat)
        for col, z in ((col_in, z_in), (col_out, z_out)):
            np.take(col, self._bin[block], out=z, mode="clip")  # bins are in range
            cv2.multiply(z, self._inv_hnorm[block], dst=z)  # depth = s / |r_xy|
        col_out[b0:b1] = -np.inf
        z_top = (rise * self._inv_rz[v0:v1, None]).astype(np.float32)  # the ray at top height
        n_up = min(max(self._rows_up - v0, 0), v1 - v0)  # upward rows come first
        up, dn = slice(0, n_up), slice(n_up, None)
        # upward rays: the near face, if they reach it below the top
        np.copyto(z_in[up], np.inf, where=z_in[up] > z_top[up])
        if n_up < shape[0]:
            # downward rays: the near face, or the roof if they come down onto it; inf where
            # they pass over the far edge (z_top > z_out: a penalty of inf, else 0, added)
            cand, roof_dn = z_in[dn], roof[dn]
            np.copyto(roof_dn, z_top[dn])
            cv2.max(cand, roof_dn, dst=cand)
            over = cv2.subtract(roof_dn, z_out[dn], dst=z_out[dn])
            cv2.threshold(over, 0.0, np.inf, cv2.THRESH_BINARY, dst=over)
            cv2.add(cand, over, dst=cand)
        target = depth[block]
        cv2.min(target, z_in, dst=target)

    def _apply_range_rows(self, depth: np.ndarray, v1: int, limits: tuple[int, int, int]
                          ) -> np.ndarray:
        """_apply_range, in the rows where it can change a pixel: beyond max_range only in
        rows [0, far); below min_range among the obstacles' rows [0, v1) and the floor's from
        `near` (rows [v1, near) show only the floor, within range)."""
        far, near, dead = limits
        far = min(far, dead)
        if far > 0:
            cv2.threshold(depth[:far], self._hi, 0.0, cv2.THRESH_TOZERO_INV, dst=depth[:far])
        for rows in ((slice(0, dead),) if near <= v1 else (slice(0, v1), slice(near, dead))):
            if rows.start < rows.stop:
                cv2.threshold(depth[rows], self._lo, 0.0, cv2.THRESH_TOZERO, dst=depth[rows])
        return depth

    def _apply_range(self, depth: np.ndarray) -> np.ndarray:
        """Zero every pixel outside [min_range, max_range] (the Kinect's invalid value)."""
        cv2.threshold(depth, self._hi, 0.0, cv2.THRESH_TOZERO_INV, dst=depth)
        cv2.threshold(depth, self._lo, 0.0, cv2.THRESH_TOZERO, dst=depth)
        return depth


def to_millimetres(depth: np.ndarray) -> np.ndarray:
    """A float32 depth image in metres to the sensor's wire format: uint16 millimetres,
    rint(depth * 1000) (float32 product, ties to even), saturated to [0, 65535]; 0 stays 0."""
    if depth.ndim != 2 or depth.dtype != np.float32:
        raise ValueError(f"to_millimetres takes a 2D float32 image ({depth.dtype}, {depth.shape})")
    return cv2.multiply(depth, MM_PER_M, dtype=cv2.CV_16U)


def from_millimetres(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres back to float32 metres."""
    return depth_mm.astype(np.float32) * np.float32(1.0 / MM_PER_M)
