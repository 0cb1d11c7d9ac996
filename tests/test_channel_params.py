"""Loss rate / mean burst parameters of the Gilbert-Elliott kinds, and the `burst` kind (ours).

Tolerances of the long runs: for n = 200000 packets of the Gilbert model with loss 0.2 and mean
burst 4, the loss rate's SE is about 0.002 and the mean burst's about 0.035, so 0.01 and 0.2
are about 5 SE. For the timed model over 10000 s (about 2000 good/bad cycles) the time fraction
in bad has an SE of about 0.003; 0.02 is about 6 SE.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from channel import stats
from channel.config import ChannelConfig
from channel.link import Link
from channel.loss import build_loss, build_loss_stack
from channel.specs import Burst, GilbertElliott, TimedGilbertElliott, parse_loss_spec
from cpsnav.cli import main
from cpsnav.config import ScenarioConfig
from cpsnav.errors import ConfigError
from cpsnav.overrides import load_config

ROOT = Path(__file__).resolve().parent.parent
FIG20 = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
CMD = "controller.cmd->plant.cmd"
LOSS = f"graph.edges[{CMD}].channel.loss"
RATE_GE = {"kind": "gilbert_elliott", "loss_rate": 0.2, "mean_burst": 4}
N = 200_000


def model(data, seed=7, link="a->b"):
    return build_loss(parse_loss_spec(data), seed, link)


# --- gilbert_elliott: loss_rate and mean_burst ---------------------------------------------


def test_rate_form_converts_by_hand():
    spec = parse_loss_spec(RATE_GE)
    assert (spec.r, spec.p) == (0.25, 0.0625)  # exact in binary floating point
    assert (spec.loss_rate, spec.mean_burst, spec.loss_bad, spec.loss_good) == (0.2, 4, 1, 0)
    m = build_loss(spec, 7, "a->b")
    assert m.loss_rate == pytest.approx(0.2, rel=1e-9)
    assert m.mean_burst == pytest.approx(4.0, rel=1e-9)


def test_rate_form_long_run():
    s = stats.summarize(model(RATE_GE).decide_batch(np.arange(N))[0])
    assert abs(s["loss_rate"] - 0.2) <= 0.01, s
    assert abs(s["mean_burst"] - 4.0) <= 0.2, s


def test_both_forms_give_identical_fates():
    native = parse_loss_spec({"kind": "gilbert_elliott", "p": 0.0625, "r": 0.25})
    rate = parse_loss_spec(RATE_GE)
    assert (native.p, native.r) == (rate.p, rate.r)
    for seed, link in ((0, "a->b"), (5, "controller.cmd->plant.cmd")):
        a = build_loss(native, seed, link).decide_batch(np.arange(50_000))
        b = build_loss(rate, seed, link).decide_batch(np.arange(50_000))
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_loss_rate_zero_never_loses():
    spec = parse_loss_spec({"kind": "gilbert_elliott", "loss_rate": 0, "mean_burst": 3})
    assert (spec.p, spec.r) == (0.0, pytest.approx(1 / 3))
    assert not build_loss(spec, 1, "x").decide_batch(np.arange(10_000))[0].any()


def test_boundary_p_one_is_accepted():
    """loss_rate L needs mean_burst >= L / (1 - L): 0.75 with 3 gives p = 1 exactly."""
    spec = parse_loss_spec({"kind": "gilbert_elliott", "loss_rate": 0.75, "mean_burst": 3})
    assert spec.p == pytest.approx(1.0) and spec.p <= 1.0


def test_dump_holds_the_given_form_and_reloads():
    rate = parse_loss_spec(RATE_GE)
    native = parse_loss_spec({"kind": "gilbert_elliott", "p": 0.05, "r": 0.3})
    assert set(rate.model_dump()) == {"kind", "loss_rate", "mean_burst", "loss_bad", "loss_good"}
    assert set(native.model_dump()) == {"kind", "p", "r", "loss_bad", "loss_good"}
    for spec in (rate, native):
        assert parse_loss_spec(spec.model_dump()) == spec
        assert parse_loss_spec(json.loads(spec.model_dump_json())) == spec


@pytest.mark.parametrize(
    "data, words",
    [
        ({"kind": "gilbert_elliott", "loss_rate": 0.9, "mean_burst": 1},
         ["loss_rate 0.9 with mean_burst 1.0 is impossible", "p = ", "= 9 > 1",
          "mean_burst >= loss_rate / (1 - loss_rate) = 9"]),
        ({"kind": "gilbert_elliott", "p": 0.1, "r": 0.3, "loss_rate": 0.2},
         ["give p and r, or loss_rate and mean_burst, not both", "got p, r, loss_rate"]),
        ({"kind": "gilbert_elliott", "loss_rate": 0.2}, ["give p and r, or loss_rate and "
                                                        "mean_burst (got loss_rate)"]),
        ({"kind": "gilbert_elliott", "p": 0.1, "mean_burst": 2}, ["not both", "got p, mean_burst"]),
        ({"kind": "gilbert_elliott"}, ["(got neither)"]),
        ({**RATE_GE, "loss_bad": 0.8},
         ["loss_bad = 0.8 cannot go with loss_rate and mean_burst", "assumes loss_bad = 1 and "
          "loss_good = 0"]),
        ({**RATE_GE, "loss_good": 0.01}, ["loss_good = 0.01 cannot go with"]),
        ({**RATE_GE, "loss_rate": 1.0}, ["loss spec: loss_rate: Input should be less than 1"]),
        ({**RATE_GE, "loss_rate": -0.1}, ["loss_rate: Input should be greater than or equal"]),
        ({**RATE_GE, "mean_burst": 0.5}, ["mean_burst: Input should be greater than or equal "
                                          "to 1"]),
        ({**RATE_GE, "mean_burst": math.inf}, ["mean_burst: Input should be a finite number"]),
        ({"kind": "timed_gilbert_elliott", "loss_rate": 0.1},
         ["give mean_good_s and mean_bad_s, or loss_rate and mean_burst_s (got loss_rate)"]),
        ({"kind": "timed_gilbert_elliott", "loss_rate": 0.1, "mean_burst_s": 0.5,
          "mean_bad_s": 0.5}, ["not both"]),
        ({"kind": "timed_gilbert_elliott", "loss_rate": 0.1, "mean_burst_s": 0.5,
          "loss_bad": 0.9}, ["loss_bad = 0.9 cannot go with loss_rate and mean_burst_s"]),
        ({"kind": "timed_gilbert_elliott", "loss_rate": 1, "mean_burst_s": 0.5},
         ["loss_rate: Input should be less than 1"]),
        ({"kind": "timed_gilbert_elliott", "loss_rate": 0.1, "mean_burst_s": 0},
         ["mean_burst_s: Input should be greater than 0"]),
    ],
)
def test_refused_combinations_name_the_fields(data, words):
    with pytest.raises(ConfigError) as e:
        parse_loss_spec(data)
    for w in words:
        assert w in str(e.value), str(e.value)


def test_refused_combinations_are_validation_errors():
    with pytest.raises(ValidationError, match="loss_rate 0.9 with mean_burst 1.0 is impossible"):
        GilbertElliott(loss_rate=0.9, mean_burst=1)
    with pytest.raises(ValidationError, match="not both"):
        TimedGilbertElliott(mean_good_s=1, mean_bad_s=1, loss_rate=0.5)


@pytest.mark.parametrize(
    "loss, where, words",
    [
        ({"kind": "gilbert_elliott", "loss_rate": 0.9, "mean_burst": 1}, "loss[0]",
         ["loss_rate 0.9 with mean_burst 1.0 is impossible"]),
        ({**RATE_GE, "p": 0.1}, "loss[0]", ["not both", "p"]),
        ({**RATE_GE, "loss_bad": 0.5}, "loss[0]", ["loss_bad = 0.5 cannot go with"]),
        ({**RATE_GE, "mean_burst": 0}, "loss[0].mean_burst", ["greater than or equal to 1"]),
        ({"kind": "burst", "length_s": 1, "window": [15, 5]}, "loss[0]",
         ["burst.window must satisfy 0 <= a <= b < inf"]),
        ({"kind": "burst", "length_s": -1, "window": [5, 15]}, "loss[0].length_s",
         ["greater than or equal to 0"]),
    ],
)
def test_config_check_names_the_field_path(tmp_path, capsys, loss, where, words):
    data = yaml.safe_load(FIG20.read_text())
    data["graph"]["edges"][4]["channel"]["loss"] = [loss]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith(f"{bad}: "))
    assert line.startswith(f"{bad}: graph.edges[4].channel.{where}: "), line
    for w in words:
        assert w in line, line


def test_scenario_sweeps_the_rate_form(capsys):
    config = load_config(FIG20, [(LOSS, [dict(RATE_GE)]), (f"{LOSS}[0].loss_rate", 0.3)])
    [spec] = config.graph.edges[4].channel.loss
    assert (spec.loss_rate, spec.r, spec.p) == (0.3, 0.25, pytest.approx(0.25 * 0.3 / 0.7))
    assert ScenarioConfig.model_validate_json(config.model_dump_json(by_alias=True)) == config
    argv = ["config", "check", str(FIG20), "--set", f"{LOSS}=[{json.dumps(RATE_GE)}]"]
    assert main(argv) == 0
    assert "gilbert_elliott(loss_rate=0.2, mean_burst=4.0)" in capsys.readouterr().out


# --- timed_gilbert_elliott: loss_rate and mean_burst_s -------------------------------------


TIMED = {"kind": "timed_gilbert_elliott", "loss_rate": 0.1, "mean_burst_s": 0.5}


def test_timed_loss_rate_zero_survives_a_scenario_json_round_trip():
    config = load_config(FIG20, [(LOSS, [{**TIMED, "loss_rate": 0}])])
    assert ScenarioConfig.model_validate_json(config.model_dump_json(by_alias=True)) == config


def test_timed_rate_form_converts():
    spec = parse_loss_spec(TIMED)
    assert (spec.mean_bad_s, spec.mean_good_s) == (0.5, pytest.approx(4.5))
    assert build_loss(spec, 0, "x").loss_rate == pytest.approx(0.1)


def test_timed_rate_form_time_fraction_lost():
    m = model(TIMED, seed=3)
    t = np.arange(0.0, 10_000.0, 0.02)  # 50 Hz over 10000 s of simulated time
    lost, codes = m.decide_batch(np.arange(t.size), t)
    assert abs(lost.mean() - 0.1) <= 0.02
    np.testing.assert_array_equal(lost, codes == 1)  # loss_bad = 1, loss_good = 0
    edges = np.concatenate([[0.0], m._switch[m._switch <= t[-1]], [t[-1]]])
    in_bad = np.diff(edges)[1::2].sum() / t[-1]  # the exact time fraction, from the switches
    assert abs(in_bad - 0.1) <= 0.02


def test_timed_loss_rate_zero_is_never_bad():
    spec = parse_loss_spec({**TIMED, "loss_rate": 0})
    assert spec.mean_good_s == math.inf and spec.mean_bad_s == 0.5
    m = build_loss(spec, 2, "x")
    t = np.arange(0.0, 5000.0, 0.1)
    lost, codes = m.decide_batch(np.arange(t.size), t)
    assert not lost.any() and not codes.any() and m.loss_rate == 0.0
    assert m.sampled(30.0).p == 0.0
    assert spec.model_dump_json().count("Infinity") == 0  # the dump holds loss_rate 0
    assert parse_loss_spec(json.loads(spec.model_dump_json())) == spec
    with pytest.raises(ConfigError, match="mean_good_s must be finite; for a link that never "
                                          "goes bad give loss_rate: 0"):
        parse_loss_spec({"kind": "timed_gilbert_elliott", "mean_good_s": math.inf,
                         "mean_bad_s": 0.5})


# --- burst ---------------------------------------------------------------------------------


BURST = {"kind": "burst", "length_s": 1.5, "window": [5, 15]}


def test_burst_loses_exactly_its_window():
    m = model(BURST, seed=4, link=CMD)
    rng = np.random.default_rng(0)
    for t in (np.arange(900) / 30.0, np.sort(rng.uniform(0, 30, 5000))):
        lost, codes = m.decide_batch(np.arange(t.size), t)
        expected = (t >= m.start_s) & (t < m.start_s + 1.5)
        np.testing.assert_array_equal(lost, expected)
        np.testing.assert_array_equal(codes, expected)
    assert m.decide(0, m.start_s).state == "in_burst" and not m.decide(1, m.end_s).lost
    assert 5.0 <= m.start_s <= 15.0 and m.end_s == m.start_s + 1.5


def test_burst_start_depends_on_seed_and_link_only():
    starts = {seed: model(BURST, seed, CMD).start_s for seed in range(8)}
    assert all(5.0 <= s <= 15.0 for s in starts.values())
    assert len(set(starts.values())) == 8  # different seeds, different starts
    assert model(BURST, 3, CMD).start_s == starts[3]  # same seed and link, same start
    assert model(BURST, 3, "sensor.frame->guidance.frame").start_s != starts[3]
    stack = build_loss_stack([parse_loss_spec({"kind": "bernoulli", "p": 0}),
                              parse_loss_spec(BURST)], 3, CMD)
    assert stack.models[1].start_s == model(BURST, 3, f"{CMD}#1").start_s != starts[3]


def test_burst_length_zero_and_point_window():
    m = model({**BURST, "length_s": 0}, seed=1)
    t = np.arange(0.0, 20.0, 0.001)
    assert not m.decide_batch(np.arange(t.size), t)[0].any() and m.windows == []
    point = model({"kind": "burst", "length_s": 2, "window": [7, 7]})
    assert point.start_s == 7.0 and point.windows == [(7.0, 9.0)]


def test_burst_on_a_link_is_a_sweep_axis():
    config = load_config(FIG20, [(LOSS, [BURST]), ("run.seed", 2)])
    edge = config.graph.edges[4]
    assert edge.label == CMD and edge.channel.loss == [Burst(length_s=1.5, window=(5, 15))]
    link = Link(edge.label, edge.channel, config.run.seed)
    t = np.arange(300) / 10.0  # the 10 Hz command link
    dropped = np.array([link.send(float(x)).fate == "dropped" for x in t])
    start = model(BURST, 2, CMD).start_s
    np.testing.assert_array_equal(dropped, (t >= start) & (t < start + 1.5))
    assert Link(CMD, ChannelConfig(loss=[parse_loss_spec(BURST)]), 2).send(start).fate == (
        "dropped")


# --- cpsnav channel check ------------------------------------------------------------------


def check_cli(capsys, *argv):
    code = main(["channel", "check", *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_check_shows_both_forms(capsys):
    spec = "{kind: gilbert_elliott, loss_rate: 0.2, mean_burst: 4}"
    got = json.loads(check_cli(capsys, spec, "--n", "20000", "--seed", "1", "--json"))
    params = got["parameters"]
    assert params == {"p": pytest.approx(0.0625), "r": 0.25, "loss_rate": 0.2,
                      "mean_burst": 4.0, "given": ["loss_rate", "mean_burst"]}
    assert got["theory"]["loss_rate"] == pytest.approx(0.2)
    assert got["theory"]["mean_burst"] == pytest.approx(4.0)
    assert abs(got["loss_rate"] - 0.2) < 0.03
    text = check_cli(capsys, spec, "--n", "20000", "--seed", "1")
    assert "parameters  p 0.0625  r 0.25  loss_rate 0.2  mean_burst 4  (given: loss_rate, " \
           "mean_burst)" in text
    native = json.loads(check_cli(capsys, "{kind: gilbert_elliott, p: 0.05, r: 0.3}", "--n",
                                  "1000", "--json"))["parameters"]
    assert native["given"] == ["p", "r"]
    assert (native["loss_rate"], native["mean_burst"]) == (pytest.approx(0.05 / 0.35),
                                                           pytest.approx(1 / 0.3))


def test_check_timed_and_burst(capsys):
    timed = json.loads(check_cli(capsys, json.dumps(TIMED), "--n", "3000", "--json"))
    assert timed["parameters"] == {"mean_good_s": pytest.approx(4.5), "mean_bad_s": 0.5,
                                   "loss_rate": 0.1, "mean_burst_s": 0.5,
                                   "given": ["loss_rate", "mean_burst_s"]}
    got = json.loads(check_cli(capsys, json.dumps(BURST), "--n", "900", "--seed", "1",
                               "--rate-hz", "30", "--json"))
    params = got["parameters"]
    start = model(BURST, 1, "check").start_s
    assert params["start_s"] == start and params["end_s"] == start + 1.5
    assert params["window"] == [5.0, 15.0] and params["sent_s"] == [0.0, 899 / 30]
    t = np.arange(900) / 30
    assert got["lost"] == int(np.sum((t >= start) & (t < start + 1.5))) == got["max_burst"]
    assert got["theory"] == {"loss_rate": None, "mean_burst": None}
    text = check_cli(capsys, json.dumps(BURST), "--n", "900", "--seed", "1")
    assert f"start_s {start:.5g}" in text and "no long-run theory" in text
