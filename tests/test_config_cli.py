"""`cpsnav config schema|check`, `--set` overrides, `cpsnav run` arguments, the paper configs."""

import json
import sys
import types
from pathlib import Path

import pytest
import yaml

import cpsnav
from channel.specs import Bernoulli, Outages
from cpsnav.cli import main
from cpsnav.config import ScenarioConfig
from cpsnav.errors import ConfigError
from cpsnav.overrides import apply_overrides, load_config, parse_assignment, parse_key

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "configs" / "paper"
CONFIGS = sorted(p for p in (ROOT / "configs").glob("**/*.yaml") if "sweeps" not in p.parts)
TWO = ROOT / "configs" / "two_obstacles.yaml"  # has no graph: section
FIG20 = PAPER / "fig20_burst_loss.yaml"
CMD = 4  # index of controller.cmd -> plant.cmd in the paper's graph


def write(tmp_path: Path, data: dict, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def fig20_mapping() -> dict:
    return yaml.safe_load(FIG20.read_text())


# --- config schema / check ---------------------------------------------------------------


def test_schema_is_json_with_the_scenario_fields(capsys):
    assert main(["config", "schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert set(schema["properties"]) == set(ScenarioConfig.model_fields)
    assert schema["additionalProperties"] is False
    edge = schema["$defs"]["EdgeConfig"]
    assert set(edge["required"]) == {"from", "to"}  # by alias


def test_there_are_configs():
    names = {p.name for p in CONFIGS}
    assert {"fig18_no_loss.yaml", "fig19_random_loss.yaml", "fig20_burst_loss.yaml",
            "fig21_comparison.yaml", "two_obstacles.yaml", "section7_setpoint.yaml",
            "section7_line.yaml", "section7_circle.yaml", "section7_random.yaml"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=[p.name for p in CONFIGS])
def test_check_ok_on_every_config(path, capsys):
    assert main(["config", "check", str(path)]) == 0
    out = capsys.readouterr().out
    config = load_config(path)
    assert out.startswith(f"OK {path}: {config.name}: ")
    assert f"seed {config.run.seed}" in out
    for edge in config.graph.edges:
        assert (edge.label in out) == (edge.channel is not None)


@pytest.mark.parametrize(
    "edit, path, value",
    [
        (lambda d: d["graph"]["edges"][CMD]["channel"].update(loss=[{"kind": "bernoulli",
                                                                     "p": 1.5}]),
         "graph.edges[4].channel.loss[0].p", "1.5"),
        (lambda d: d["robot"].update(wheels=3), "robot.wheels", "3"),
        (lambda d: d["graph"]["edges"][0].update({"from": "plant.posee"}),
         "graph.edges[0].from", "posee"),
        (lambda d: d["graph"]["edges"][CMD]["channel"]["loss"][0].update(windows=[[6, 4]]),
         "graph.edges[4].channel.loss[0]", "[6"),
    ],
    ids=["loss-p", "unknown-field", "unknown-port", "bad-window"],
)
def test_check_errors_exit_2_with_file_path_and_value(tmp_path, capsys, edit, path, value):
    data = fig20_mapping()
    edit(data)
    bad = write(tmp_path, data)
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith(f"{bad}: "))
    assert line.startswith(f"{bad}: {path}: "), line
    assert value in line


def test_check_reports_every_problem(tmp_path, capsys):
    data = fig20_mapping()
    data["run"]["seed"] = -1
    data["sensor"] = {"rate_hz": 0}
    assert main(["config", "check", str(write(tmp_path, data))]) == 2
    err = capsys.readouterr().err
    assert "run.seed: " in err and "sensor.rate_hz: " in err


# --- --set overrides ---------------------------------------------------------------------


def test_parse_key_and_assignment():
    assert parse_key("graph.edges[4].channel.loss[0].p") == [
        "graph", "edges", 4, "channel", "loss", 0, "p"]
    assert parse_assignment("run.seed=3") == ("run.seed", 3)
    assert parse_assignment("a.b=[{kind: bernoulli, p: 0.1}]") == (
        "a.b", [{"kind": "bernoulli", "p": 0.1}])
    assert parse_assignment("name=x=y") == ("name", "x=y")
    assert parse_assignment("robot.start.x=") == ("robot.start.x", None)
    for bad in ("run.seed", "=3", "run..seed=1", "run.[1]=1", "[0].a=1", "a[]=1"):
        with pytest.raises(ConfigError):
            parse_assignment(bad)
    assert parse_key("graph.edges[controller.cmd->plant.cmd].channel") == [
        "graph", "edges", "controller.cmd->plant.cmd", "channel"]


def test_set_on_nested_keys_and_list_indices():
    config = load_config(TWO, [
        ("run.seed", 3),
        (f"graph.edges[{CMD}].channel.loss", [{"kind": "bernoulli", "p": 0.1}]),
        ("graph.edges[0].channel.loss", [{"kind": "outages", "windows": [[1, 2]]}]),  # was null
        ("graph.edges[0].channel.deadline_s", 0.05),  # inside the mapping just created
        ("world.obstacles[1].radius", 0.3),
        ("world.obstacles[0].center[0]", 2.6),
        ("world.obstacles[2]", {"kind": "cylinder", "center": [6, 0], "radius": 0.1}),  # append
        ("graph.edges[1].channel", {"loss": []}),  # a mapping given as a value stays open
        ("graph.edges[1].channel.reorder", True),
    ])
    assert config.run.seed == 3
    assert config.graph.edges[CMD].label == "controller.cmd->plant.cmd"
    assert config.graph.edges[CMD].channel.loss == [Bernoulli(p=0.1)]
    assert config.graph.edges[0].channel.loss == [Outages(windows=[(1, 2)])]
    assert config.graph.edges[0].channel.deadline_s == 0.05
    assert config.world.obstacles[1].radius == 0.3
    assert config.world.obstacles[0].center == (2.6, 0.3)
    assert len(config.world.obstacles) == 3
    assert config.graph.edges[1].channel.reorder
    assert config.name == "two_obstacles" and config.run.duration_s == 30.0  # rest as in file


def test_set_without_overrides_equals_the_file():
    for path in CONFIGS:
        assert load_config(path, [("run.seed", load_config(path).run.seed)]) == load_config(path)


@pytest.mark.parametrize(
    "key, words",
    [
        ("rnu.seed", ["rnu.seed", "'rnu'", "<root>"]),
        ("robot.wheels", ["'wheels'", "in robot"]),
        ("graph.edges[9].name", ["graph.edges[9].name", "index 9", "7 items"]),
        ("run.seed.x", ["run.seed is not a mapping"]),
        ("run[0]", ["run is not a list"]),
        (f"graph.edges[{CMD}].channel.delay.jitter_s", ["'jitter_s'", "set the whole mapping"]),
    ],
)
def test_set_on_a_missing_path_names_the_key(key, words):
    with pytest.raises(ConfigError) as e:
        load_config(TWO, [(key, 1)])
    assert str(e.value).startswith(f"{TWO}: --set {key}: ")
    for w in words:
        assert w in str(e.value)


def test_set_value_errors_name_file_path_and_value(capsys):
    key = f"graph.edges[{CMD}].channel.loss"
    argv = ["config", "check", str(TWO), "--set", f"{key}=[{{kind: bernoulli, p: 2}}]"]
    assert main(argv) == 2
    assert f"{TWO}: {key}[0].p: Input should be less than or equal to 1 (value: 2)" in (
        capsys.readouterr().err)


def test_set_can_repair_an_invalid_file(tmp_path, capsys):
    data = fig20_mapping()
    data["run"]["seed"] = -1
    bad = write(tmp_path, data)
    assert main(["config", "check", str(bad)]) == 2
    capsys.readouterr()
    argv = ["config", "check", str(bad), "--set", "run.seed=2", "--set", "recording.flush_s=0.5"]
    assert main(argv) == 0
    assert "seed 2" in capsys.readouterr().out


def test_apply_overrides_leaves_the_input_alone():
    data = {"run": {"seed": 1}}
    assert apply_overrides(data, [("run.seed", 2), ("run.mode", "realtime")]) == {
        "run": {"seed": 2, "mode": "realtime"}}
    assert data == {"run": {"seed": 1}}


# --- cpsnav run --------------------------------------------------------------------------


SUMMARY = {"status": "completed", "error": None, "seed": 0, "mode": "lockstep",
           "transport": "zenoh", "sim_time_s": 1.0, "wall_time_s": 1.0,
           "real_time_factor": 1.0, "collided": False, "min_clearance_m": None,
           "distance_travelled_m": 0.0, "links": {}, "monitor": {}, "tracking": {},
           "content_hash": "0" * 64}


@pytest.fixture
def launch(monkeypatch):
    """A stub cpsnav.launch whose run() records its calls and returns SUMMARY updated with
    `result`."""
    stub = types.ModuleType("cpsnav.launch")
    stub.calls = []
    stub.live_ports = []
    stub.result = {}

    def run(config, out_dir, status=True, overwrite=False, live_port=None, hosts=None):
        stub.calls.append((config, out_dir))
        stub.live_ports.append(live_port)
        return {**SUMMARY, **stub.result}

    stub.run = run
    monkeypatch.setitem(sys.modules, "cpsnav.launch", stub)
    monkeypatch.setattr(cpsnav, "launch", stub, raising=False)
    return stub


@pytest.mark.parametrize(
    "extra",
    [["--seed", "-1"], ["--duration", "0"], ["--set", "run.transport=udp"],
     ["--set", "graph.edges[4].channel.loss=[{kind: bernoulli, p: 7}]"], ["--set", "nope=1"]],
)
def test_run_with_a_bad_config_exits_2_and_starts_nothing(tmp_path, capsys, launch, extra):
    out = tmp_path / "out"
    assert main(["run", str(FIG20), "--out", str(out), *extra]) == 2
    assert launch.calls == []
    assert not out.exists()
    assert str(FIG20) in capsys.readouterr().err


def test_run_with_a_bad_file_exits_2(tmp_path, capsys, launch):
    data = fig20_mapping()
    data["graph"]["edges"][1]["to"] = "guidance.depth"
    bad = write(tmp_path, data)
    assert main(["run", str(bad)]) == 2
    assert launch.calls == []
    assert f"{bad}: graph.edges[1].to: " in capsys.readouterr().err


def test_run_passes_the_live_port(tmp_path, launch):
    for flags in ([], ["--live"], ["--live-port", "9001"]):
        assert main(["run", str(FIG20), "--out", str(tmp_path), *flags]) == 0
    assert launch.live_ports == [None, 8765, 9001]


def test_run_passes_the_overridden_config(tmp_path, capsys, launch):
    launch.result = {
        "status": "completed", "collided": False, "min_clearance_m": 0.1234,
        "real_time_factor": 12.5, "content_hash": "ab" * 32,
        "links": {"controller.cmd->plant.cmd": {"sent": 300, "delivered": 240, "dropped": 60,
                                                "late": 0, "loss_rate": 0.2, "max_burst": 40}},
        "monitor": {"loss_hold_count": 2, "failed": {"paper": 2, "reaching": 2, "signed": 1},
                    "shortest_first_fail_s": {"paper": 0.02, "reaching": 0.02,
                                              "signed": 3.72}},
    }
    argv = ["run", str(FIG20), "--set", "run.seed=3", "--seed", "7", "--mode", "realtime",
            "--transport", "inproc", "--duration", "2.5", "--out", str(tmp_path),
            "--set", f"graph.edges[{CMD}].channel.loss=[]", "--set", "controller.k1=4"]
    assert main(argv) == 0
    [(config, out_dir)] = launch.calls
    assert isinstance(config, ScenarioConfig)
    expected = load_config(FIG20).model_dump()
    expected["run"] = {"seed": 7, "mode": "realtime", "transport": "inproc", "duration_s": 2.5}
    expected["graph"]["edges"][CMD]["channel"]["loss"] = []
    expected["controller"]["k1"] = 4.0
    assert config.model_dump() == expected
    assert out_dir == tmp_path
    out = capsys.readouterr().out
    for text in ("status completed", "collided False", "0.123 m", "real-time factor 12.50",
                 "controller.cmd->plant.cmd: 60 of 300 lost",
                 "2 loss holds; failed: paper 2 (first after 0.02 s)", "ab" * 32,
                 f"out {tmp_path}"):
        assert text in out


def test_run_default_out_dir_and_exit_status(capsys, launch):
    launch.result = {"status": "aborted", "error": "agent plant exited with status -9"}
    assert main(["run", str(FIG20), "--seed", "5"]) == 1
    [(config, out_dir)] = launch.calls
    assert out_dir == Path("out/runs/fig20_burst_loss-seed5")
    assert config.run.transport == "zenoh" and config.run.mode == "lockstep"  # file values
    out = capsys.readouterr().out
    assert "status aborted (agent plant exited with status -9)" in out


# --- the paper's configs -----------------------------------------------------------------


def _wireless(config: ScenarioConfig) -> dict[str, list]:
    return {e.label: e.channel.loss for e in config.graph.edges if e.channel is not None}


def test_paper_configs_match_the_paper():
    fig = {n: load_config(PAPER / f"{n}.yaml") for n in
           ("fig18_no_loss", "fig19_random_loss", "fig20_burst_loss", "fig21_comparison")}
    links = {"sensor.frame->guidance.frame", "controller.cmd->plant.cmd"}
    for name, config in fig.items():
        assert config.name == name
        assert set(_wireless(config)) == links  # the paper's two wireless links
        assert 25.0 <= config.run.duration_s <= 30.0
    assert all(not loss for loss in _wireless(fig["fig18_no_loss"]).values())
    assert len(fig["fig18_no_loss"].world.obstacles) == 2
    assert len(fig["fig19_random_loss"].world.obstacles) == 1
    assert all(loss == [Bernoulli(p=0.05)] for loss in _wireless(fig["fig19_random_loss"]).values())
    burst = _wireless(fig["fig20_burst_loss"])
    assert burst["controller.cmd->plant.cmd"] == [Outages(windows=[(4.0, 6.0), (17.0, 21.0)])]
    assert burst["sensor.frame->guidance.frame"] == []
    # Fig. 18 and Fig. 21 are the Fig. 20 course; Fig. 21 differs only in its controller.
    assert fig["fig18_no_loss"].world == fig["fig20_burst_loss"].world
    same = {"name", "controller"}
    assert fig["fig21_comparison"].controller.kind == "kanayama"
    assert (fig["fig21_comparison"].model_dump(exclude=same)
            == fig["fig20_burst_loss"].model_dump(exclude=same))
    for path in PAPER.glob("fig*.yaml"):
        assert path.read_text().startswith("# Paper Fig. ")


def test_section7_scenarios_state_the_papers_set_up():
    from cpsnav.paper.sim import Section7Config, load_section7, section7_files

    setup = load_section7()
    assert setup == Section7Config()  # the files state the defaults, which are the paper's
    assert setup.robot_start == (3.0, -3.0, -1.0) and (setup.k1, setup.k2) == (5.0, 2.0)
    assert (setup.line.v_d, setup.circle.w_d) == (2.0, 1.0)
    for case, path in section7_files().items():
        config = load_config(path)
        assert config.name == f"section7_{case}" and not config.world.obstacles
        assert path.read_text().startswith("# Paper Section VII, case ")


def test_overrides_never_edit_the_values_given():
    loss = [{"kind": "burst", "length_s": 0.0, "window": [5.0, 15.0]}]
    key = f"graph.edges[{CMD}].channel.loss"
    config = load_config(FIG20, [(key, loss), (f"{key}[0].length_s", 2.0)])
    assert config.graph.edges[CMD].channel.loss[0].length_s == 2.0
    assert loss[0]["length_s"] == 0.0  # a later key edits a copy, not the caller's list


def test_a_ctrl_c_while_the_commands_load_exits_130_without_a_traceback(monkeypatch, capsys):
    """The parser imports every command module (the CLI's first ~0.3 s): a Ctrl-C there is
    an interrupt like any other, not a KeyboardInterrupt traceback."""
    import cpsnav.cli

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(cpsnav.cli, "build_parser", interrupted)
    assert main(["config", "schema"]) == 130
    assert capsys.readouterr().err == "cpsnav: interrupted\n"
