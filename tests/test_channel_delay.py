"""Delay distributions, the down-sampler, the receiver policy and fate records."""

import math
from statistics import NormalDist

import numpy as np
import pytest
from numpy.testing import assert_allclose

from channel.delay import DelayModel
from channel.records import FateRecord, LinkCounters
from channel.specs import EveryN, MaxHz, NoRate, ReceiverSpec, parse_delay_spec
from channel.timing import RateLimiter, ReceiverPolicy
from cpsnav.errors import ConfigError

N = 20_000
# Dvoretzky-Kiefer-Wolfowitz: P(sup |F_n - F| > eps) <= 2 exp(-2 n eps^2); confidence 1 - 1e-6.
DKW_EPS = math.sqrt(math.log(2 / 1e-6) / (2 * N))


def _ks_distance(samples: np.ndarray, cdf) -> float:
    x = np.sort(samples)
    f = np.array([cdf(v) for v in x])
    i = np.arange(1, x.size + 1)
    return float(max(np.max(i / x.size - f), np.max(f - (i - 1) / x.size)))


def _normal_cdf(base, sigma, hi):
    nd = NormalDist(base, sigma)
    lo_mass, hi_mass = nd.cdf(0.0), (1.0 if hi is None else nd.cdf(hi))
    return lambda v: (nd.cdf(v) - lo_mass) / (hi_mass - lo_mass)


CASES = [
    ({"kind": "uniform", "base_s": 0.01, "jitter_s": 0.004}, lambda v: (v - 0.01) / 0.004),
    (
        {"kind": "normal", "base_s": 0.002, "sigma_s": 0.003, "max_s": 0.006},
        _normal_cdf(0.002, 0.003, 0.006),
    ),
    ({"kind": "normal", "base_s": 0.001, "sigma_s": 0.002}, _normal_cdf(0.001, 0.002, None)),
    (
        {"kind": "pareto", "base_s": 0.005, "shape": 2.5, "scale": 0.001},
        lambda v: 1 - (0.001 / (v - 0.005)) ** 2.5,
    ),
]


@pytest.mark.parametrize("data,cdf", CASES, ids=lambda c: c["kind"] if isinstance(c, dict) else "")
def test_delay_distribution_matches_its_cdf(data, cdf):
    model = DelayModel(parse_delay_spec(data), seed=7, link="cmd")
    delays = model.many(np.arange(N))
    assert _ks_distance(delays, cdf) <= DKW_EPS


def test_delay_support_is_exact():
    uni = DelayModel(parse_delay_spec(CASES[0][0]), 1, "a").many(np.arange(N))
    assert uni.min() >= 0.01 and uni.max() < 0.014
    norm = DelayModel(parse_delay_spec(CASES[1][0]), 1, "a").many(np.arange(N))
    assert norm.min() >= 0.0 and norm.max() <= 0.006
    par = DelayModel(parse_delay_spec(CASES[3][0]), 1, "a").many(np.arange(N))
    assert par.min() >= 0.006
    const = DelayModel(parse_delay_spec({"kind": "constant", "base_s": 0.02}), 1, "a")
    assert const.delay(123) == 0.02


def test_truncated_normal_mean():
    spec = parse_delay_spec(CASES[1][0])
    delays = DelayModel(spec, 3, "x").many(np.arange(N))
    # CLT bound at 1e-6 two-sided (z = 4.89); the truncated sd is below sigma_s
    assert abs(delays.mean() - spec.mean_s) <= 4.89 * spec.sigma_s / math.sqrt(N)


def test_delays_depend_on_seed_link_and_seq_only():
    spec = parse_delay_spec(CASES[0][0])
    a = DelayModel(spec, 5, "cmd")
    seqs = np.array([9000, 3, 17, 3])
    assert_allclose(a.many(seqs), [a.delay(int(s)) for s in seqs], rtol=0, atol=0)
    assert_allclose(DelayModel(spec, 5, "cmd").many(seqs), a.many(seqs), rtol=0, atol=0)
    assert not np.array_equal(DelayModel(spec, 6, "cmd").many(seqs), a.many(seqs))
    assert not np.array_equal(DelayModel(spec, 5, "odom").many(seqs), a.many(seqs))


