"""The shipped examples of user code (examples/, configs/examples/): they load, run the same
in-process and over Zenoh, and really run (the recordings show their effect); a user kind
that fails stops the run "aborted" with an error naming its node; bad params are a
ConfigError naming the field."""

import math
import os
import textwrap

import numpy as np
import pytest

import cpsnav
from cpsnav.errors import ConfigError
from cpsnav.record.read import read_run

LOWPASS = "configs/examples/lowpass_filter.yaml"
PROPORTIONAL = "configs/examples/proportional_law.yaml"
DURATION_S = 8.0  # covers the first avoidance manoeuvre (about 6.4-7.3 s)


def _run(path, out, transport, sets=(), duration=DURATION_S):
    config = cpsnav.load_scenario(path, sets=list(sets))
    return cpsnav.run(config, out, transport=transport, duration=duration)


def _series(run_dir, topic, *fields):
    rows = read_run(run_dir / "run.mcap").messages[topic]
    return [tuple(m[f] for f in fields) for _, m in rows]


@pytest.mark.parametrize("path", [LOWPASS, PROPORTIONAL])
def test_example_runs_the_same_inproc_and_over_zenoh(path, tmp_path):
    a = _run(path, tmp_path / "inproc", "inproc")
    b = _run(path, tmp_path / "zenoh", "zenoh")
    assert a.completed, a.error
    assert b.completed, b.error
    assert a.content_hash == b.content_hash
    assert not a.collided


def test_lowpass_filters_the_desired_speeds(tmp_path):
    s = _run(LOWPASS, tmp_path, "inproc")
    assert s.completed, s.error
    rec = read_run(tmp_path / "run.mcap").messages
    raw = [m for _, m in rec["/guidance/desired"]]
    out = [m for _, m in rec["/lowpass/desired"]]
    w_raw = np.array([m["w_d"] for m in raw])
    w_out = np.array([m["w_d"] for m in out])
    assert np.abs(w_raw).max() > 0.5  # the course turns within DURATION_S
    assert np.abs(np.diff(w_out)).max() < 0.2 * np.abs(np.diff(w_raw)).max()  # smoother

    # the exact discretisation, fed by the newest guidance output before each step
    tau, y, previous = 0.3, None, None
    for m in out:
        u = max((g for g in raw if g["t"] < m["t"]), key=lambda g: g["t"])
        if y is None:
            y = (u["v_d"], u["w_d"])  # the first input passes through
        else:
            alpha = 1.0 - math.exp(-(m["t"] - previous) / tau)
            y = (y[0] + alpha * (u["v_d"] - y[0]), y[1] + alpha * (u["w_d"] - y[1]))
        previous = m["t"]
        assert (m["v_d"], m["w_d"]) == pytest.approx(y, abs=1e-9)
        assert (m["x_c"], m["facing"]) == (u["x_c"], u["facing"])


def test_proportional_law_replaces_the_switching_smc(tmp_path):
    user = _run(PROPORTIONAL, tmp_path / "user", "inproc")
    smc = _run(PROPORTIONAL, tmp_path / "smc", "inproc",
               sets=["controller.law=null", "controller.params={}"])
    assert user.completed, user.error
    assert smc.completed, smc.error
    assert user.content_hash != smc.content_hash
    cmd_user = _series(tmp_path / "user", "/controller/cmd", "t", "v", "w")
    cmd_smc = _series(tmp_path / "smc", "/controller/cmd", "t", "v", "w")
    assert [c[0] for c in cmd_user] == [c[0] for c in cmd_smc]  # same steps
    assert cmd_user != cmd_smc


def test_proportional_gains_must_be_positive():
    from examples.proportional import Proportional

    assert Proportional().command(0.0, 0.0, 0.0, 0.3, 0.1) == (0.3, 0.1)
    v, w = Proportional().command(0.1, 0.1, 0.1, 0.3, 0.0)  # ahead, left, turned left
    assert v < 0.3 and w < 0.0
    with pytest.raises(ValueError, match="kth"):
        Proportional(kth=0.0)
    with pytest.raises(ConfigError, match="controller.law"):
        cpsnav.load_scenario(PROPORTIONAL, sets=["controller.params.kx=-1"])


def test_lowpass_params_are_validated():
    with pytest.raises(ConfigError, match=r"graph\.nodes\.lowpass\.params") as e:
        cpsnav.load_scenario(LOWPASS, sets=["graph.nodes.lowpass.params.time_constant_s=-1"])
    assert "time_constant_s" in str(e.value)


# --- user kinds that fail: written to a temporary module, never shipped -----------------

BROKEN = textwrap.dedent('''
    """Broken user kinds for tests/test_examples.py, in the lowpass node's place."""

    from cpsnav.messages import Command, Desired
    from cpsnav.node import Emit, seconds
    from cpsnav.nodes import PureNode


    class _Base(PureNode):
        INPUTS = {"desired": Desired}
        OUTPUTS = {"desired": Desired}
        RATE_HZ = 30.0


    class Raises(_Base):
        def step(self, t_ns, inbox, rng):
            self.advance(t_ns)
            if seconds(t_ns) >= 0.5:
                raise RuntimeError("user code failed")
            return []


    class WrongType(_Base):
        def step(self, t_ns, inbox, rng):
            self.advance(t_ns)
            return [Emit("desired", Command(seconds(t_ns), 0.0, 0.0))]
''')


@pytest.fixture
def broken_kinds(tmp_path, monkeypatch):
    """A module `cpsnav_test_broken_kinds` importable here and by the Zenoh agents."""
    folder = tmp_path / "usercode"
    folder.mkdir()
    (folder / "cpsnav_test_broken_kinds.py").write_text(BROKEN)
    monkeypatch.syspath_prepend(str(folder))
    paths = [str(folder), os.environ.get("PYTHONPATH", "")]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in paths if p))
    return "cpsnav_test_broken_kinds"


def _broken_run(module, cls, tmp_path, transport):
    """A run into tmp_path/run (tmp_path holds the broken module)."""
    return _run(LOWPASS, tmp_path / "run", transport,
                sets=[f"graph.nodes.lowpass.kind={module}:{cls}"], duration=1.0)


def test_user_kind_that_raises_aborts_the_run(broken_kinds, tmp_path):
    s = _broken_run(broken_kinds, "Raises", tmp_path, "inproc")
    assert s.status == "aborted"
    assert "lowpass" in s.error and "user code failed" in s.error
    assert 0.4 < s.sim_time_s < 1.0


def test_user_kind_with_a_wrong_message_type_aborts_the_run(broken_kinds, tmp_path):
    s = _broken_run(broken_kinds, "WrongType", tmp_path, "inproc")
    assert s.status == "aborted"
    assert "lowpass" in s.error and "carries" in s.error


def test_user_kind_that_raises_kills_its_zenoh_agent(broken_kinds, tmp_path):
    s = _broken_run(broken_kinds, "Raises", tmp_path, "zenoh")
    assert s.status == "aborted"
    assert "agent lowpass died" in s.error
    assert "user code failed" in s.error
