"""Planar footprints of the obstacles: polygons for boxes and walls, circles for cylinders."""

import math

import numpy as np

from cpsnav.config import Box, Wall


def box_corners(box: Box) -> np.ndarray:
    """The four corners (4 x 2, counter-clockwise) of a box's footprint."""
    half_l, half_w = box.size[0] / 2.0, box.size[1] / 2.0
    yaw = math.radians(box.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    x, y = float(box.center[0]), float(box.center[1])
    # rotated by yaw, in plain float64 operations (not a BLAS matmul: cpsnav.numerics)
    return np.array([[u * c - v * s + x, u * s + v * c + y]
                     for u, v in ((half_l, half_w), (-half_l, half_w), (-half_l, -half_w),
                                  (half_l, -half_w))])


def wall_corners(wall: Wall) -> np.ndarray:
    """The four corners (4 x 2, counter-clockwise) of a wall segment with its thickness."""
    start, end = np.asarray(wall.start, dtype=float), np.asarray(wall.end, dtype=float)
    delta = end - start
    dx, dy = delta
    along = delta / math.sqrt(dx * dx + dy * dy)  # not a BLAS norm: cpsnav.numerics
    normal = np.array([-along[1], along[0]]) * (wall.thickness / 2.0)
    return np.array([end + normal, start + normal, start - normal, end - normal])


def footprint_polygon(obstacle: Box | Wall) -> np.ndarray:
    """Corners of a box or wall footprint."""
    return box_corners(obstacle) if isinstance(obstacle, Box) else wall_corners(obstacle)
