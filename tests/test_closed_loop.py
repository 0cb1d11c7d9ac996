"""The closed loop on the in-process bus: the demo course drives 30 s without collision,
reproducibly; a wall dead ahead is a recorded collision."""

from pathlib import Path

import numpy as np
import pytest

from cpsnav.config import Box, WorldConfig
from cpsnav.nodes import node_factory
from cpsnav.overrides import load_config
from cpsnav.record import Recorder
from cpsnav.record.read import read_run
from cpsnav.runtime.inproc import run_inproc

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def run(config, out_dir):
    recorder = Recorder(out_dir, config, {})
    outcome = run_inproc(*node_factory(config), recorder)
    timing = {"mode": "lockstep", "transport": "inproc", "sim_time_s": outcome.sim_time_s,
              "wall_time_s": outcome.wall_time_s}
    return recorder.finish(outcome.status, outcome.error, timing)


@pytest.fixture(scope="module")
def course(tmp_path_factory):
    config = load_config(CONFIGS / "two_obstacles.yaml")
    out = tmp_path_factory.mktemp("course")
    return config, out, run(config, out)


def test_two_obstacles_30s_without_collision(course):
    _, _, s = course
    assert s["status"] == "completed"
    assert s["sim_time_s"] == pytest.approx(30.0)
    assert not s["collided"]
    assert s["min_clearance_m"] > 0.05
    assert s["distance_travelled_m"] > 5.0  # it drove past both obstacles, not stood still


def test_guidance_turned_once_per_obstacle(course):
    _, out, _ = course
    w_d = read_run(out / "run.mcap").table("cpsnav.Desired", "w_d")["w_d"]
    turning = w_d != 0
    starts = np.flatnonzero(turning[1:] & ~turning[:-1])
    assert len(starts) == 2


def test_same_seed_same_content(course, tmp_path):
    config, _, first = course
    assert run(config, tmp_path)["content_hash"] == first["content_hash"]


def test_wall_dead_ahead_is_a_recorded_collision(tmp_path):
    config = load_config(CONFIGS / "two_obstacles.yaml", [("run.duration_s", 12.0)])
    wall = Box(center=(1.2, 0.0), size=(0.2, 3.0), height=0.8)
    config = config.model_copy(update={"world": WorldConfig(obstacles=[wall])})
    s = run(config, tmp_path)
    # The wall fills the whole ROI: the laws cannot steer around it in the 0.7 m seen.
    assert s["collided"] and s["collisions"][0]["obstacle"] == 0
    assert s["distance_travelled_m"] < 1.2  # the bumper stop held the robot at the wall
