"""Loss models: statistics against theory, exact scripted models, validation, netem semantics.

Statistical bounds: the realized loss rate and mean burst of a Markov model are asymptotically
normal with a covariance derived from the model (Kemeny-Snell fundamental matrix of the chain of
(previous packet, this packet) pairs, `channel.loss.theory.asymptotic_cov`; the mean burst by the
delta method for lost / burst-starts). Each check is two-sided at 99.9 % (z = 3.29).
"""

import itertools
import math

import numpy as np
import pytest

from channel import stats
from channel.loss import build_loss, build_loss_stack
from channel.loss.markov import FourState, GilbertElliott
from channel.loss.theory import asymptotic_cov
from channel.loss.timed import TimedGilbertElliott
from channel.seeding import DrawStream
from channel.specs import parse_loss_spec
from cpsnav.errors import ConfigError

Z999 = 3.29  # two-sided 99.9 % normal quantile
U32 = 2**32 - 1


def model(data, seed=7, link="a->b"):
    return build_loss(parse_loss_spec(data), seed, link)


def pair_chain(P, e):
    """Chain of X_n = (s_n, l_n) pairs (Y_n = (X_{n-1}, X_n)) and F = [lost_n, burst start_n]."""
    k = len(P)
    PX = np.zeros((2 * k, 2 * k))
    for s, o, s2, o2 in itertools.product(range(k), range(2), range(k), range(2)):
        PX[2 * s + o, 2 * s2 + o2] = P[s, s2] * (e[s2] if o2 else 1 - e[s2])
    m = 2 * k
    PY = np.zeros((m * m, m * m))
    F = np.zeros((m * m, 2))
    for x, x2 in itertools.product(range(m), range(m)):
        PY[x * m + x2, x2 * m : (x2 + 1) * m] = PX[x2]
        F[x * m + x2] = (x2 % 2, (1 - x % 2) * (x2 % 2))
    return PY, F


def bands(P, e, n):
    """(loss rate, its SE, mean burst, its SE) for n packets of the chain (P, e)."""
    PY, F = pair_chain(np.asarray(P, float), np.asarray(e, float))
    start = int(np.argmax(PY.sum(axis=1) > 0))
    mu, S = asymptotic_cov(PY, F, start)
    ratio = mu[0] / mu[1]
    var_ratio = (S[0, 0] - 2 * ratio * S[0, 1] + ratio**2 * S[1, 1]) / mu[1] ** 2
    return mu[0], math.sqrt(S[0, 0] / n), ratio, math.sqrt(var_ratio / n)


def assert_stats(lost, m, P, e):
    n = lost.size
    rate, rate_se, burst, burst_se = bands(P, e, n)
    np.testing.assert_allclose(m.loss_rate, rate, rtol=1e-9)
    np.testing.assert_allclose(m.mean_burst, burst, rtol=1e-9)
    s = stats.summarize(lost)
    assert abs(s["loss_rate"] - rate) <= Z999 * rate_se, (s["loss_rate"], rate, rate_se)
    assert abs(s["mean_burst"] - burst) <= Z999 * burst_se, (s["mean_burst"], burst, burst_se)


N = 200_000
SEQS = np.arange(N)


@pytest.mark.parametrize("p", [0.02, 0.3])
def test_bernoulli_rate_and_burst(p):
    m = model({"kind": "bernoulli", "p": p})
    lost, _ = m.decide_batch(SEQS)
    assert_stats(lost, m, [[1.0]], [p])
    np.testing.assert_allclose(m.mean_burst, 1 / (1 - p), rtol=1e-12)


@pytest.mark.parametrize(
    "p, r, lb, lg",
    [(0.05, 0.3, 1.0, 0.0), (0.3, 0.05, 0.8, 0.1), (0.1, 0.4, 0.6, 0.05), (0.2, 0.2, 0.5, 0.5)],
)
def test_gilbert_elliott_rate_and_burst(p, r, lb, lg):
    m = model({"kind": "gilbert_elliott", "p": p, "r": r, "loss_bad": lb, "loss_good": lg})
    lost, _ = m.decide_batch(SEQS)
    assert_stats(lost, m, m.P, m.e)
    np.testing.assert_allclose(m.loss_rate, (r * lg + p * lb) / (p + r), rtol=1e-9)
    if lg == 0.0:
        np.testing.assert_allclose(m.mean_burst, 1 / (1 - (1 - r) * lb), rtol=1e-9)


