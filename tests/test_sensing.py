"""The synthetic Kinect v2 depth camera against an independent per-pixel 3D ray cast."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cpsnav.config import Box, Cylinder, SensorConfig, Wall
from cpsnav.errors import ConfigError
from cpsnav.geometry import footprint_polygon
from cpsnav.sensing import (
    DepthCamera,
    NoiseBank,
    axial_sigma,
    from_millimetres,
    to_millimetres,
)
from cpsnav.sensing.noise import add_axial_noise

CFG = SensorConfig()
FIG20 = Path(__file__).resolve().parents[1] / "configs" / "paper" / "fig20_burst_loss.yaml"
# Azimuth quantisation (4096 bins over about 102 degrees): a pixel takes its bin centre's hit
# distance. For a face at azimuth a the relative depth error is at most tan(a) * step / 2,
# about 2.7e-4 at the image corners; 5e-4 leaves room for float32 rounding.
RTOL = 5e-4


@pytest.fixture(scope="module")
def cam() -> DepthCamera:
    return DepthCamera(CFG)


def pixel_rays(cfg: SensorConfig, pose=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World-frame ray per pixel with unit camera z (height x width x 3), built by rotations."""
    u, v = np.meshgrid(np.arange(cfg.width), np.arange(cfg.height))
    cam_dirs = np.stack(
        [(u - cfg.cx) / cfg.fx, (v - cfg.cy) / cfg.fy, np.ones(u.shape)], axis=-1
    )
    # optical frame (x right, y down, z forward) -> level robot frame (x fwd, y left, z up)
    optical_to_robot = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    phi = math.radians(cfg.tilt_deg)
    pitch_down = np.array(
        [[math.cos(phi), 0, math.sin(phi)], [0, 1, 0], [-math.sin(phi), 0, math.cos(phi)]]
    )
    th = pose[2]
    yaw = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    return cam_dirs @ (yaw @ pitch_down @ optical_to_robot).T


def reference_depth(cfg: SensorConfig, pose, obstacles) -> np.ndarray:
    """Slow exact ray cast: floor plane, boxes (3D slabs), cylinders (side and top)."""
    rays = pixel_rays(cfg, pose)
    origin = np.array([pose[0], pose[1], cfg.mount_height])
    with np.errstate(divide="ignore", invalid="ignore"):
        best = np.where(rays[..., 2] < 0, -cfg.mount_height / rays[..., 2], np.inf)
        for ob in obstacles:
            if isinstance(ob, Cylinder):
                d = rays[..., :2]
                o = origin[:2] - np.asarray(ob.center)
                a = np.sum(d * d, axis=-1)
                b = 2 * np.sum(d * o, axis=-1)
                c = o @ o - ob.radius**2
                disc = b * b - 4 * a * c
                z_side = (-b - np.sqrt(disc)) / (2 * a)
                zc = origin[2] + z_side * rays[..., 2]
                side = (disc >= 0) & (z_side > 0) & (zc >= 0) & (zc <= ob.height)
                hit = np.where(side, z_side, np.inf)
                z_top = (ob.height - origin[2]) / rays[..., 2]
                pt = origin[:2] + z_top[..., None] * d
                on_top = (z_top > 0) & (np.sum((pt - ob.center) ** 2, axis=-1) <= ob.radius**2)
                hit = np.minimum(hit, np.where(on_top, z_top, np.inf))
            else:
                yaw = math.radians(ob.yaw_deg)
                rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
                o2 = (origin[:2] - np.asarray(ob.center)) @ rot
                d2 = rays[..., :2] @ rot
                lo = np.array([-ob.size[0] / 2, -ob.size[1] / 2, 0.0])
                hi = np.array([ob.size[0] / 2, ob.size[1] / 2, ob.height])
                o3 = np.array([o2[0], o2[1], origin[2]])
                d3 = np.concatenate([d2, rays[..., 2:]], axis=-1)
                t1, t2 = (lo - o3) / d3, (hi - o3) / d3
                t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
                t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
                hit = np.where((t_near <= t_far) & (t_far > 0), np.maximum(t_near, 0), np.inf)
            best = np.minimum(best, hit)
    return np.where((best >= cfg.min_range) & (best <= cfg.max_range), best, 0.0)


