"""`cpsnav run --expect`: every operator, the exit codes, bad expressions and unknown paths
refused before the run starts, --expect-file; every run keeps its resolved config."""

import json
from pathlib import Path

import pytest

from cpsnav import api
from cpsnav.cli import main
from cpsnav.errors import ConfigError
from cpsnav.record import expect

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
CMD = "links[controller.cmd->plant.cmd]"
SUMMARY = {"collided": False, "min_clearance_m": 0.18, "status": "completed",
           "monitor": {"failed": {"signed": 1}, "shortest_first_fail_s": {"signed": None}},
           "links": {"controller.cmd->plant.cmd": {"max_burst": 40}}}


@pytest.mark.parametrize("text, ok", [
    ("min_clearance_m == 0.18", True), ("min_clearance_m == 0.2", False),
    ("min_clearance_m != 0.2", True), ("min_clearance_m != 0.18", False),
    ("min_clearance_m < 0.2", True), ("min_clearance_m < 0.18", False),
    ("min_clearance_m <= 0.18", True), ("min_clearance_m <= 0.1", False),
    ("min_clearance_m > 0.1", True), ("min_clearance_m > 0.18", False),
    ("min_clearance_m >= 0.18", True), ("min_clearance_m >= 0.19", False),
    ("collided == false", True), ("collided == true", False),
    ("status == completed", True), ("status == 'aborted'", False),
    (f"{CMD}.max_burst >= 20", True), ("monitor.failed.signed == 0", False),
    ("monitor.shortest_first_fail_s.signed == null", True),
    ("monitor.shortest_first_fail_s.signed > 1", False),  # null: nothing to order
])
def test_each_operator(text, ok):
    [outcome] = expect.evaluate(expect.parse(text), SUMMARY)
    assert outcome.ok is ok


def test_and_joins_comparisons_and_the_table_shows_actual_values():
    exps = expect.parse("collided == false and monitor.failed.signed == 0")
    outcomes = expect.evaluate(exps, SUMMARY)
    assert [o.ok for o in outcomes] == [True, False]
    assert expect.table(outcomes).splitlines() == [
        "PASS  collided == false           actual false",
        "FAIL  monitor.failed.signed == 0  actual 1"]


@pytest.mark.parametrize("text, words", [
    ("collided", "expected PATH OP VALUE"),
    ("collided = false", "expected PATH OP VALUE"),
    ("collided == false or status == completed", "expected `and` or the end"),
    ("collided == [1]", "is not a number"),
    ("__import__('os') == 1", "expected PATH OP VALUE"),
])
def test_malformed_expressions_are_refused(text, words):
    with pytest.raises(ConfigError, match="--expect") as e:
        expect.parse(text)
    assert words in str(e.value)


@pytest.mark.parametrize("text, words", [
    ("colided == false", "no 'colided'"),
    ("links[controller.cmd->plant.cnd].max_burst > 1", "no 'controller.cmd->plant.cnd'"),
    ("monitor.failed.sigend == 0", "no 'sigend'"),
    ("collided < 1", "true or false"),
    ("min_clearance_m > fast", "needs a number"),
])
def test_an_unknown_path_exits_2_before_the_run_starts(tmp_path, capsys, text, words):
    out = tmp_path / "run"
    assert main(["run", str(FIG20), "--transport", "inproc", "--out", str(out),
                 "--expect", text]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


def test_exit_0_when_every_expectation_holds_1_when_one_fails(tmp_path, capsys):
    run = ["run", str(FIG20), "--transport", "inproc", "--duration", "6", "--overwrite",
           "--out", str(tmp_path / "run")]
    assert main([*run, "--expect", "collided == false",
                 "--expect", f"{CMD}.max_burst >= 20 and monitor.loss_hold_count == 1"]) == 0
    assert "PASS  monitor.loss_hold_count == 1" in capsys.readouterr().out
    listed = tmp_path / "expect.yaml"
    listed.write_text("- collided == false\n- monitor.loss_hold_count == 2\n")
    assert main([*run, "--expect-file", str(listed)]) == 1
    assert "FAIL  monitor.loss_hold_count == 2  actual 1" in capsys.readouterr().out
    listed.write_text("collided: false\n")
    assert main([*run, "--expect-file", str(listed)]) == 2


def test_an_in_process_run_keeps_its_resolved_config(tmp_path):
    config = api.load_scenario(FIG20, sets=["controller.k1=4.5"], run={"duration_s": 1.0})
    summary = api.run(config, tmp_path, transport="inproc")
    stored = json.loads((tmp_path / "config.json").read_text())
    assert stored["controller"]["k1"] == 4.5 and stored["run"]["transport"] == "inproc"
    assert summary.out_dir == tmp_path
    assert set(summary["versions"]) == {"python", "libc", "cpsnav", "numpy", "pymunk",
                                        "opencv-python-headless", "xxhash"}
