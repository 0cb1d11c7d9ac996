"""The paper's experiment configs on the in-process bus: Fig. 18 is collision-free, and the
Fig. 20 command losses fall exactly in the scripted windows 4-6 s and 17-21 s."""

from pathlib import Path

import pytest

from cpsnav.messages import Collision
from cpsnav.nodes import node_factory
from cpsnav.overrides import load_config
from cpsnav.runtime.inproc import run_inproc
from cpsnav.runtime.sink import ListSink

PAPER = Path(__file__).resolve().parent.parent / "configs" / "paper"
CMD = "controller.cmd->plant.cmd"


def run(name: str) -> ListSink:
    sink = ListSink()
    outcome = run_inproc(*node_factory(load_config(PAPER / name)), sink)
    assert outcome.status == "completed", outcome.error
    return sink


def test_fig18_runs_collision_free():
    sink = run("fig18_no_loss.yaml")
    assert not [e for e in sink.emits if isinstance(e.msg, Collision)]
    truth = [e.msg for e in sink.emits if e.port == "truth"]
    assert truth[-1].t == pytest.approx(30.0)
    assert min(m.clearance for m in truth) > 0.05
    assert all(r.fate == "delivered" for _, r in sink.fates)


def test_fig20_command_losses_fall_exactly_in_the_windows():
    sink = run("fig20_burst_loss.yaml")
    cmd = [r for edge, r in sink.fates if edge == CMD]
    assert len(cmd) == 301  # 10 Hz for 30 s, both ends included

    def in_window(t: float) -> bool:
        return 4.0 <= t < 6.0 or 17.0 <= t < 21.0

    lost = [r for r in cmd if r.fate != "delivered"]
    assert all(in_window(r.t_send) for r in lost)
    assert all(r.fate == "dropped" for r in cmd if in_window(r.t_send))
    assert len(lost) == 20 + 40  # every command sent in [4, 6) and [17, 21)
    # No other link loses anything in this config.
    assert all(r.fate == "delivered" for edge, r in sink.fates if edge != CMD)
    assert not [e for e in sink.emits if isinstance(e.msg, Collision)]