def robust_pixels(cfg, pose, obstacles, step) -> tuple[np.ndarray, np.ndarray]:
    """Reference depth, and pixels whose reference moves by < RTOL under a half-bin yaw.

    Pixels within half an azimuth bin of a vertical edge (or where floor and obstacle swap)
    may legitimately take the neighbour's surface; the rest must match to RTOL.
    """
    ref = reference_depth(cfg, pose, obstacles)
    stable = np.ones(ref.shape, bool)
    for dth in (-step / 2, step / 2):
        alt = reference_depth(cfg, (pose[0], pose[1], pose[2] + dth), obstacles)
        stable &= np.isclose(alt, ref, rtol=RTOL, atol=0) & ((alt > 0) == (ref > 0))
    return ref, stable


def test_bare_floor_matches_plane_equation(cam):
    # Floor depth in camera z units: h / (the ray's downward component), a ray with z_cam = 1.
    rays = pixel_rays(CFG)
    with np.errstate(divide="ignore"):
        floor = np.where(rays[..., 2] < 0, CFG.mount_height / -rays[..., 2], np.inf)
    expected = np.where((floor >= CFG.min_range) & (floor <= CFG.max_range), floor, 0.0)
    depth = cam.render((0.0, 0.0, 0.0), [])
    assert depth.dtype == np.float32 and depth.shape == (424, 512)
    assert_allclose(depth, expected, rtol=1e-6, atol=0)  # float32 rounding only
    assert_allclose(cam.ground_depth(), expected, rtol=1e-6, atol=0)
    # With the 30 degree tilt the top row is just below the horizon: no valid floor there.
    assert np.all(depth[0] == 0) and np.all(depth[-1] == 0)


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.0, -2.0, 0.7)])
def test_wall_facing_robot_matches_plane_equation(cam, pose):
    dist, (x, y, th) = 1.2, pose
    ahead, left = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
    centre = np.array([x, y]) + (dist + 0.01) * ahead
    wall = Wall(
        start=tuple(centre - 50 * left), end=tuple(centre + 50 * left), thickness=0.02, height=5
    )
    depth = cam.render(pose, [wall])
    # The plane x_robot = dist: depth = dist / (forward component of the z_cam = 1 ray).
    rays = pixel_rays(CFG, pose)
    forward = rays[..., :2] @ ahead
    with np.errstate(divide="ignore"):
        floor = np.where(rays[..., 2] < 0, CFG.mount_height / -rays[..., 2], np.inf)
    z = np.minimum(dist / forward, floor)
    expected = np.where((z >= CFG.min_range) & (z <= CFG.max_range), z, 0.0)
    valid = (expected > 0) & (depth > 0)
    assert np.mean(valid == (expected > 0)) > 0.999  # range edges may flip a rounding pixel
    assert_allclose(depth[valid], expected[valid], rtol=RTOL)
    assert np.all(depth[: 150] > 0)  # the wall fills the upper image where the floor is far


@pytest.mark.parametrize(
    "obstacles",
    [
        [Box(center=(2.0, 0.3), size=(0.4, 0.6), yaw_deg=20.0, height=1.0)],  # tall
        [Box(center=(1.3, -0.2), size=(0.5, 0.4), yaw_deg=-10.0, height=0.2)],  # short: roof
        [Cylinder(center=(1.5, 0.4), radius=0.2, height=0.3), Cylinder(center=(2.5, -0.5),
                                                                      radius=0.3)],
        [
            Box(center=(1.0, 0.0), size=(0.3, 0.3), height=0.15),
            Box(center=(1.8, 0.1), size=(0.4, 1.2), height=1.0),
        ],  # a short box in front of a tall one
    ],
)
def test_renderer_matches_exact_ray_cast(cam, obstacles):
    pose = (0.0, 0.0, 0.0)
    ref, stable = robust_pixels(CFG, pose, obstacles, cam._grid.step)
    depth = cam.render(pose, obstacles)
    assert np.mean(~stable) < 0.01
    assert_allclose(depth[stable], ref[stable], rtol=RTOL, atol=0)