@pytest.mark.parametrize(
    "params",
    [
        {"p13": 0.05, "p31": 0.5, "p32": 0.2, "p23": 0.3, "p14": 0.02},
        {"p13": 0.1},  # netem defaults: p31 = 0.9, p32 = 0, p23 = 1, p14 = 0
    ],
)
def test_four_state_rate_and_burst(params):
    m = model({"kind": "four_state", **params})
    lost, _ = m.decide_batch(SEQS)
    assert_stats(lost, m, m.P, m.e)
    pmf = m.burst_pmf(50)
    np.testing.assert_allclose((np.arange(1, 51) * pmf).sum(), m.mean_burst, rtol=1e-6)


def test_four_state_defaults_are_simple_gilbert():
    """`loss state p13` alone: p31 = 1 - p13, so the loss rate is p13 / (p13 + p31) = p13."""
    m = model({"kind": "four_state", "p13": 0.1})
    np.testing.assert_allclose(m.loss_rate, 0.1, rtol=1e-9)
    np.testing.assert_allclose(m.mean_burst, 1 / 0.9, rtol=1e-9)


def test_timed_gilbert_elliott_rate_and_burst():
    m = model({"kind": "timed_gilbert_elliott", "mean_good_s": 2.0, "mean_bad_s": 0.3,
               "loss_good": 0.02, "loss_bad": 0.9})
    rate_hz = 30.0
    lost, codes = m.decide_batch(SEQS, SEQS / rate_hz)
    ge = build_loss(m.sampled(rate_hz), 0, "theory")
    np.testing.assert_allclose(ge.loss_rate, m.loss_rate, rtol=1e-9)
    assert_stats(lost, ge, ge.P, ge.e)
    # time in the bad state: pi_B = 0.3 / 2.3 of the samples, same SE as a 0/1 GE chain
    rate, se, _, _ = bands(ge.P, [0.0, 1.0], N)
    assert abs(codes.mean() - rate) <= Z999 * se


def test_timed_sojourns_are_exponential():
    """Sojourn durations: mean within 3.29 SE (SE = mean / sqrt(count) for an exponential)."""
    m = model({"kind": "timed_gilbert_elliott", "mean_good_s": 1.5, "mean_bad_s": 0.25})
    m.states(np.array([3000.0]))
    d = np.diff(np.concatenate([[0.0], m._switch]))
    for durations, mean in ((d[0::2], 1.5), (d[1::2], 0.25)):
        assert abs(durations.mean() - mean) <= Z999 * mean / math.sqrt(durations.size)


def test_stack_rate_is_independent_union():
    specs = [parse_loss_spec({"kind": "bernoulli", "p": 0.1}),
             parse_loss_spec({"kind": "gilbert_elliott", "p": 0.05, "r": 0.3})]
    m = build_loss_stack(specs, 3, "x")
    lost, _ = m.decide_batch(SEQS)
    expected = 1 - 0.9 * (1 - 0.05 / 0.35)
    np.testing.assert_allclose(m.loss_rate, expected, rtol=1e-9)
    # independent members: the union is a Markov chain on (GE state) with e = 1-(1-0.1)(1-e_GE)
    ge = m.models[1]
    rate, se, _, _ = bands(ge.P, 1 - 0.9 * (1 - ge.e), N)
    np.testing.assert_allclose(rate, expected, rtol=1e-9)
    assert abs(lost.mean() - expected) <= Z999 * se


def test_empty_stack_never_loses():
    m = build_loss_stack([], 0, "x")
    lost, codes = m.decide_batch(SEQS[:100])
    assert not lost.any() and m.decide(5, 0.0).state == "none" and m.loss_rate == 0.0


# --- exact: outages and traces -----------------------------------------------------------


def test_outages_exact():
    m = model({"kind": "outages", "windows": [[17, 21], [4, 6]]})  # unsorted on purpose
    seqs = np.arange(30 * 25)
    t = seqs / 30.0
    lost, codes = m.decide_batch(seqs, t)
    expected = ((t >= 4) & (t < 6)) | ((t >= 17) & (t < 21))
    np.testing.assert_array_equal(lost, expected)
    assert lost.sum() == 60 + 120
    assert m.decide(120, 4.0) == m.decide(0, 5.999) and m.decide(0, 4.0).state == "in_outage"
    assert not m.decide(0, 6.0).lost and m.decide(0, 6.0).state == "clear"
    assert not m.decide(0, 3.9999).lost


def test_outages_merge_overlaps():
    m = model({"kind": "outages", "windows": [[1, 3], [2, 5], [5, 6]]})
    assert m.windows == [(1.0, 6.0)]
    assert m.decide(0, 5.5).lost and not m.decide(0, 6.0).lost