@pytest.mark.parametrize(
    "data,needle",
    [
        ({"kind": "uniform", "jitter_s": 0}, "delay spec: jitter_s: Input should be greater th"),
        ({"kind": "constant", "base_s": -1}, "delay spec: base_s: Input should be greater than or"),
        ({"kind": "normal", "sigma_s": 1e-3, "base_s": 0.01, "max_s": 0.01}, "max_s must be >"),
        ({"kind": "pareto", "shape": -1, "scale": 1}, "delay spec: shape: Input should be greater"),
        ({"kind": "gamma"}, "does not match any of the expected tags"),
    ],
)
def test_delay_validation_names_parameter_and_range(data, needle):
    with pytest.raises(ConfigError, match="delay spec") as err:
        parse_delay_spec(data)
    assert needle in str(err.value)


def test_every_n_passes_every_nth():
    rl = RateLimiter(EveryN(n=3))
    assert [rl.accept(0.1 * i) for i in range(7)] == [True, False, False, True, False, False, True]
    none = RateLimiter(NoRate())
    assert all(none.accept(0.0) for _ in range(5))


def test_max_hz_downsamples_periodic_stream():
    rl = RateLimiter(MaxHz(hz=10.0))
    accepted = [i for i in range(30) if rl.accept(i / 30)]  # 30 Hz into 10 Hz
    assert accepted == list(range(0, 30, 3))


def test_max_hz_is_greedy_on_irregular_times():
    gen = np.random.default_rng(11)
    times = np.cumsum(gen.exponential(0.02, 500))
    rl = RateLimiter(MaxHz(hz=20.0))
    ok = np.array([rl.accept(float(t)) for t in times])
    kept = times[ok]
    assert np.all(np.diff(kept) >= 0.05 - 1e-9)
    # every skipped message came less than one period after the last kept one
    last_kept = kept[np.searchsorted(kept, times[~ok], side="right") - 1]
    assert np.all(times[~ok] - last_kept < 0.05)


def test_receiver_policies():
    s = 1_000_000_000  # ns
    hold = ReceiverPolicy(ReceiverSpec(kind="hold"), zero=(0.0, 0.0))
    assert hold.value(5 * s, None, None) == (0.0, 0.0)
    assert hold.value(100 * s, (0.3, 0.1), s) == (0.3, 0.1)
    assert hold.zero_from(s) is None
    zero = ReceiverPolicy(ReceiverSpec(kind="zero", timeout_s=0.1))
    assert zero.value(1_050_000_000, 2.0, s) == 2.0
    assert zero.value(1_150_000_000, 2.0, s) == 0.0
    watchdog = ReceiverPolicy(ReceiverSpec(kind="hold_then_zero", timeout_s=0.6), zero="stop")
    assert watchdog.zero_from(s) == 1_600_000_000
    assert watchdog.value(1_599_999_999, "go", s) == "go"
    assert watchdog.value(1_600_000_000, "go", s) == "stop"  # zero from t_last + timeout on


@pytest.mark.parametrize(
    "data", [{"kind": "hold", "timeout_s": 1.0}, {"kind": "zero"}, {"kind": "hold_then_zero"}]
)
def test_receiver_spec_checks_timeout(data):
    with pytest.raises(ValueError, match="timeout_s"):
        ReceiverSpec(**data)


def test_fate_record_round_trip():
    recs = [
        FateRecord("cmd", 3, 0.25, "delivered", "good", 0.2512),
        FateRecord("cmd", 4, 0.35, "dropped", "rate"),
        FateRecord("cmd", 5, 0.45, "late", "bad", 0.9),
    ]
    for r in recs:
        assert FateRecord.from_dict(r.to_dict()) == r
    with pytest.raises(ValueError, match="fate"):
        FateRecord.from_dict({**recs[0].to_dict(), "fate": "lost"})


def test_link_counters():
    fates = ["delivered", "dropped", "late", "dropped", "delivered", "dropped", "delivered"]
    states = ["g", "b", "b", "rate", "g", "b", "g"]
    c = LinkCounters()
    for i, (f, s) in enumerate(zip(fates, states, strict=True)):
        c.add(FateRecord("x", i, float(i), f, s, None if f == "dropped" else float(i)))
    assert (c.sent, c.delivered, c.dropped, c.late, c.rate_skipped) == (7, 3, 3, 1, 1)
    # the rate-skipped message neither breaks nor extends the burst: dropped, late, dropped
    assert c.max_burst == 2
    assert_allclose(c.loss_rate, 3 / 6, rtol=1e-12)
    assert c.to_dict()["loss_rate"] == c.loss_rate
