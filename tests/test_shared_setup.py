"""Set-up shared by the nodes of successive runs (cpsnav.nodes.shared): a shared camera and
guidance give what fresh ones give, whatever ran before; a camera whose render raised is
not handed out again; runs in one process keep their content hash whatever ran between."""

import threading

import numpy as np
import pytest

import cpsnav
from cpsnav.config import Box, Cylinder, SensorConfig
from cpsnav.guidance import Guidance
from cpsnav.nodes import make_node
from cpsnav.nodes.shared import MAX_KEPT, shared
from cpsnav.sensing import DepthCamera, NoiseBank

FIG20 = "configs/paper/fig20_burst_loss.yaml"
POSES = [(0.0, 0.0, 0.0), (0.4, 0.1, 0.2), (1.1, -0.2, -0.3), (0.4, 0.1, 0.2)]
NEAR = [Box(center=(1.2, 0.0), size=(0.4, 0.4), height=0.5),
        Cylinder(center=(1.5, 0.6), radius=0.2, height=0.2)]
FAR = [Box(center=(2.5, -0.5), size=(1.0, 0.3), yaw_deg=20.0)]


def _frames(camera: DepthCamera, obstacles, seed: int) -> list[np.ndarray]:
    bank = NoiseBank(np.random.default_rng(seed), frame_size=camera.config.height
                     * camera.config.width)
    return [camera.render_mm(p, obstacles, bank) for p in POSES]


def test_a_shared_camera_renders_what_a_fresh_one_does_whatever_it_rendered_before():
    config = SensorConfig()
    camera = shared(DepthCamera, config)
    assert shared(DepthCamera, SensorConfig()) is camera  # equal configs: one camera
    assert shared(DepthCamera, SensorConfig(tilt_deg=25.0)) is not camera
    _frames(camera, NEAR, seed=1)  # what a previous run drew
    _frames(camera, FAR, seed=2)
    for obstacles, seed in ((NEAR, 3), (FAR, 4), ([], 5)):
        for got, want in zip(_frames(camera, obstacles, seed),
                             _frames(DepthCamera(config), obstacles, seed), strict=True):
            assert np.array_equal(got, want)


def test_a_shared_guidance_steers_as_a_fresh_one():
    config = cpsnav.load_scenario(FIG20)
    node = make_node("guidance", config)
    assert make_node("guidance", config).guidance is node.guidance
    fresh = Guidance(config.guidance, DepthCamera(config.sensor), robot_width=config.robot.width)
    camera = DepthCamera(config.sensor)
    for frame in _frames(camera, NEAR, seed=6) + _frames(camera, [], seed=7):
        assert node.guidance.step_mm(frame) == fresh.step_mm(frame)


class _Interrupted(NoiseBank):
    """A noise source that raises as a Ctrl-C would, in the middle of a render."""

    def normals(self, n):
        raise KeyboardInterrupt


def test_a_camera_whose_render_raised_is_not_handed_out_again():
    config = cpsnav.load_scenario(FIG20)
    node = make_node("sensor", config)
    node._noise = _Interrupted(np.random.default_rng(0), frames=1, frame_size=1)
    with pytest.raises(KeyboardInterrupt):
        node.step(0, [], np.random.default_rng(0))
    assert shared(DepthCamera, config.sensor) is not node.camera
    assert make_node("sensor", config).camera is not node.camera


def test_other_threads_get_their_own_objects_and_the_newest_are_kept():
    config = SensorConfig()
    camera = shared(DepthCamera, config)
    other = []
    thread = threading.Thread(target=lambda: other.append(shared(DepthCamera, config)))
    thread.start()
    thread.join()
    assert other[0] is not camera
    for k in range(MAX_KEPT):
        shared(DepthCamera, SensorConfig(tilt_deg=10.0 + k))
    assert shared(DepthCamera, config) is not camera  # the oldest was let go


def test_runs_keep_their_content_hash_whatever_ran_before_them_in_the_process(tmp_path):
    first = cpsnav.run(cpsnav.load_scenario(FIG20), tmp_path / "a", transport="inproc",
                       duration=2.0, record="summary")
    other = cpsnav.load_scenario(FIG20, sets=["sensor.tilt_deg=25.0",
                                              "world.obstacles[0].center=[1.8, 0.1]"])
    between = cpsnav.run(other, tmp_path / "b", transport="inproc", duration=2.0,
                         record="summary")
    again = cpsnav.run(cpsnav.load_scenario(FIG20), tmp_path / "c", transport="inproc",
                       duration=2.0, record="summary")
    assert first.completed and between.completed and again.completed
    assert between.content_hash != first.content_hash
    assert again.content_hash == first.content_hash
