"""The monitor on closed-loop runs: loss holds and only those in the headline, the command's
own state at t, the three checks and their margins recomputed independently, the watchdog,
the sign-blindness of (54)-(57), the records and their release."""

import math
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from cpsnav import api
from cpsnav.config import MonitorConfig
from cpsnav.messages import Reference, Truth
from cpsnav.model import unicycle_step
from cpsnav.nodes import make_node
from cpsnav.record.read import read_run
from cpsnav.runtime.mock import MockBus, delivery
from cpsnav.stability import Condition, reaching_conditions, signed_conditions

CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "paper"
CMD = "graph.edges[controller.cmd->plant.cmd].channel"
K1, K2 = 5.0, 2.0
H = 0.01  # the plant step, s


def run(tmp_path_factory, name: str, *sets: str) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp(name.split(".")[0])
    config = api.load_scenario(CONFIGS / name, sets=list(sets))
    return api.run(config, out, transport="inproc").data, out


def samples(out: Path) -> list[dict]:
    return read_run(out / "run.mcap").of_schema("cpsnav.MonitorSample")


@pytest.fixture(scope="module")
def fig20(tmp_path_factory):
    return run(tmp_path_factory, "fig20_burst_loss.yaml")


@pytest.fixture(scope="module")
def ideal(tmp_path_factory):
    """Fig. 20 with ideal actuation: the applied speeds are the held command."""
    return run(tmp_path_factory, "fig20_burst_loss.yaml", "robot.limits.enabled=false")


def test_no_loss_no_loss_hold(tmp_path_factory):
    s, out = run(tmp_path_factory, "fig18_no_loss.yaml")
    mon = s["monitor"]
    assert mon["loss_hold_count"] == 0 and mon["loss_holds"] == []
    assert mon["failed"] == {"paper": 0, "reaching": 0, "signed": 0}
    assert mon["shortest_first_fail_s"] == {"paper": None, "reaching": None, "signed": None}
    # every plant step is still watched, and the normal gaps are judged apart
    assert mon["theorems"]["samples"] == 3000
    assert mon["diagnostics"]["normal_gap_samples"] > 2500
    assert not any(row["loss"] for row in samples(out))


def test_fig20_has_exactly_its_two_bursts_as_loss_holds(fig20):
    s, out = fig20
    holds = s["monitor"]["loss_holds"]
    # the last commands delivered before [4, 6) and [17, 21) are those of 3.9 and 16.9 s
    assert [(h["t_cmd_s"], h["start_s"]) for h in holds] == [(3.9, 3.91), (16.9, 16.91)]
    assert_allclose([h["length_s"] for h in holds], [2.1, 4.1], atol=1e-9)
    assert [h["samples"] for h in holds] == [210, 410]  # every plant step up to the arrival
    rows = samples(out)
    assert sum(r["loss"] for r in rows) == 620
    for h in holds:  # a loss hold's samples carry it, and none other does
        inside = [r for r in rows if r["loss"] and r["hold_start_s"] == h["start_s"]]
        assert len(inside) == h["samples"]
        assert min(r["t"] for r in inside) == pytest.approx(h["start_s"] + H)


def test_fig20_paper_and_reaching_fail_at_once_by_the_odometry_latency(fig20):
    # The controller's errors come from the odometry of one plant step before t, so on
    # truth the robot is v h further on: s1 = v h where the controller saw s1 = 0. Both
    # printed checks ask s1 to shrink at k1 tanh s1 from the first step on; the held command
    # does not, so they fail at once with a margin of about -k1 tanh(v h).
    s, out = fig20
    first = s["monitor"]["loss_holds"][0]
    assert first["checks"]["paper"]["first_fail_s"] == pytest.approx(0.02)
    assert first["checks"]["reaching"]["first_fail_s"] == pytest.approx(0.02)
    [row] = [r for r in samples(out) if r["t"] == pytest.approx(first["start_s"] + H)]
    assert row["margin_paper"] == pytest.approx(-K1 * math.tanh(first["v_held"] * H), rel=0.05)
    assert row["s1"] == pytest.approx(first["v_held"] * H, rel=0.05)
    # the signed check leaves that offset inside its boundary layer: the straight 2.1 s hold
    # passes; on the 4.1 s one s2 leaves the layer and grows the wrong way
    assert first["checks"]["signed"]["first_fail_s"] is None
    assert first["peak_abs_s1"] < 0.01 and first["recovery_s"] == 0.0
    second = s["monitor"]["loss_holds"][1]
    assert 0.5 < second["checks"]["signed"]["first_fail_s"] < second["length_s"]
    assert second["peak_abs_s2"] > 0.01
    assert s["monitor"]["failed"] == {"paper": 2, "reaching": 2, "signed": 1}