def as_box(wall: Wall) -> Box:
    """The box with a wall's footprint (cpsnav.geometry.wall_corners), for the reference."""
    (x0, y0), (x1, y1) = wall.start, wall.end
    return Box(
        center=((x0 + x1) / 2, (y0 + y1) / 2), size=(math.hypot(x1 - x0, y1 - y0), wall.thickness),
        yaw_deg=math.degrees(math.atan2(y1 - y0, x1 - x0)), height=wall.height,
    )


def random_scene(rng: np.random.Generator, pose) -> list:
    """1-10 boxes, cylinders and walls around `pose`, most in the field of view, lower and
    taller than the camera (0.45 m), none holding the camera."""
    scene, count = [], rng.integers(1, 11)
    while len(scene) < count:
        spread = math.pi if rng.random() < 0.2 else math.radians(60)
        bearing = pose[2] + rng.uniform(-spread, spread)
        dist = rng.uniform(0.6, 5.0)
        centre = (pose[0] + dist * math.cos(bearing), pose[1] + dist * math.sin(bearing))
        height = float(rng.choice([0.15, 0.3, 0.44, 0.46, 0.6, 1.0, 2.0]))
        kind = rng.integers(3)
        if kind == 0:
            size = (float(rng.uniform(0.1, 1.0)), float(rng.uniform(0.1, 1.0)))
            ob = Box(center=centre, size=size, yaw_deg=float(rng.uniform(-90, 90)), height=height)
        elif kind == 1:
            ob = Cylinder(center=centre, radius=float(rng.uniform(0.05, 0.5)), height=height)
        else:
            end = (centre[0] + rng.uniform(-3, 3), centre[1] + rng.uniform(-3, 3))
            ob = Wall(start=centre, end=(float(end[0]), float(end[1])), height=height)
        if not holds_point(ob, pose[:2]):
            scene.append(ob)
    return scene


def holds_point(ob, point, margin=0.05) -> bool:
    if isinstance(ob, Cylinder):
        return math.dist(ob.center, point) <= ob.radius + margin
    corners = footprint_polygon(ob)
    edges = np.roll(corners, -1, axis=0) - corners
    outward = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    return bool(np.all(np.einsum("ij,ij->i", outward, np.asarray(point) - corners) <= margin))


@pytest.mark.parametrize("seed", range(8))
def test_renderer_matches_exact_ray_cast_on_random_scenes(cam, seed):
    # The fast paths (tall obstacles in one gather, the exact path's cut rectangles, bins
    # inside an angular span taken as hits) against the slow per-pixel 3D ray cast.
    rng = np.random.default_rng(seed)
    pose = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(-3, 3)))
    scene = random_scene(rng, pose)
    reference_scene = [as_box(ob) if isinstance(ob, Wall) else ob for ob in scene]
    ref, stable = robust_pixels(CFG, pose, reference_scene, cam._grid.step)
    depth = cam.render(pose, scene)
    assert np.count_nonzero(depth != cam.render(pose, [])) > 5000  # obstacles in view
    # Unstable: within half a bin of a vertical edge, or where the surface swaps (up to 10
    # obstacles: many edges): < 3 %.
    assert np.mean(~stable) < 0.03
    assert_allclose(depth[stable], ref[stable], rtol=RTOL, atol=0)


