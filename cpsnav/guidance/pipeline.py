"""Vision guidance: depth frame -> (v_d, omega_d), Section III.

State: none (pure: no clock, no randomness, no memory between frames).
Input: a depth frame of the camera (z along the optical axis, 0 = invalid): float32 metres
(`step`) or the sensor's uint16 millimetres (`step_mm`, the same result as `step` on
`from_millimetres` of it, bit for bit).
Output: GuidanceOutput with v_d (m/s), w_d (rad/s, > 0 turns left) and the intermediate
values: x_c, the facing-obstacle flag, the centre depth, the input of (4), the passage test.
Parameters: GuidanceConfig; the camera (ground map, intrinsics); the robot width.

Steps: ground subtraction and threshold segmentation in the ROI (centre part of the lower
half; a valid depth where the floor lies beyond max_range is an obstacle too); x_c by (11);
facing test: median depth of the obstacle mask over a window at the ROI centre (> 0: obstacle
there) -> (2); otherwise the passage test on the ROI centre row: free width >= robot width +
margin -> (3), else (2). No obstacle pixel -> w_d = 0. v_d by (4) from a depth (as reported:
camera z) chosen by guidance.speed_input: "obstacle" (ours, the default): the speed_percentile-th
percentile (np.percentile, method "lower": a depth some pixel reported) of the depths of all
obstacle pixels of the ROI; "centre" (the paper's): the centre depth of the facing test, the top
of the fuzzy input range when that finds no obstacle. Open space: the top of the input range.
On millimetres, the mask comes from the readings (segmentation.py) and only an ROI holding an
obstacle pixel is converted to metres.

Reach with the default mount (0.45 m, tilt 30 deg): the ROI's top row meets the floor 0.75 m
ahead, so a face enters the ROI at about 0.70 m (with the 5 cm threshold); the centre row
meets the floor 0.42 m ahead, and the facing test fires only for a face 0.36-0.38 m ahead
(nearer than that the Kinect reports 0: below min_range). The "obstacle" input (10th
percentile) is about 1.17 d for a face d ahead: 0.82 m as the face enters the ROI, and in the
Near shoulder of (4) (z <= 0.75 m: v_d = fuzzy_speed(0.75) = 0.049 m/s) once it is nearer than
0.64 m; so with an obstacle in the ROI v_d stays within 0.049-0.061 m/s.
"""

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from cpsnav.config import GuidanceConfig
from cpsnav.errors import ConfigError
from cpsnav.guidance.fuzzy import INPUT_MAX, fuzzy_speed
from cpsnav.guidance.laws import facing_law, free_gap_width, open_law
from cpsnav.guidance.segmentation import (
    Roi,
    obstacle_bounds_mm,
    obstacle_mask,
    obstacle_mask_mm,
    weighted_centroid,
)
from cpsnav.sensing import DepthCamera, from_millimetres

Law = Literal["none", "facing", "passage", "narrow"]


@dataclass(frozen=True)
class GuidanceOutput:
    v_d: float  # m/s, (4)
    w_d: float  # rad/s, (2) or (3); > 0 turns left
    x_c: float  # centroid (11), ROI half-widths; > 0: obstacle mass to the right; 0 if none
    facing_obstacle: bool
    centre_depth: float | None  # median obstacle depth at the ROI centre; None: open space
    speed_depth: float  # the input of (4), metres (camera z); INPUT_MAX in open space
    passage_ok: bool | None  # None when not tested (facing an obstacle, or no obstacle)
    gap_width_m: float | None  # free width at the ROI centre row (inf: unbounded)
    obstacle_pixels: int
    law: Law  # which law gave w_d: none, facing (2), passage (3), narrow (2)