def test_a_burst_over_the_avoidance_turn_fails_signed_well_inside_the_hold(tmp_path_factory):
    s, _ = run(tmp_path_factory, "fig20_burst_loss.yaml",
               f"{CMD}.loss=[{{kind: outages, windows: [[6.3, 8.3]]}}]")
    [hold] = s["monitor"]["loss_holds"]
    assert hold["t_cmd_s"] == 6.2 and hold["length_s"] == pytest.approx(2.1)
    assert hold["checks"]["signed"]["first_fail_s"] < 0.25 * hold["length_s"]
    assert hold["checks"]["signed"]["min_margin"] < -1.0
    assert hold["peak_abs_s2"] > 0.3
    assert s["collided"]


def test_51_holds_at_the_first_sample_of_every_loss_hold_with_ideal_actuation(ideal):
    # (51): ds1/dt(t + dt) = e1(dt) - k1 tanh s1(t), with s1(t) the controller's own, i.e.
    # the printed check and (54) have the same margin when the actuator applies the command.
    s, out = ideal
    refs = {r["t"]: r for r in read_run(out / "run.mcap").of_schema("cpsnav.Reference")}
    rows = [r for r in samples(out) if r["loss"]]
    assert s["monitor"]["loss_hold_count"] == 2
    for hold in s["monitor"]["loss_holds"]:
        ref = refs[hold["t_cmd_s"]]
        s1_t = ref["x_e"] - ref["y_e"]  # (28) at t, the controller's errors
        row = next(r for r in rows if r["hold_start_s"] == hold["start_s"])
        assert abs(row["ds1"] - (row["e1"] - K1 * math.tanh(s1_t))) <= 1e-9
    for row in rows:
        assert row["margin_paper"] == pytest.approx(
            min(row["rhs56"] - row["e1"], row["rhs57"] - row["lhs57"]), abs=1e-15)
        assert abs((row["rhs56"] - row["e1"]) - (row["rhs54"] - row["ds1"])) <= 1e-9


def _errors(pose, ref):
    """(25), written out here: actual minus reference in the robot's frame."""
    (x, y, th), (xd, yd, thd) = pose, ref
    c, s = math.cos(th), math.sin(th)
    return c * (x - xd) + s * (y - yd), -s * (x - xd) + c * (y - yd), th - thd


def test_paper_margins_recomputed_from_the_truth_and_reference_streams(fig20):
    s, out = fig20
    rec = read_run(out / "run.mcap")
    truth = rec.of_schema("cpsnav.Truth")
    refs = rec.of_schema("cpsnav.Reference")
    hold = s["monitor"]["loss_holds"][1]
    at_t = next(r for r in refs if r["t"] == hold["t_cmd_s"])
    xe0, ye0, te0 = at_t["x_e"], at_t["y_e"], at_t["theta_e"]
    w_held, vd0, wd0 = at_t["w"], at_t["v_d"], at_t["w_d"]
    assert w_held == hold["w_held"]
    mine = {}
    end = hold["start_s"] + hold["length_s"]
    for tr in truth:
        if not hold["start_s"] < tr["t"] <= end + 1e-9:
            continue
        r = max((r for r in refs if r["t"] <= tr["t"] + 1e-12), key=lambda r: r["t"])
        pose_d = unicycle_step(r["x_d"], r["y_d"], r["theta_d"], r["v_d"], r["w_d"],
                               tr["t"] - r["t"])  # (24)
        xe, ye, te = _errors((tr["x"], tr["y"], tr["theta"]), pose_d)
        e1 = (w_held * (ye + xe) - r["v_d"] * (math.cos(te) + math.sin(te))
              - w_held * (ye0 + xe0) + vd0 * (math.cos(te0) + math.sin(te0)))
        e2 = -r["w_d"] + wd0
        s1a, s2a, s1b, s2b = xe0 - ye0, -xe0 + ye0 + te0, xe - ye, -xe + ye + te
        rhs56 = K1 * (math.tanh(s1a) - math.tanh(s1b))
        rhs57 = K1 * (math.tanh(s1b) - math.tanh(s1a)) + K2 * (math.tanh(s2a) - math.tanh(s2b))
        mine[round(tr["t"], 6)] = min(rhs56 - e1, rhs57 - (e2 - e1))
    theirs = {round(r["t"], 6): r["margin_paper"] for r in samples(out)
              if r["loss"] and r["hold_start_s"] == hold["start_s"]}
    assert len(mine) == hold["samples"] == 410 and mine.keys() == theirs.keys()
    assert max(abs(mine[t] - theirs[t]) for t in mine) <= 1e-9
    assert min(mine.values()) == pytest.approx(hold["checks"]["paper"]["min_margin"], abs=1e-9)