def test_obstacles_across_the_back_direction(cam):
    pose = (0.0, 0.0, 0.0)
    floor = cam.render(pose, [])
    behind = [Box(center=(-1.0, 0.0), size=(0.4, 0.4)), Cylinder(center=(-1.5, 0.0), radius=0.3)]
    assert np.array_equal(cam.render(pose, behind), floor)
    # A thin box from behind on the right, past the camera, to the front left (about 34 deg):
    # its corners span more than pi, yet it shows at the image's left.
    wall = [Box(center=(0.25, 0.4), size=(2.77, 0.05), yaw_deg=25.64)]
    ref, stable = robust_pixels(CFG, pose, wall, cam._grid.step)
    depth = cam.render(pose, wall)
    assert np.count_nonzero(depth != floor) > 1000
    assert_allclose(depth[stable], ref[stable], rtol=RTOL, atol=0)


def test_obstacle_occludes_floor(cam):
    box = Box(center=(1.6, 0.0), size=(0.4, 0.8), height=1.0)
    depth, floor = cam.render((0, 0, 0), [box]), cam.render((0, 0, 0), [])
    both = (depth > 0) & (floor > 0)
    assert np.all(depth[both] <= floor[both] * (1 + 1e-6))  # nothing appears behind the floor
    # At the image centre the floor (about 0.87 m) is nearer than the face; above its horizon
    # row the face at x = 1.4 m replaces the floor: depth = 1.4 / forward component.
    u = int(round(CFG.cx))
    rays = pixel_rays(CFG)
    face = 1.4 / rays[:, u, 0]
    rows = np.flatnonzero(face < floor[:, u] - 0.05)
    assert rows.size > 20
    assert_allclose(depth[rows, u], face[rows], rtol=RTOL)


def test_short_box_seen_only_below_its_top_edge(cam):
    height, face_x = 0.2, 1.0
    box = Box(center=(face_x + 1.0, 0.0), size=(2.0, 1.0), height=height)  # deep: no far edge
    depth = cam.render((0, 0, 0), [box])
    u = int(round(CFG.cx))
    rays = pixel_rays(CFG)[:, u]
    z_face = face_x / rays[:, 0]
    height_at_face = CFG.mount_height + z_face * rays[:, 2]
    on_face = (height_at_face <= height) & (height_at_face >= 0)
    on_face &= (z_face >= CFG.min_range) & (z_face <= CFG.max_range)
    assert on_face.sum() > 10
    assert_allclose(depth[on_face, u], z_face[on_face], rtol=RTOL)
    # Above the top edge the rays come down onto the roof: depth (h - H) / (downward comp).
    above = ~on_face & (height_at_face > height) & (np.arange(CFG.height) > 0)
    roof = (CFG.mount_height - height) / -rays[:, 2]
    roof_rows = above & (roof * rays[:, 0] <= face_x + 2.0) & (roof <= CFG.max_range)
    assert roof_rows.sum() > 10
    assert_allclose(depth[roof_rows, u], roof[roof_rows], rtol=RTOL)
    assert np.all(depth[roof_rows, u] > z_face[roof_rows])  # the face is not seen there


def test_range_limits_give_zero(cam):
    too_close = Wall(start=(0.3, -5), end=(0.3, 5), thickness=0.02, height=3)
    assert np.all(cam.render((0, 0, 0), [too_close]) == 0)  # everything nearer than 0.5 m
    too_far = Wall(start=(6.0, -20), end=(6.0, 20), thickness=0.02, height=3)
    depth = cam.render((0, 0, 0), [too_far])
    assert_allclose(depth, cam.render((0, 0, 0), []), rtol=0, atol=0)  # depth > 6 / 1.15 > 4.5 m
    valid = depth[depth > 0]
    assert valid.min() >= CFG.min_range and valid.max() <= CFG.max_range