def test_trace_wrap_and_deliver():
    trace = [1, 0, 0, 1, 1]
    wrap = model({"kind": "trace", "losses": trace})
    lost, _ = wrap.decide_batch(np.arange(12))
    np.testing.assert_array_equal(lost, np.array(trace * 3)[:12].astype(bool))
    assert wrap.loss_rate == 0.6 and wrap.mean_burst == 3.0  # 1,1,(wrap)1 is one burst
    deliver = model({"kind": "trace", "losses": trace, "beyond": "deliver"})
    lost, codes = deliver.decide_batch(np.arange(8))
    np.testing.assert_array_equal(lost, [1, 0, 0, 1, 1, 0, 0, 0])
    assert deliver.decide(7, 0.0).state == "past_end" and deliver.loss_rate is None


def test_trace_intervals_and_files(tmp_path):
    iv = model({"kind": "trace", "intervals": [[0.5, 1.0]]})
    assert iv.decide(0, 0.5).lost and not iv.decide(1, 1.0).lost
    (tmp_path / "t.txt").write_text("0 1\n1,0\n1\n")
    m = model({"kind": "trace", "path": str(tmp_path / "t.txt")})
    np.testing.assert_array_equal(m.decide_batch(np.arange(5))[0], [0, 1, 1, 0, 1])
    (tmp_path / "t.json").write_text("[1, 1, 0]")
    m = model({"kind": "trace", "path": str(tmp_path / "t.json")})
    np.testing.assert_array_equal(m.decide_batch(np.arange(4))[0], [1, 1, 0, 1])
    (tmp_path / "t.yaml").write_text("intervals:\n  - [2, 3]\n")
    m = model({"kind": "trace", "path": str(tmp_path / "t.yaml")})
    assert m.decide(0, 2.5).lost and not m.decide(0, 3.5).lost
    (tmp_path / "bad.txt").write_text("0 1 2")
    with pytest.raises(ConfigError, match="entry 2 must be 0 or 1"):
        model({"kind": "trace", "path": str(tmp_path / "bad.txt")})