def test_the_watchdog_voids_what_follows_it(tmp_path_factory):
    s, out = run(tmp_path_factory, "fig20_burst_loss.yaml",
                 f"{CMD}.receiver={{kind: hold_then_zero, timeout_s: 0.6}}")
    for hold in s["monitor"]["loss_holds"]:
        assert hold["watchdog_fired"] and hold["watchdog_s"] == pytest.approx(0.6)
        assert hold["void_samples"] == hold["samples"] - 59  # judged: 0.01 to 0.59 s
        assert hold["v_applied"][0] == 0.0  # the robot stopped
        for check in hold["checks"].values():
            assert check["min_margin_at_s"] is None or check["min_margin_at_s"] < 0.62
    void = [r for r in samples(out) if r["void"]]
    assert void and not any(r["fail_paper"] or r["fail_signed"] for r in void)
    assert all(r["margin_paper"] is None for r in void)


def test_54_is_blind_to_the_sign_of_s1_and_the_signed_check_is_not():
    # s1 = -0.5 (x_e = -0.5): the reaching law asks ds1/dt = k1 |tanh s1| > 0 (back to 0).
    err = (-0.5, 0.0, -0.5)
    runaway = -10.0  # ds1/dt: s1 runs away from 0
    c54, _ = reaching_conditions(err, runaway, 0.0, K1, K2)
    assert c54.holds  # (54): -10 <= k1 |tanh s1|, satisfied
    c1, _ = signed_conditions(err, runaway, 0.0, K1, K2, layer=0.01)
    assert not c1.holds and c1.lhs == pytest.approx(10.0 + K1 * math.tanh(0.5))
    converging = K1 * math.tanh(0.5)  # exactly the reaching law
    c1, _ = signed_conditions(err, converging, 0.0, K1, K2, layer=0.01)
    assert c1.lhs == pytest.approx(0.0, abs=1e-15)
    # inside the boundary layer the signed check does not judge
    assert signed_conditions((0.004, 0.0, 0.004), 1.0, 1.0, K1, K2, layer=0.01) == (None, None)


def test_a_failure_is_beyond_the_tolerance():
    cfg = MonitorConfig()
    assert not Condition(1.0 + 1e-7, 1.0).fails(cfg.eps_abs, cfg.eps_rel)  # round-off
    assert Condition(1.01, 1.0).fails(cfg.eps_abs, cfg.eps_rel)
    assert Condition(2e-9, 0.0).fails(cfg.eps_abs, cfg.eps_rel)
    assert Condition(0.2, 0.5).margin == pytest.approx(0.3)


def test_a_hold_whose_arrival_the_monitor_never_saw_is_not_judged():
    ms = 1_000_000
    node = make_node("monitor", api.load_scenario(CONFIGS / "fig20_burst_loss.yaml"))
    bus = MockBus(node)
    ref = Reference(0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0)

    def truth(t):  # the command of 0.0 s arrived at 0.01 s; that sample was lost
        return Truth(t, 0.2 * t, 0.0, 0.0, 0.2, 0.0, 0.01, 0.0, 0.2, 0.0, False, math.inf)

    out = bus.step(30 * ms, [delivery("reference", ref), delivery("truth", truth(0.02))])
    out += bus.step(40 * ms, [delivery("truth", truth(0.03))])
    assert node.missed_holds == 1
    assert [e.msg.judged for e in out] == [False, False]  # watched, not judged
