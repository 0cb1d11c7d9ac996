"""Section VII's cases as process graphs (configs/paper/section7_*.yaml): the scripted
guidance, and the graph against the continuous-time reproduction (cpsnav.paper.sim)."""

from pathlib import Path

import numpy as np
import pytest

from cpsnav.config import load_scenario
from cpsnav.control import tracking_error
from cpsnav.control.paths import random_path
from cpsnav.launch import run
from cpsnav.messages import Desired
from cpsnav.nodes import make_node
from cpsnav.paper import sim
from cpsnav.record.read import read_run

DURATION_S = 6.0  # past the sliding time (about 3.7 s)


def test_scripted_guidance_emits_its_path_at_every_step_without_frames():
    config = load_scenario(sim.section7_files()["random"])
    node = make_node("guidance", config)
    path = random_path(config.guidance.script.seed)
    rng = np.random.default_rng(0)
    speeds = set()
    for t_ns in (0, 33_333_333, 66_666_667, 5_000_000_000):
        (emit,) = node.step(t_ns, [], rng)
        vd, wd, _ = path(t_ns / 1e9)
        assert emit.port == "desired" and emit.msg == Desired(t_ns / 1e9, vd, wd, 0.0, False)
        speeds.add((vd, wd))
    assert len(speeds) == 4  # the path moves


def _end_errors(out: Path) -> tuple[float, float, float]:
    """(x_e, y_e, theta_e) (25) of the recorded run at its last step."""
    rec = read_run(out / "run.mcap")
    truth = rec.messages["/plant/truth"][-1][1]
    ref = rec.messages["/controller/reference"][-1][1]
    return tracking_error((truth["x"], truth["y"], truth["theta"]),
                          (ref["x_d"], ref["y_d"], ref["theta_d"]))


@pytest.mark.parametrize("case", sim.CASES)
def test_the_graph_ends_where_the_continuous_loop_does(case, tmp_path):
    config = load_scenario(sim.section7_files()[case])
    config = config.model_copy(update={"run": config.run.model_copy(
        update={"duration_s": DURATION_S, "transport": "inproc"})})
    summary = run(config, tmp_path, status=False)
    assert summary["status"] == "completed", summary["error"]
    xe, ye, te = _end_errors(tmp_path)
    setup = sim.load_section7().model_copy(update={"duration_s": DURATION_S})
    ode = sim.simulate("switching_smc", case, setup)
    # 100 Hz sampling and one plant step of delay: within 6 % of the ODE's offset.
    assert xe == pytest.approx(float(ode["xe"][-1]), abs=0.06)
    assert ye == pytest.approx(float(ode["ye"][-1]), abs=0.06)
    assert abs(te) < 0.01
    if case == "circle":  # converges; the others keep z1 (42) on s1 = 0: x_e = y_e
        assert np.hypot(xe, ye) < 0.01
    else:
        assert np.hypot(xe, ye) > 1.0 and xe == pytest.approx(ye, abs=0.01)
