"""The paper's scenarios under communication losses, replayed from fixed seeds: a controller
change that makes the robot worse (a collision, less clearance, a lost burst) fails here.

Runs are in-process and lockstep, so each gives the same summary on any machine; fig20's
content hash is pinned in cpsnav_golden.json (refresh: `pytest examples/ci
--cpsnav-update-golden`).
"""

from pathlib import Path

import pytest

from cpsnav.testing import expect

PAPER = Path(__file__).resolve().parents[2] / "configs" / "paper"
FIG19 = PAPER / "fig19_random_loss.yaml"
FIG20 = PAPER / "fig20_burst_loss.yaml"
CMD = "links[controller.cmd->plant.cmd]"


def test_fig20_burst_loss_holds_and_avoids(cpsnav_run):
    """Within 10 s only the 4-6 s burst falls: 20 commands lost in a row, one loss hold."""
    summary = cpsnav_run(FIG20, "run.duration_s=10")
    expect(summary, "status == completed", "collided == false", "min_clearance_m > 0.1",
           f"{CMD}.max_burst >= 20", "monitor.loss_hold_count == 1")


@pytest.mark.parametrize("seed", [1, 2])
def test_fig19_random_loss_avoids(cpsnav_run, seed):
    """Low random losses on both wireless links: the obstacle is passed, whatever falls."""
    summary = cpsnav_run(FIG19, "run.duration_s=10", seed=seed)
    expect(summary, "status == completed", "collided == false", "min_clearance_m > 0.1",
           f"{CMD}.dropped > 0 and {CMD}.max_burst <= 5")


def test_fig20_replays_its_golden_hash(cpsnav_run, cpsnav_golden):
    """Any change in what the robot does (a message, a loss fate) changes the hash."""
    summary = cpsnav_run(FIG20, "run.duration_s=8", seed=1)
    cpsnav_golden.check("fig20_burst_loss_8s_seed1", summary)