@pytest.mark.parametrize("kind", ["fresh", "bank"])
def test_axial_noise_statistics(kind):
    cam = DepthCamera(CFG)
    wall = Wall(start=(2.0, -10), end=(2.0, 10), thickness=0.02, height=5)
    clean = cam.render((0, 0, 0), [wall])
    rng = np.random.default_rng(7)
    noisy = cam.render((0, 0, 0), [wall], rng if kind == "fresh" else NoiseBank(rng, frames=2))
    both = (clean > 0) & (noisy > 0)
    r = ((noisy[both].astype(float) - clean[both]) / axial_sigma(clean[both].astype(float)))
    n = r.size
    assert n > 100_000
    # r is standard normal: at 5 sigma, |mean| < 5 / sqrt(n) and |std - 1| < 5 / sqrt(2 n)
    # (float32 rounding of z adds about 3e-8 m, negligible against sigma >= 1.3 mm).
    assert abs(r.mean()) < 5 / math.sqrt(n)
    assert abs(r.std() - 1) < 5 / math.sqrt(2 * n)
    assert abs(np.mean(np.abs(r) < 1) - 0.6827) < 5 * math.sqrt(0.6827 * 0.3173 / n)
    assert_allclose(axial_sigma(np.array([0.5, 2.0, 4.5])), [1.325e-3, 1.7e-3, 5.325e-3])


def test_noise_off_without_rng_or_when_disabled():
    wall = Wall(start=(2.0, -10), end=(2.0, 10), thickness=0.02, height=5)
    cam = DepthCamera(CFG)
    assert np.array_equal(cam.render((0, 0, 0), [wall]), cam.render((0, 0, 0), [wall], None))
    quiet = DepthCamera(CFG.model_copy(update={"noise": False}))
    assert np.array_equal(
        quiet.render((0, 0, 0), [wall], np.random.default_rng(1)), cam.render((0, 0, 0), [wall])
    )


@pytest.mark.parametrize("kind", ["fresh", "bank"])
def test_same_seed_same_frames(kind):
    def source(seed):
        rng = np.random.default_rng(seed)
        return rng if kind == "fresh" else NoiseBank(rng, frames=2)

    cam = DepthCamera(CFG)
    scene = [Box(center=(1.5, 0.2), size=(0.4, 0.4)), Cylinder(center=(2.0, -0.5), radius=0.2)]
    pose = (0.1, 0.0, 0.05)
    a, b, c = source(42), source(42), source(43)
    first = [cam.render(pose, scene, a) for _ in range(2)]
    again = [DepthCamera(CFG).render(pose, scene, b) for _ in range(2)]
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))
    assert not np.array_equal(first[0], first[1])  # each frame draws new noise
    assert not np.array_equal(first[0], cam.render(pose, scene, c))


def test_millimetre_wire_format_round_trip(cam):
    depth = cam.render((0, 0, 0), [Box(center=(1.5, 0.0), size=(0.4, 0.4))])
    mm = to_millimetres(depth)
    assert mm.dtype == np.uint16
    assert np.array_equal(mm == 0, depth == 0)
    assert_allclose(from_millimetres(mm), depth, rtol=0, atol=0.5e-3 + 1e-7)  # half a mm


SCENE = [
    Box(center=(1.5, 0.3), size=(0.4, 0.4)),  # tall: whole columns
    Box(center=(1.0, -0.3), size=(0.3, 0.3), height=0.2),  # short: drawn exactly
    Cylinder(center=(2.2, -0.6), radius=0.2),
    Wall(start=(3.5, -2.0), end=(3.5, 2.0)),
]
POSES = [(0.0, 0.0, 0.0), (0.4, 0.1, -0.2), (0.0, 0.0, math.pi)]  # the last sees floor only


@pytest.mark.parametrize("kind", ["none", "fresh", "bank"])
def test_render_mm_is_to_millimetres_of_render(cam, kind):
    def source(seed):
        rng = np.random.default_rng(seed)
        return {"none": None, "fresh": rng, "bank": NoiseBank(rng, frames=2)}[kind]

    a, b = source(3), source(3)
    for pose in POSES:
        mm = cam.render_mm(pose, SCENE, a)
        assert mm.dtype == np.uint16
        assert np.array_equal(mm, to_millimetres(cam.render(pose, SCENE, b)))


