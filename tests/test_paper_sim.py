"""`cpsnav paper sim` (shortened): JSON structure, figures and the key physics of Section VII."""

import json
import math
import re

import pytest
import yaml

from cpsnav.errors import ConfigError
from cpsnav.paper import sim

KEYS = {"final_xe", "final_ye", "final_te", "final_z1", "sliding_time_s", "converged",
        "diverged", "peak_abs_v", "peak_abs_w"}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_sim")
    # 12 s: the SMC slides from about 3.7 s, then z1 decays as exp(-t) on the circle.
    setup = sim.load_section7().model_copy(update={"duration_s": 12.0})
    return out, sim.run(out, setup)


def test_json_and_figures(result):
    out, table = result
    assert json.loads((out / "paper_sim.json").read_text()) == table
    assert set(table) == set(sim.CONTROLLERS)
    for name, cases in table.items():
        assert set(cases) == set(sim.CASES)
        for case, row in cases.items():
            assert set(row) == KEYS
            assert (out / f"sim_{name}_{case}.png").stat().st_size > 10_000


def test_switching_smc_physics(result):
    smc = result[1]["switching_smc"]
    # (36) does not depend on the reference: every case slides at the same time.
    times = {row["sliding_time_s"] for row in smc.values()}
    assert len(times) == 1 and 2.0 < times.pop() < 6.0
    assert smc["circle"]["converged"]
    # Set point and line keep z1 constant after sliding: an offset of about 1.1-1.3 m (NOTES).
    for case in ("setpoint", "line"):
        row = smc[case]
        assert not row["converged"]
        assert 1.0 < math.hypot(row["final_xe"], row["final_ye"]) < 1.4
        assert row["final_xe"] == pytest.approx(row["final_ye"], abs=1e-3)  # on s1 = 0


def test_kanayama_physics(result):
    kan = result[1]["kanayama"]
    assert kan["line"]["converged"] and kan["circle"]["converged"]
    assert not kan["setpoint"]["converged"]  # no lateral action when v_r = 0


def _copy_section7(tmp_path, edit=None):
    """The four Section VII scenarios in tmp_path, `edit(case, mapping)` applied to each."""
    tmp_path.mkdir(exist_ok=True)
    for case, path in sim.section7_files().items():
        data = yaml.safe_load(path.read_text())
        if edit is not None:
            edit(case, data)
        (tmp_path / path.name).write_text(yaml.safe_dump(data))
    return tmp_path


def test_a_bad_section7_scenario_exits_2_naming_the_file_and_field(tmp_path, capsys):
    from cpsnav.cli import main

    def bad_gain(case, data):
        if case == "line":
            data["controller"]["k1"] = -1

    folder = _copy_section7(tmp_path / "bad", bad_gain)
    assert main(["paper", "sim", "--out", str(tmp_path), "--configs", str(folder)]) == 2
    err = capsys.readouterr().err
    assert f"{folder / 'section7_line.yaml'}: controller.k1:" in err and "-1" in err


@pytest.mark.parametrize("field, value, message", [
    ("k2", 3.0, "controller.k2: differs from section7_setpoint.yaml (value: 3.0)"),
    ("script", {"kind": "constant", "v_d": 1.0, "w_d": 0.0},
     "guidance.script: the random case needs a random script"),
])
def test_section7_scenarios_must_share_one_set_up(tmp_path, field, value, message):
    def edit(case, data):
        if case == "random":
            (data["guidance"] if field == "script" else data["controller"])[field] = value

    with pytest.raises(ConfigError, match=re.escape(message)):
        sim.load_section7(_copy_section7(tmp_path, edit))
    assert sim.load_section7(_copy_section7(tmp_path / "ok")) == sim.Section7Config()
