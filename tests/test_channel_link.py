"""Link decisions (rate, loss, delay, FIFO, deadline) and the shim config."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from channel.config import LinkConfig, load_shim_config, parse_shim_config
from channel.delay import DelayModel
from channel.link import Link
from channel.loss import build_loss_stack
from channel.records import LinkCounters
from cpsnav.errors import ConfigError

Z = 4.89  # two-sided normal quantile for confidence 1 - 1e-6


def _link(**fields) -> LinkConfig:
    return LinkConfig(name=fields.pop("name", "cmd"), source="r/in", destination="r/out", **fields)


def _run(config: LinkConfig, seed: int, times) -> list:
    link = Link(config.name, config, seed)
    return [link.send(float(t)) for t in times]


JITTER = {"kind": "uniform", "base_s": 0.01, "jitter_s": 0.2}
TIMES = np.arange(2000) * 0.01  # 100 Hz against up to 200 ms of jitter: plenty of overtaking


def test_fifo_delivery_is_the_running_max():
    cfg = _link(delay=JITTER, loss=[{"kind": "bernoulli", "p": 0.2}])
    recs = _run(cfg, 3, TIMES)
    delays = DelayModel(cfg.delay, 3, "cmd")
    horizon = -math.inf
    for r in recs:
        if r.fate == "dropped":
            assert r.t_deliver is None
            continue
        horizon = max(r.t_send + delays.delay(r.seq), horizon)
        assert r.t_deliver == horizon
    arrivals = [r.t_deliver for r in recs if r.t_deliver is not None]
    assert arrivals == sorted(arrivals)


def test_reorder_keeps_the_raw_delay():
    cfg = _link(delay=JITTER, reorder=True)
    recs = _run(cfg, 3, TIMES)
    delays = DelayModel(cfg.delay, 3, "cmd").many(np.arange(len(TIMES)))
    assert_allclose([r.t_deliver for r in recs], TIMES + delays, rtol=0, atol=1e-12)
    assert np.any(np.diff([r.t_deliver for r in recs]) < 0)  # some message overtakes


def test_deadline_marks_late_exactly():
    cfg = _link(delay=JITTER, deadline_s=0.15)
    recs = _run(cfg, 5, TIMES)
    late = [r.t_deliver > r.t_send + 0.15 for r in recs]
    assert [r.fate for r in recs] == ["late" if x else "delivered" for x in late]
    assert 0 < sum(late) < len(recs)
    c = LinkCounters()
    for r in recs:
        c.add(r)
    assert c.late == sum(late) and c.dropped == 0


def test_loss_fates_follow_the_loss_model_by_seq():
    spec = {"kind": "gilbert_elliott", "p": 0.05, "r": 0.3, "loss_bad": 1.0, "loss_good": 0.0}
    cfg = _link(loss=[spec])
    recs = _run(cfg, 9, TIMES)
    model = build_loss_stack(list(cfg.loss), 9, "cmd")
    for r in recs:
        d = model.decide(r.seq, r.t_send)
        assert (r.fate == "dropped", r.state) == (d.lost, d.state)


def test_every_n_skips_at_the_sender_and_feeds_the_loss_model_in_order():
    cfg = _link(rate={"kind": "every_n", "n": 3}, loss=[{"kind": "bernoulli", "p": 0.3}])
    recs = _run(cfg, 1, TIMES)
    model = build_loss_stack(list(cfg.loss), 1, "cmd")
    for r in recs:
        if r.seq % 3:
            assert (r.fate, r.state) == ("dropped", "rate")
        else:
            assert (r.fate == "dropped") == model.decide(r.seq // 3, r.t_send).lost


def test_max_hz_with_outages_by_time():
    cfg = _link(rate={"kind": "max_hz", "hz": 10}, loss=[{"kind": "outages", "windows": [[4, 6]]}])
    times = np.arange(30 * 10) / 30  # 30 Hz for 10 s
    recs = _run(cfg, 0, times)
    passed = [r for r in recs if r.state != "rate"]
    assert [r.seq for r in passed] == list(range(0, len(times), 3))
    lost = [r.seq for r in passed if r.fate == "dropped"]
    assert lost == [s for s in range(0, len(times), 3) if 4 <= times[s] < 6]


def test_bernoulli_loss_rate_behind_a_downsampler():
    p, n = 0.3, 40_000
    cfg = _link(rate={"kind": "every_n", "n": 2}, loss=[{"kind": "bernoulli", "p": p}])
    counters = LinkCounters()
    for r in _run(cfg, 21, np.arange(n) * 1e-3):
        counters.add(r)
    entered = n // 2
    assert counters.rate_skipped == n - entered
    assert abs(counters.loss_rate - p) <= Z * math.sqrt(p * (1 - p) / entered)


def test_same_seed_same_fates_different_seed_different():
    cfg = _link(delay=JITTER, loss=[{"kind": "bernoulli", "p": 0.3}], deadline_s=0.15)
    a, b, c = (_run(cfg, s, TIMES) for s in (4, 4, 5))
    assert a == b
    assert [r.fate for r in a] != [r.fate for r in c]
    other = _run(_link(name="odom", delay=JITTER, loss=[{"kind": "bernoulli", "p": 0.3}]), 4, TIMES)
    assert [r.fate == "dropped" for r in other] != [r.fate == "dropped" for r in a]


def test_send_time_must_not_decrease():
    link = Link("cmd", _link(), 0)
    link.send(1.0)
    with pytest.raises(ValueError, match="t_send must not decrease"):
        link.send(0.5)


@pytest.mark.parametrize("fields", [{}, {"delay": {"kind": "constant", "base_s": 0.0},
                                         "loss": []}])
def test_an_ideal_link_gives_the_records_its_models_give(fields):
    times = [0.0, 0.0, 0.01, 0.01, 0.02, 1.5]  # equal send times included
    short, modelled = Link("cmd", _link(**fields), 3), Link("cmd", _link(**fields), 3)
    assert short._ideal
    modelled._ideal = False  # every message through the down-sampler, loss stack and delay
    assert [short.send(t) for t in times] == [modelled.send(t) for t in times]
    assert not Link("cmd", _link(delay={"kind": "constant", "base_s": 0.001}), 3)._ideal
    assert not Link("cmd", _link(deadline_s=0.1), 3)._ideal


# --- config ------------------------------------------------------------------------------


def _cfg(**over):
    base = {"links": [{"name": "cmd", "source": "r/cmd/in", "destination": "r/cmd/out"}]}
    return {**base, **over}


def test_config_loads_yaml(tmp_path):
    path = tmp_path / "shim.yaml"
    path.write_text(
        "seed: 3\nzenoh: {listen: ['tcp/127.0.0.1:7447']}\nlinks:\n"
        "  - {name: cmd, source: r/cmd/in, destination: r/cmd/out,\n"
        "     loss: [{kind: bernoulli, p: 0.1}], delay: {kind: normal, sigma_s: 0.002},\n"
        "     rate: {kind: max_hz, hz: 10}, receiver: {kind: hold_then_zero, timeout_s: 0.6}}\n"
    )
    cfg = load_shim_config(path)
    assert cfg.seed == 3 and cfg.links[0].rate.hz == 10 and cfg.ready_key == "cpsnav/ready/shim"


@pytest.mark.parametrize(
    "data,needle",
    [
        (_cfg(links=[]), "links: List should have at least 1 item"),
        (_cfg(extra=1), "extra: Extra inputs are not permitted"),
        (_cfg(zenoh={"listen": ["tcp/10.0.0.1:7447"]}), "zenoh.listen: Value error, expected 'tcp"),
        (_cfg(zenoh={"connect": ["tcp/127.0.0.1:0"]}), "PORT in [1, 65535]"),
        (
            _cfg(links=[{"name": "a", "source": "x/*", "destination": "y"}]),
            "links[0].source: Value error",
        ),
        (
            _cfg(links=[{"name": "a", "source": "x", "destination": "y", "deadline_s": 0}]),
            "links[0].deadline_s: Input should be greater than 0",
        ),
        (
            _cfg(links=[{"name": "a", "source": "x", "destination": "y", "loss": [{"kind": "x"}]}]),
            "links[0].loss[0]",
        ),
        (
            _cfg(links=[{"name": "a", "source": "x", "destination": "y"}] * 2),
            "link names must be unique; repeated: ['a']",
        ),
        (
            _cfg(
                links=[
                    {"name": "a", "source": "x", "destination": "y"},
                    {"name": "b", "source": "y", "destination": "z"},
                ]
            ),
            "the shim would feed itself",
        ),
    ],
)
def test_config_errors_name_the_field(data, needle):
    with pytest.raises(ConfigError) as err:
        parse_shim_config(data, "shim.yaml")
    assert "shim.yaml: " in str(err.value) and needle in str(err.value)