@pytest.mark.parametrize("pose", POSES)
def test_noise_equals_one_pass_over_the_clean_frame(pose):
    # Wide limits: no pixel with a surface is invalid, so the clean frame is the pre-noise one.
    cam = DepthCamera(CFG.model_copy(update={"min_range": 0.01, "max_range": 50.0}))
    clean = cam.render(pose, SCENE)
    expected = clean.copy()
    normals = NoiseBank(np.random.default_rng(9), frames=2).normals(clean.size)
    add_axial_noise(expected, normals.reshape(clean.shape))
    noisy = cam.render(pose, SCENE, NoiseBank(np.random.default_rng(9), frames=2))
    valid = clean > 0
    assert np.mean(valid) > 0.9
    assert np.array_equal(noisy[valid], expected[valid])  # bit for bit


@pytest.mark.parametrize("pose", POSES)
def test_range_test_only_where_it_can_change_a_pixel(pose):
    # The camera zeroes the bottom rows and runs the range test only in some rows (bounds from
    # the floor and the bank's largest normal): the same frame as noise and range test over
    # every pixel of the pre-range frame (a camera with wide limits gives it).
    wide = DepthCamera(CFG.model_copy(update={"min_range": 0.01, "max_range": 50.0}))
    scene = [*SCENE, Box(center=(0.6, 0.1), size=(0.1, 0.4), height=0.1)]  # at the bottom rows
    expected = wide.render(pose, scene)
    normals = NoiseBank(np.random.default_rng(9), frames=2).normals(expected.size)
    add_axial_noise(expected, normals.reshape(expected.shape))
    expected[(expected < CFG.min_range) | (expected > CFG.max_range)] = 0
    noisy = DepthCamera(CFG).render(pose, scene, NoiseBank(np.random.default_rng(9), frames=2))
    assert np.array_equal(noisy, expected)
    assert np.count_nonzero(noisy[-60:]) > 0 and np.count_nonzero(noisy[-30:]) == 0


def test_millimetres_round_half_to_even_and_saturate():
    edges = [0.0, 0.0005, 0.0015, 0.0025, 0.5, 4.5, 65.535, 65.5355, 70.0, -0.001, np.inf, -np.inf]
    rng = np.random.default_rng(4)
    depth = np.concatenate([np.array(edges), rng.uniform(-1, 70, 4096 - len(edges))])
    depth = depth.astype(np.float32).reshape(64, 64)
    with np.errstate(invalid="ignore", over="ignore"):
        expected = np.clip(np.rint(depth * np.float32(1000)), 0, 65535).astype(np.uint16)
    assert np.array_equal(to_millimetres(depth), expected)
    assert list(to_millimetres(np.float32([[0.0005, 0.0015, 0.0025]]))[0]) == [0, 2, 2]
    with pytest.raises(ValueError, match="float32"):
        to_millimetres(depth.astype(np.float64))


def test_too_steep_tilt_is_a_config_error():
    with pytest.raises(ConfigError, match="tilt_deg"):
        DepthCamera(CFG.model_copy(update={"tilt_deg": 70.0}))


def test_numba_loads_only_where_frames_are_rendered():
    # The compiled pass brings numba (about 110 MiB per process): an agent process resolves
    # the whole graph (node_factory imports every kind) but loads numba only if its node
    # renders: the guidance's camera gives its geometry and ground only.
    code = (
        "import sys, cpsnav\n"
        "from cpsnav.nodes import node_factory\n"
        "_, make = node_factory(cpsnav.load_scenario(sys.argv[1]))\n"
        "make('controller')\n"
        "make('guidance').guidance.camera.ground_depth()\n"
        "loaded = ['numba' in sys.modules]\n"
        "make('sensor').camera.render((0.0, 0.0, 0.0), [])\n"
        "print(*loaded, 'numba' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code, str(FIG20)], capture_output=True,
                          text=True, check=False, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "True"]