# --- validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: GilbertElliott(1.2, 0.3, seed=0, link="x"),
         r"gilbert_elliott\.p must be in \[0, 1\]"),
        (lambda: GilbertElliott(0.1, 0.3, loss_good=-0.1, seed=0, link="x"),
         r"gilbert_elliott\.loss_good must be in \[0, 1\]"),
        (lambda: FourState(0.7, 0.1, p14=0.4, seed=0, link="x"),
         r"four_state\.p13 \+ four_state\.p14 must be in \[0, 1\]"),
        (lambda: FourState(0.1, 0.7, p32=0.5, seed=0, link="x"),
         r"four_state\.p31 \+ four_state\.p32"),
        (lambda: TimedGilbertElliott(0.0, 1.0, seed=0, link="x"),
         r"timed_gilbert_elliott\.mean_good_s must be a number > 0"),  # inf: never bad
        (lambda: TimedGilbertElliott(1.0, math.inf, seed=0, link="x"),
         r"timed_gilbert_elliott\.mean_bad_s must be a finite number > 0"),
    ],
)
def test_constructor_validation(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


@pytest.mark.parametrize(
    "data, match",
    [
        ({"kind": "bernoulli", "p": 2}, r"loss spec: p: Input should be less than or equal to 1"),
        ({"kind": "gilbert_elliott", "p": 0.1},
         r"loss spec: <root>: Value error, give p and r, or loss_rate and mean_burst \(got p\)"),
        ({"kind": "outages", "windows": [[5, 4]]},
         r"windows\[0\] must satisfy 0 <= start_s < end_s"),
        ({"kind": "outages", "windows": [[-1, 4]]}, r"windows\[0\]"),
        ({"kind": "trace"}, "exactly one of losses, intervals, path"),
        ({"kind": "bernoulli", "p": 0.1, "q": 1}, r"loss spec: q: Extra inputs are not permitted"),
        ({"kind": "nope"}, "does not match any of the expected tags"),
    ],
)
def test_spec_validation(data, match):
    with pytest.raises(ConfigError, match=match):
        parse_loss_spec(data)


# --- netem semantics -----------------------------------------------------------------------


def kernel_gilb_ell(p, r, one_minus_h, one_minus_k, rnd):
    """sch_netem.c loss_gilb_ell() with iproute2's mapping, driven by u32 draws `rnd`."""
    a1, a2 = round(p * U32), round(r * U32)
    a3, a4 = U32 - round(one_minus_h * U32), round(one_minus_k * U32)
    state, out = "good", []
    while True:
        try:
            if state == "good":
                used = state
                if next(rnd) < a1:
                    state = "bad"
                out.append((next(rnd) < a4, used))
            else:
                used = state
                if next(rnd) < a2:
                    state = "good"
                out.append((next(rnd) > a3, used))
        except StopIteration:
            return out


def kernel_4state(p13, p31, p32, p23, p14, rnd):
    """sch_netem.c loss_4state() after the 2026 probability-gap fix, on u32 draws."""
    a1, a2, a3, a4, a5 = (round(x * U32) for x in (p13, p31, p32, p14, p23))
    state, out = 1, []
    for x in rnd:
        lost = False
        if state == 1:
            if x < a4:
                state, lost = 4, True
            elif x < a1 + a4:
                state, lost = 3, True
            else:
                state = 1
        elif state == 2:
            if x < a5:
                state, lost = 3, True
        elif state == 3:
            if x < a3:
                state = 2
            elif x < a2 + a3:
                state = 1
            else:
                lost = True
        else:
            state = 1
        out.append((lost, str(state)))
    return out


def u32(x):
    return (np.asarray(x) * 2**32).astype(np.uint64).tolist()


@pytest.mark.parametrize("p, r, lb, lg", [(0.05, 0.3, 1.0, 0.0), (0.3, 0.2, 0.9, 0.1),
                                          (0.6, 0.1, 0.4, 0.3)])
def test_gilbert_elliott_matches_kernel(p, r, lb, lg):
    n, seed, link = 20_000, 11, "k"
    m = model({"kind": "gilbert_elliott", "p": p, "r": r, "loss_bad": lb, "loss_good": lg},
              seed, link)
    t = DrawStream(seed, link, "transitions").range(0, n)
    u = DrawStream(seed, link, "losses").range(0, n)
    interleaved = iter(u32(np.column_stack([t, u]).ravel()))  # transition draw, then loss draw
    kernel = kernel_gilb_ell(p, r, lb, lg, interleaved)
    lost, codes = m.decide_batch(np.arange(n))
    assert [k[0] for k in kernel] == lost.tolist()
    assert [k[1] for k in kernel] == [m.labels[c] for c in codes]


def test_four_state_matches_kernel():
    params = dict(p13=0.05, p31=0.4, p32=0.3, p23=0.2, p14=0.03)
    n, seed, link = 20_000, 5, "k4"
    m = model({"kind": "four_state", **params}, seed, link)
    draws = u32(DrawStream(seed, link, "transitions").range(0, n))
    kernel = kernel_4state(**params, rnd=draws)
    lost, codes = m.decide_batch(np.arange(n))
    assert [k[0] for k in kernel] == lost.tolist()
    assert [k[1] for k in kernel] == [m.labels[c] for c in codes]


def test_gilbert_elliott_uses_state_before_transition():
    """p = r = 1, loss_good = 0, loss_bad = 1: netem alternates 0,1,0,1 starting delivered
    (the textbook transition-then-emit order would start with a loss)."""
    m = model({"kind": "gilbert_elliott", "p": 1.0, "r": 1.0})
    lost, codes = m.decide_batch(np.arange(10))
    np.testing.assert_array_equal(lost, np.arange(10) % 2 == 1)
    np.testing.assert_array_equal(codes, np.arange(10) % 2)


def test_gilbert_elliott_transient_loss_follows_netem_order():
    """Over M independent links, P(packet n lost) = lg + (lb-lg) pi_B (1 - (1-p-r)^n) (netem)
    vs. the same at n+1 (transition first, then the new state's loss): binomial 99.9 % bands."""
    p, r, lb, lg, links = 0.3, 0.2, 0.9, 0.1, 3000
    spec = parse_loss_spec({"kind": "gilbert_elliott", "p": p, "r": r, "loss_bad": lb,
                            "loss_good": lg})
    lost = np.array([build_loss(spec, 0, f"l{i}").decide_batch(np.arange(4))[0]
                     for i in range(links)])
    pi_b, lam = p / (p + r), 1 - p - r
    n = np.arange(5)
    expected = lg + (lb - lg) * pi_b * (1 - lam**n)
    freq = lost.mean(axis=0)
    se = np.sqrt(expected[:4] * (1 - expected[:4]) / links)
    assert np.all(np.abs(freq - expected[:4]) <= Z999 * se)
    assert np.all(np.abs(freq[:2] - expected[1:3]) > Z999 * se[:2])  # textbook order rejected
