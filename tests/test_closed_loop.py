"""The closed loop on the in-process bus: the demo course drives 30 s without collision,
reproducibly; a wall dead ahead is a recorded collision at the paper's input of (4), while
ours slows the robot enough to turn away; the fuzzy speed falls as the wall nears."""

from pathlib import Path

import numpy as np
import pytest

from cpsnav.config import Box, WorldConfig
from cpsnav.guidance import fuzzy_speed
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


def wall_ahead(speed_input, *overrides):
    """The demo robot for 12 s before a wall whose face is at x = 1.1 m."""
    overrides = [("run.duration_s", 12.0), ("guidance.speed_input", speed_input), *overrides]
    config = load_config(CONFIGS / "two_obstacles.yaml", overrides)
    wall = Box(center=(1.2, 0.0), size=(0.2, 3.0), height=0.8)
    return config.model_copy(update={"world": WorldConfig(obstacles=[wall])})


def test_wall_dead_ahead_is_a_recorded_collision(tmp_path):
    s = run(wall_ahead("centre"), tmp_path)
    # The wall fills the whole ROI: at the paper's input of (4) (full speed until the face is
    # 0.38 m ahead) the laws cannot steer around it in the 0.7 m seen.
    assert s["collided"] and s["collisions"][0]["obstacle"] == 0
    assert s["distance_travelled_m"] < 1.2  # the bumper stop held the robot at the wall


def test_slowed_by_the_obstacle_input_it_turns_away_from_the_wall(tmp_path):
    s = run(wall_ahead("obstacle"), tmp_path)  # ours: 0.049 m/s from 0.64 m, time to turn
    assert not s["collided"] and s["min_clearance_m"] > 0.15


def test_fuzzy_speed_falls_as_a_wall_ahead_nears(tmp_path):
    # Ours (guidance.speed_input "obstacle"): with near-zero gains the robot drives straight
    # at the wall. The ROI sees the face from about 0.70 m, where the input of (4) is about
    # 0.82 m (camera z), and it reaches the Near shoulder of (4) (z <= 0.75 m: v_d =
    # fuzzy_speed(0.75)) at about 0.63 m: v_d spans only 0.049-0.061 m/s, not Fig. 9's range.
    gains = [("run.duration_s", 6.0), ("guidance.kappa1", 1e-6), ("guidance.kappa2", 1e-6)]
    assert not run(wall_ahead("obstacle", *gains), tmp_path)["collided"]
    rec = read_run(tmp_path / "run.mcap")
    desired = rec.table("cpsnav.Desired", "t", "v_d")
    truth = rec.table("cpsnav.Truth", "t", "x")
    v_d = desired["v_d"]
    ahead = 1.1 - np.interp(desired["t"], truth["t"], truth["x"])  # to the face, m
    seen = np.flatnonzero(v_d < fuzzy_speed(3.0))
    first, floor = seen[0], fuzzy_speed(0.75)
    assert (v_d[:first] == fuzzy_speed(3.0)).all() and ahead[first] == pytest.approx(0.7, abs=0.02)
    assert len(np.unique(v_d[seen])) >= 15  # not just two values
    assert v_d[seen].min() == floor and v_d[seen].max() < fuzzy_speed(0.82) < 0.062
    # The approach: each frame nearer the face than the one before, each v_d lower.
    approach = slice(first, first + np.argmax(v_d[first:] == floor) + 1)
    assert len(v_d[approach]) >= 6
    assert (np.diff(ahead[approach]) < 0).all() and (np.diff(v_d[approach]) < 0).all()