class Guidance:
    """The guidance of Section III for one camera mount and robot."""

    def __init__(self, config: GuidanceConfig, camera: DepthCamera, robot_width: float):
        if not robot_width > 0:
            raise ConfigError(f"robot_width must be > 0 m (value: {robot_width!r})")
        self.config = config
        self.camera = camera
        self.required_width = robot_width + config.passage_margin_m
        cam = camera.config
        self.roi = Roi.centre_of_lower_half(cam.height, cam.width, config.roi_width_fraction)
        k = config.center_window_px
        if k > min(self.roi.height, self.roi.width):
            raise ConfigError(
                f"guidance.center_window_px must fit the ROI "
                f"(value: {k}, allowed: 1..{min(self.roi.height, self.roi.width)})"
            )
        rows, cols = self.roi.slices
        self._ground = np.ascontiguousarray(camera.ground_depth()[rows, cols])
        # Where the floor lies beyond max_range, any valid depth is an obstacle; where it is
        # nearer than min_range, a valid depth is farther than the floor (noise), never one.
        beyond = camera.floor_depth()[rows, cols] > cam.max_range
        self._floor_beyond = np.where(beyond, 255, 0).astype(np.uint8)
        self._bounds_mm = obstacle_bounds_mm(
            self._ground, self._floor_beyond, config.ground_threshold_m
        )
        r, c = self.roi.centre
        self._window = (slice(r - (k - 1) // 2, r + k // 2 + 1), slice(c - (k - 1) // 2,
                                                                        c + k // 2 + 1))
        self._tie = 1.0 if config.tie_break_turn == "left" else -1.0
        self._open = GuidanceOutput(
            v_d=fuzzy_speed(INPUT_MAX), w_d=0.0, x_c=0.0, facing_obstacle=False,  # (4)
            centre_depth=None, speed_depth=INPUT_MAX, passage_ok=None, gap_width_m=None,
            obstacle_pixels=0, law="none",
        )

    def step(self, depth: np.ndarray) -> GuidanceOutput:
        """Guidance commands for one depth frame (float32 metres)."""
        roi = np.asarray(self._roi_of(depth), dtype=np.float32)
        mask = obstacle_mask(roi, self._ground, self._floor_beyond, self.config.ground_threshold_m)
        pixels = cv2.countNonZero(mask)
        return self._steer(roi, mask, pixels) if pixels else self._open

    def step_mm(self, depth_mm: np.ndarray) -> GuidanceOutput:
        """Guidance commands for one depth frame (uint16 millimetres): `step` of its metres."""
        roi_mm = self._roi_of(depth_mm)
        mask = obstacle_mask_mm(roi_mm, self._bounds_mm)
        pixels = cv2.countNonZero(mask)
        return self._steer(from_millimetres(roi_mm), mask, pixels) if pixels else self._open

    def _roi_of(self, depth: np.ndarray) -> np.ndarray:
        cam = self.camera.config
        if depth.shape != (cam.height, cam.width):
            raise ValueError(
                f"depth frame must be {cam.height} x {cam.width} (got {depth.shape})"
            )
        return depth[self.roi.slices]

    def _steer(self, roi: np.ndarray, mask: np.ndarray, pixels: int) -> GuidanceOutput:
        """The laws for an ROI (float32 metres) whose mask holds `pixels` > 0 obstacle pixels."""
        cfg, cam = self.config, self.camera.config
        x_c = weighted_centroid(roi, mask, cfg.centroid_scale)
        window = np.where(mask[self._window] > 0, roi[self._window], 0.0)
        centre_depth = float(np.median(window))
        speed_depth = self._speed_depth(roi, mask, centre_depth)
        v_d = fuzzy_speed(speed_depth)  # (4)
        if centre_depth > 0:  # facing an obstacle (Fig. 6a)
            return GuidanceOutput(
                v_d=v_d, w_d=facing_law(x_c, cfg.kappa1, self._tie), x_c=x_c,
                facing_obstacle=True, centre_depth=centre_depth, speed_depth=speed_depth,
                passage_ok=None, gap_width_m=None, obstacle_pixels=pixels, law="facing",
            )
        r, c = self.roi.centre
        gap = free_gap_width(mask[r], roi[r], c, self.roi.left, cam.fx, cam.cx)
        ok = gap >= self.required_width
        w_d = open_law(x_c, cfg.kappa2) if ok else facing_law(x_c, cfg.kappa1, self._tie)
        return GuidanceOutput(
            v_d=v_d, w_d=w_d, x_c=x_c, facing_obstacle=False, centre_depth=None,
            speed_depth=speed_depth, passage_ok=ok, gap_width_m=gap, obstacle_pixels=pixels,
            law="passage" if ok else "narrow",
        )

    def _speed_depth(self, roi: np.ndarray, mask: np.ndarray, centre_depth: float) -> float:
        """The input of (4): see guidance.speed_input (the mask holds an obstacle pixel)."""
        if self.config.speed_input == "centre":
            return centre_depth if centre_depth > 0 else INPUT_MAX
        depths = roi[mask > 0]  # ours: the nearest part of the obstacle sets the speed
        return float(np.percentile(depths, self.config.speed_percentile, method="lower"))