LOW_ROWS = {  # obstacles one behind the other, below the camera: drawn exactly, per row spans
    "diagonal walls": [Wall(start=(0.5 + 0.3 * k, -3.0), end=(2.5 + 0.3 * k, 3.0), height=0.3)
                       for k in range(10)],
    "walls across": [Wall(start=(0.6 + 0.35 * k, -3.0), end=(0.6 + 0.35 * k, 3.0), height=0.3)
                     for k in range(10)],
    "overlapping boxes": [Box(center=(0.8 + 0.3 * k, 0.1 * k), size=(0.5, 3.0), yaw_deg=20.0,
                              height=0.1 + 0.03 * k) for k in range(10)],
    "steps": [Box(center=(0.8 + 0.3 * k, 0.0), size=(0.3, 4.0), height=0.04 * (k + 1))
              for k in range(10)],
    "overlapping boxes, falling": [Box(center=(0.8 + 0.3 * k, -0.1 * k), size=(0.5, 3.0),
                                       yaw_deg=-25.0, height=0.37 - 0.03 * k)
                                   for k in range(10)],
    "narrow behind wide": [Box(center=(1.0, 0.0), size=(0.6, 4.0), yaw_deg=10.0, height=0.15),
                           Box(center=(1.4, 0.3), size=(0.5, 0.8), height=0.3),
                           Box(center=(1.9, -0.4), size=(0.6, 0.6), yaw_deg=40.0, height=0.2),
                           Wall(start=(2.2, -3.0), end=(2.6, 3.0), height=0.35)],
    "mixed": [Cylinder(center=(0.8 + 0.35 * k, 0.3 * math.sin(k)), radius=0.15, height=0.2)
              for k in range(5)] + [Wall(start=(1.0, -1.0), end=(3.0, 2.0), height=0.35),
                                    Box(center=(2.5, -0.5), size=(0.4, 0.4))],
}


@pytest.mark.parametrize("tilt", [30.0, 5.0, 0.0])
@pytest.mark.parametrize("scene", sorted(LOW_ROWS))
def test_spans_leave_out_no_pixel_that_shows(scene, tilt, monkeypatch):
    # layout.py narrows each exactly drawn obstacle's rows to spans of columns (and leaves out
    # those hidden behind a nearer one's face or roof, and a nearer one's far part hidden by a
    # taller one behind it): the same frame, bit for bit, as the per-pixel test over each
    # obstacle's whole image rectangle.
    from cpsnav.sensing import layout

    cfg = CFG.model_copy(update={"tilt_deg": tilt})
    obstacles = LOW_ROWS[scene]
    poses = [(0.0, 0.0, 0.0), (0.2, -0.1, 0.3), (-0.3, 0.2, -0.5)]
    narrowed = [DepthCamera(cfg).render(p, obstacles) for p in poses]
    tested = []
    spans_of = layout.layout

    def whole_rectangles(*args):
        v_full, blocks, rise, spans = spans_of(*args)
        in_spans = in_rectangles = 0
        for v0, _, v1, u0, u1, *_, row in blocks:
            in_rectangles += (v1 - v0) * (u1 - u0)
            if row >= 0:  # (-1: drawn in its whole rectangle anyway)
                own = spans[row : row + v1 - v0]
                in_spans += ((own[:, 1] - own[:, 0]) + (own[:, 3] - own[:, 2])).sum()
                own[:] = (u0, u1, u1, u1)
            else:
                in_spans += (v1 - v0) * (u1 - u0)
        tested.append((in_spans, in_rectangles))
        return v_full, blocks, rise, spans

    monkeypatch.setattr(layout, "layout", whole_rectangles)
    for pose, frame in zip(poses, narrowed, strict=True):
        assert np.array_equal(frame, DepthCamera(cfg).render(pose, obstacles))
    if scene == "diagonal walls" and tilt == 30.0:  # the benchmark's stress scene
        assert all(0 < spans < rectangles / 4 for spans, rectangles in tested)  # pixels tested
    if scene == "overlapping boxes" and tilt == 30.0:  # the benchmark's ten low boxes: roofs
        # hide (faces alone: about 0.5-0.7 of the rectangles' pixels)
        assert all(0 < spans < 0.45 * rectangles for spans, rectangles in tested)
