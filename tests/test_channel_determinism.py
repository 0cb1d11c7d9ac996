"""Determinism: fates are a pure function of (seed, link, seq, t_send), in any process and order."""

import multiprocessing as mp

import numpy as np
import pytest

from channel.loss import build_loss, build_loss_stack
from channel.specs import parse_loss_spec

SPECS = {
    "bernoulli": {"kind": "bernoulli", "p": 0.2},
    "gilbert_elliott": {"kind": "gilbert_elliott", "p": 0.1, "r": 0.3, "loss_bad": 0.8,
                        "loss_good": 0.05},
    "four_state": {"kind": "four_state", "p13": 0.05, "p31": 0.4, "p32": 0.3, "p23": 0.2,
                   "p14": 0.03},
    "timed_gilbert_elliott": {"kind": "timed_gilbert_elliott", "mean_good_s": 1.0,
                              "mean_bad_s": 0.2, "loss_good": 0.05, "loss_bad": 0.9},
    "outages": {"kind": "outages", "windows": [[1, 2], [5, 7.5]]},
    "burst": {"kind": "burst", "length_s": 1.5, "window": [5, 15]},
    "trace": {"kind": "trace", "losses": [0, 1, 1, 0, 0, 0, 1]},
}
N = 3000
SEQS = np.arange(N)
TIMES = SEQS / 30.0


def fates(kind, seed, link, n=N):
    model = build_loss(parse_loss_spec(SPECS[kind]), seed, link)
    return model.decide_batch(SEQS[:n], TIMES[:n])


def scalar_fates(kind, seed, link, n=N):
    model = build_loss(parse_loss_spec(SPECS[kind]), seed, link)
    return [model.decide(i, float(TIMES[i])) for i in range(n)]


@pytest.mark.parametrize("kind", SPECS)
def test_same_seed_same_fates_and_scalar_equals_batch(kind):
    lost, codes = fates(kind, 3, "cam->guid")
    again = fates(kind, 3, "cam->guid")
    np.testing.assert_array_equal(lost, again[0])
    np.testing.assert_array_equal(codes, again[1])
    labels = build_loss(parse_loss_spec(SPECS[kind]), 3, "cam->guid").labels
    scalar = scalar_fates(kind, 3, "cam->guid")
    assert [d.lost for d in scalar] == lost.tolist()
    assert [d.state for d in scalar] == [labels[c] for c in codes]


@pytest.mark.parametrize("kind", ["bernoulli", "gilbert_elliott", "four_state",
                                  "timed_gilbert_elliott", "burst"])
def test_different_seed_or_link_different_fates(kind):
    base = fates(kind, 3, "a")[0]
    assert not np.array_equal(base, fates(kind, 4, "a")[0])
    assert not np.array_equal(base, fates(kind, 3, "b")[0])


def test_link_independence():
    """Building other links (before, after, interleaved) changes no fate of link 'a'."""
    spec = parse_loss_spec(SPECS["gilbert_elliott"])
    alone = build_loss(spec, 9, "a").decide_batch(SEQS)[0]
    others = [build_loss(spec, 9, name) for name in ("z", "b", "c")]
    a = build_loss(spec, 9, "a")
    interleaved = []
    for seq in range(N):
        for o in others:
            o.decide(seq, 0.0)
        interleaved.append(a.decide(seq, 0.0).lost)
    assert interleaved == alone.tolist()


def test_stack_member_zero_equals_single_model_and_labels_join():
    ge, bern = parse_loss_spec(SPECS["gilbert_elliott"]), parse_loss_spec(SPECS["bernoulli"])
    single = build_loss(ge, 2, "l").decide_batch(SEQS)[0]
    np.testing.assert_array_equal(build_loss_stack([ge], 2, "l").decide_batch(SEQS)[0], single)
    stack = build_loss_stack([ge, bern], 2, "l")
    lost, codes = stack.decide_batch(SEQS)
    bern_alone = build_loss(bern, 2, "l#1").decide_batch(SEQS)[0]
    np.testing.assert_array_equal(lost, single | bern_alone)
    fresh = build_loss_stack([ge, bern], 2, "l")
    decisions = [fresh.decide(i, 0.0) for i in range(50)]
    assert [d.state for d in decisions] == [stack.labels[c] for c in codes[:50]]
    assert all(d.state in ("good+iid", "bad+iid") for d in decisions)


def test_markov_order_rules():
    spec = parse_loss_spec(SPECS["gilbert_elliott"])
    batch = build_loss(spec, 1, "x").decide_batch(SEQS)[0]
    m = build_loss(spec, 1, "x")
    assert m.decide(10, 0.0).lost == batch[10]  # a gap is fast-forwarded
    assert m.decide(10, 0.0).lost == batch[10]  # the last seq may be asked again
    assert m.decide(2000, 0.0).lost == batch[2000]
    with pytest.raises(ValueError, match=r"increasing order \(next is 2001, got 5\)"):
        m.decide(5, 0.0)
    lost, _ = m.decide_batch(np.array([5, 2999, 7]))  # batch recomputes from seq 0
    np.testing.assert_array_equal(lost, batch[[5, 2999, 7]])


def test_timed_state_independent_of_query_order_and_shared_radio():
    data = {**SPECS["timed_gilbert_elliott"], "radio": "wifi0"}
    spec = parse_loss_spec(data)
    t = np.linspace(0, 500, 4001)
    ascending = build_loss(spec, 5, "a").states(t)
    late_first = build_loss(spec, 5, "a")
    late_first.states(np.array([400.0]))
    np.testing.assert_array_equal(late_first.states(t[::-1])[::-1], ascending)
    other = build_loss(spec, 5, "b")  # same radio: same state, own loss draws
    np.testing.assert_array_equal(other.states(t), ascending)
    la = build_loss(spec, 5, "a").decide_batch(SEQS, TIMES)[0]
    lb = other.decide_batch(SEQS, TIMES)[0]
    assert not np.array_equal(la, lb)
    solo = build_loss(parse_loss_spec(SPECS["timed_gilbert_elliott"]), 5, "a")
    assert not np.array_equal(solo.states(t), ascending)


def _fates_in_child(args):
    kind, seed, link = args
    lost, codes = fates(kind, seed, link)
    return lost.tolist(), codes.tolist()


def test_fates_same_in_spawned_process():
    jobs = [("gilbert_elliott", 8, "cam->guid"), ("timed_gilbert_elliott", 8, "ctl->plant"),
            ("burst", 8, "ctl->plant")]
    with mp.get_context("spawn").Pool(1) as pool:
        results = pool.map(_fates_in_child, jobs)
    for job, (lost, codes) in zip(jobs, results, strict=True):
        here = fates(*job)
        assert lost == here[0].tolist() and codes == here[1].tolist()


def test_shared_radio_means_must_agree():
    from channel.specs import check_shared_radios
    from cpsnav.errors import ConfigError

    a = parse_loss_spec({**SPECS["timed_gilbert_elliott"], "radio": "r0"})
    b = parse_loss_spec({**SPECS["timed_gilbert_elliott"], "radio": "r0", "mean_bad_s": 0.5})
    check_shared_radios({"x": [a], "y": [a]})
    with pytest.raises(ConfigError, match="radio 'r0': links 'x' and 'y' give different"):
        check_shared_radios({"x": [a], "y": [b]})
