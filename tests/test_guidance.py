"""Vision guidance: segmentation, centroid sign, laws (2)/(3), passage test, fuzzy speed."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydantic import ValidationError

from cpsnav.config import Box, GuidanceConfig, RobotConfig, SensorConfig
from cpsnav.errors import ConfigError
from cpsnav.guidance import Guidance, fuzzy_speed
from cpsnav.guidance.laws import facing_law, free_gap_width, open_law, sgn
from cpsnav.guidance.segmentation import (
    obstacle_bounds_mm,
    obstacle_mask,
    obstacle_mask_mm,
    weighted_centroid,
)
from cpsnav.sensing import DepthCamera, from_millimetres, to_millimetres

GCFG = GuidanceConfig()
WIDTH = RobotConfig().width
# With the default mount (0.45 m, 30 deg) the ROI centre row sees the floor 0.42 m ahead and a
# face counts as obstacle there only between about 0.356 m (depth 0.5 m, min range) and
# 0.382 m (5 cm nearer than the floor): FACE_X puts a face in that band.
FACE_X = 0.37


@pytest.fixture(scope="module")
def cam() -> DepthCamera:
    return DepthCamera(SensorConfig())


@pytest.fixture(scope="module")
def guide(cam) -> Guidance:
    return Guidance(GCFG, cam, WIDTH)


def frame(cam, obstacles, seed=0):
    return cam.render((0.0, 0.0, 0.0), obstacles, np.random.default_rng(seed))


def test_open_space_goes_straight_at_full_fuzzy_speed(cam, guide):
    out = guide.step(frame(cam, []))
    assert out.obstacle_pixels == 0 and out.law == "none"
    assert out.w_d == 0.0 and out.x_c == 0.0 and not out.facing_obstacle
    assert out.v_d == fuzzy_speed(3.0)


@pytest.mark.parametrize(("side", "turn"), [(1.0, -1.0), (-1.0, 1.0)])
def test_turns_away_from_an_obstacle_ahead(cam, guide, side, turn):
    # A box ahead-left (side +1, world y > 0) must give a right turn (w_d < 0), and vice versa.
    box = Box(center=(0.75, side * 0.15), size=(0.3, 0.2))
    out = guide.step(frame(cam, [box]))
    assert out.obstacle_pixels > 500
    assert math.copysign(1.0, out.x_c) == -side  # image u to the right: left box -> x_c < 0
    assert math.copysign(1.0, out.w_d) == turn
    assert out.law == "passage" and not out.facing_obstacle  # open centre: (3)
    assert_allclose(out.w_d, GCFG.kappa2 * math.tanh(out.x_c), rtol=1e-12)


@pytest.mark.parametrize(("side", "turn"), [(1.0, -1.0), (-1.0, 1.0)])
def test_facing_an_obstacle_uses_law_2_and_slows_down(cam, guide, side, turn):
    box = Box(center=(FACE_X + 0.1, side * 0.05), size=(0.2, 0.3))  # covers the centre
    out = guide.step(frame(cam, [box]))
    assert out.facing_obstacle and out.law == "facing"
    assert math.copysign(1.0, out.w_d) == turn
    assert_allclose(out.w_d, GCFG.kappa1 * (math.copysign(1, out.x_c) - math.tanh(out.x_c)))
    # The centre depth is the face's depth as the Kinect reports it (camera z, not range).
    assert_allclose(out.centre_depth, 0.52, atol=0.01)
    assert out.v_d == fuzzy_speed(out.speed_depth) < fuzzy_speed(3.0)


@pytest.mark.parametrize(("gap", "ok"), [(0.40, True), (0.25, False)])
def test_passage_test_against_robot_width(cam, gap, ok):
    # Two faces in the detection band with a free gap between them; the ROI fraction is pinned
    # at 0.8 (the default) so that both bounds are inside it, and a 0.2 m robot needs 0.2 + 0.1 m.
    cfg = GuidanceConfig(roi_width_fraction=0.8)
    guide = Guidance(cfg, cam, robot_width=0.2)
    boxes = [Box(center=(FACE_X + 0.15, s * (gap / 2 + 0.15)), size=(0.3, 0.3)) for s in (1, -1)]
    out = guide.step(frame(cam, boxes))
    assert not out.facing_obstacle
    # Pixel bounds: the gap is measured to within a pixel at each side (z / fx = 1.4 mm).
    assert_allclose(out.gap_width_m, gap, atol=0.004)
    assert out.passage_ok is ok
    if ok:
        assert out.law == "passage"
        assert_allclose(out.w_d, cfg.kappa2 * math.tanh(out.x_c), rtol=1e-12)
    else:
        assert out.law == "narrow"  # too narrow: (2) as if facing the obstacles
        assert_allclose(out.w_d, cfg.kappa1 * (sgn(out.x_c, 1.0) - math.tanh(out.x_c)))
        assert abs(out.w_d) > 0.8 * cfg.kappa1  # nearly symmetric: x_c near 0, strong turn


@pytest.mark.parametrize(("tie", "sign"), [("left", 1.0), ("right", -1.0)])
def test_dead_centre_obstacle_uses_the_tie_break(cam, tie, sign):
    guide = Guidance(GuidanceConfig(tie_break_turn=tie), cam, WIDTH)
    depth = cam.ground_depth()
    r0, r1 = guide.roi.top, guide.roi.bottom
    c = guide.roi.left + guide.roi.width // 2  # columns c - 20 .. c + 19: symmetric
    depth[r0:r1, c - 20 : c + 20] = 0.5  # nearer than the floor; exact in binary: x_c = 0
    out = guide.step(depth)
    assert out.x_c == 0.0 and out.facing_obstacle
    assert out.w_d == sign * GCFG.kappa1  # (2) at x_c = 0 with sgn(0) = tie


def test_centroid_is_depth_weighted(cam, guide):
    # Equal blocks either side of the centre: the farther one pulls x_c towards its side.
    depth = cam.ground_depth()
    r0, c = guide.roi.top, guide.roi.left + guide.roi.width // 2
    depth[r0 : r0 + 20, c - 60 : c - 40] = 0.6  # left block (floor there: 0.80-0.87 m)
    depth[r0 : r0 + 20, c + 40 : c + 60] = 0.7  # right block, farther
    out = guide.step(depth)
    # block centres 50 px either side of the ROI centre (column (w - 1) / 2):
    # x_c = (0.6 * (-50) + 0.7 * (+50)) / (0.6 + 0.7) px, in ROI half-widths
    expected = ((0.6 * -50 + 0.7 * 50) / 1.3) / (guide.roi.width / 2)
    assert_allclose(out.x_c, expected, rtol=1e-6)  # float32 depths


def test_invalid_pixels_are_not_obstacles(cam, guide):
    out = guide.step(np.zeros((424, 512), np.float32))
    assert out.obstacle_pixels == 0 and out.w_d == 0.0


def test_pure_and_checks_the_frame_shape(cam, guide):
    depth = frame(cam, [Box(center=(0.75, 0.15), size=(0.3, 0.2))])
    assert guide.step(depth) == guide.step(depth.copy())
    with pytest.raises(ValueError, match="424 x 512"):
        guide.step(depth[:-1])
    with pytest.raises(ConfigError, match="center_window_px"):
        Guidance(GuidanceConfig(center_window_px=300), cam, WIDTH)


# --- the input of (4): the paper's centre depth, or (ours) a low percentile of the obstacle ---

CENTRE = GuidanceConfig(speed_input="centre")


@pytest.mark.parametrize("obstacles", [
    [Box(center=(0.75, 0.15), size=(0.3, 0.2))],  # passage: no obstacle at the centre
    [Box(center=(FACE_X + 0.1, 0.05), size=(0.2, 0.3))],  # facing
])
def test_centre_input_is_the_papers_centre_depth(cam, obstacles):
    out = Guidance(CENTRE, cam, WIDTH).step(frame(cam, obstacles))
    assert out.obstacle_pixels > 0
    if out.facing_obstacle:
        assert out.speed_depth == out.centre_depth and out.v_d == fuzzy_speed(out.centre_depth)
    else:
        assert out.speed_depth == 3.0 and out.v_d == fuzzy_speed(3.0)


@pytest.mark.parametrize("speed_input", ["obstacle", "centre"])
def test_open_space_speed_input_is_the_top_of_the_range(cam, speed_input):
    guide = Guidance(GuidanceConfig(speed_input=speed_input), cam, WIDTH)
    out = guide.step(frame(cam, []))
    assert out.speed_depth == 3.0 and out.v_d == fuzzy_speed(3.0)


@pytest.mark.parametrize("percentile", [10.0, 50.0, 100.0])
def test_obstacle_input_is_a_low_percentile_of_the_obstacle_depths(percentile):
    # The shallow mount: the ROI's top rows see floor beyond max_range, so every valid depth
    # there is an obstacle and a block of depths 0.8-2.6 m is exactly the mask.
    cam = DepthCamera(SensorConfig(tilt_deg=3.0))
    guide = Guidance(GuidanceConfig(speed_percentile=percentile), cam, WIDTH)
    rows = slice(guide.roi.top, guide.roi.top + 6)
    cols = slice(guide.roi.left + 100, guide.roi.left + 180)
    assert (guide._floor_beyond[:6, 100:180] > 0).all()
    depth = np.zeros(cam.shape, np.float32)
    depth[rows, cols] = np.linspace(0.8, 2.6, 6 * 80, dtype=np.float32).reshape(6, 80)
    out = guide.step(depth)
    expected = float(np.percentile(depth[rows, cols], percentile, method="lower"))
    assert out.obstacle_pixels == 6 * 80
    assert out.speed_depth == expected and out.v_d == fuzzy_speed(expected)


@pytest.mark.parametrize("obstacles", [
    [Box(center=(0.75, 0.15), size=(0.3, 0.2))],
    [Box(center=(0.62, -0.1), size=(0.2, 0.3))],
])
def test_obstacle_input_on_rendered_frames(cam, guide, obstacles):
    depth = frame(cam, obstacles)
    roi = depth[guide.roi.slices]
    mask = obstacle_mask(roi, guide._ground, guide._floor_beyond, GCFG.ground_threshold_m)
    expected = float(np.percentile(roi[mask > 0], GCFG.speed_percentile, method="lower"))
    out = guide.step(depth)
    assert out.speed_depth == expected and out.v_d == fuzzy_speed(expected)
    assert out.v_d < fuzzy_speed(3.0)  # the obstacle slows the robot, at the centre or not
    mm = to_millimetres(depth)
    assert guide.step_mm(mm) == guide.step(from_millimetres(mm))  # the same on millimetres


@pytest.mark.parametrize("value", [0.0, -5.0, 100.5, math.nan, math.inf])
def test_speed_percentile_must_be_in_0_100(value):
    with pytest.raises(ValidationError, match="speed_percentile"):
        GuidanceConfig(speed_percentile=value)


def test_speed_input_is_obstacle_or_centre():
    assert GuidanceConfig().speed_input == "obstacle"
    with pytest.raises(ValidationError, match="speed_input"):
        GuidanceConfig(speed_input="nearest")


def test_laws_by_hand():
    assert_allclose(facing_law(0.5, 0.6, 1.0), 0.6 * (1 - math.tanh(0.5)), rtol=1e-15)  # (2)
    assert_allclose(facing_law(-0.5, 0.6, 1.0), -0.6 * (1 - math.tanh(0.5)), rtol=1e-15)
    assert_allclose(open_law(0.5, 0.4), 0.4 * math.tanh(0.5), rtol=1e-15)  # (3)
    assert sgn(0.0, -1.0) == -1.0 and sgn(-2.0, 1.0) == -1.0


def test_free_gap_width_by_hand():
    mask = np.zeros(20, np.uint8)
    mask[[3, 15]] = 255
    depth = np.full(20, 2.0)
    # free pixels 4..14 (11 px) at 2 m with fx = 500: 11 * 2 / 500 = 0.044 m
    assert_allclose(free_gap_width(mask, depth, 10, 100, 500.0, 110.0), 0.044, rtol=1e-12)
    mask[15] = 0
    assert free_gap_width(mask, depth, 10, 100, 500.0, 110.0) == math.inf


# --- millimetre frames: the same results as on metres, bit for bit --------------------------

# The default mount, and a shallow one whose ROI sees floor beyond max_range (any valid reading
# is an obstacle there) with another threshold.
MOUNTS = [
    (SensorConfig(), GCFG),
    (SensorConfig(tilt_deg=3.0), GuidanceConfig(ground_threshold_m=0.12)),
]
MM_MAX = np.iinfo(np.uint16).max


def _metre_mask(guide, mm):
    return obstacle_mask(from_millimetres(mm), guide._ground, guide._floor_beyond,
                         guide.config.ground_threshold_m)


@pytest.mark.parametrize(("sensor", "cfg"), MOUNTS)
def test_millimetre_bounds_are_the_edges_of_the_metre_mask(sensor, cfg):
    # The metre test is monotone in the reading, so 0 and upper + 1 failing while upper (if
    # > 0) passes at every pixel make the bounds exact for all 65536 readings.
    guide = Guidance(cfg, DepthCamera(sensor), WIDTH)
    lower, upper = obstacle_bounds_mm(guide._ground, guide._floor_beyond, cfg.ground_threshold_m)
    assert np.all(lower == 1)
    assert not _metre_mask(guide, np.zeros_like(upper)).any()
    at_upper = _metre_mask(guide, upper) > 0
    assert np.array_equal(at_upper, upper > 0)
    above = np.minimum(upper.astype(np.int32) + 1, MM_MAX).astype(np.uint16)
    assert not (_metre_mask(guide, above) > 0)[upper < MM_MAX].any()
    assert (guide._floor_beyond == 0).all() != (sensor.tilt_deg == 3.0)  # both cases covered
    assert np.all(upper[guide._floor_beyond > 0] == MM_MAX)


@pytest.mark.parametrize(("sensor", "cfg"), MOUNTS)
def test_millimetre_mask_equals_metre_mask_on_random_readings(sensor, cfg):
    guide = Guidance(cfg, DepthCamera(sensor), WIDTH)
    _, upper = guide._bounds_mm
    rng = np.random.default_rng(3)
    near = upper.astype(np.int64) + rng.integers(-2, 3, upper.shape)  # around the edge
    for mm in (np.clip(near, 0, MM_MAX).astype(np.uint16),
               rng.integers(0, MM_MAX + 1, upper.shape, dtype=np.uint16)):
        assert np.array_equal(obstacle_mask_mm(mm, guide._bounds_mm), _metre_mask(guide, mm))


SCENES = [
    [],
    [Box(center=(0.75, 0.15), size=(0.3, 0.2))],  # passage
    [Box(center=(FACE_X + 0.1, 0.05), size=(0.2, 0.3))],  # facing
    [Box(center=(FACE_X + 0.15, s * 0.275), size=(0.3, 0.3)) for s in (1, -1)],  # narrow
]


@pytest.mark.parametrize("obstacles", SCENES)
def test_step_mm_equals_step_on_its_metres(cam, guide, obstacles):
    mm = to_millimetres(frame(cam, obstacles))
    out = guide.step_mm(mm)
    assert out == guide.step(from_millimetres(mm))
    assert out.law == ("none", "passage", "facing", "narrow")[SCENES.index(obstacles)]


def test_step_mm_checks_the_frame_shape(guide):
    with pytest.raises(ValueError, match="424 x 512"):
        guide.step_mm(np.zeros((423, 512), np.uint16))


def test_centroid_needs_an_obstacle_pixel():
    depth = np.ones((4, 6), np.float32)
    with pytest.raises(ValueError, match="obstacle pixel"):
        weighted_centroid(depth, np.zeros((4, 6), np.uint8), 1.0)
