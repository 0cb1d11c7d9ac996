"""recording.mode full | summary | none (`cpsnav run --record`, `cpsnav.run(record=)`): the
same summary and content hash from real runs in-process and over Zenoh, only the files
differ; and the runs' own measurements (step times, per-process CPU and peak RSS)."""

import json
import tempfile
from pathlib import Path

import pytest

import cpsnav
from cpsnav.cli import main
from cpsnav.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
DURATION_S = 6.0  # the first burst (4-6 s) on the command link: fates and loss holds matter
# wall-clock measurements: they differ from run to run, never hashed; and the agents' exit
# statuses (an agent slower than the shutdown's 2 s to leave on `stop` gets SIGINT: seen on
# the loaded machine, in every recording mode)
MEASUREMENTS = {"wall_time_s", "real_time_factor", "run_id", "endpoint", "startup_s",
                "recorder_cpu_s", "bus_hop_ms", "bus_hop_ms_by_link", "agent_busy_s",
                "step_time_s", "process_usage", "recorder_time_s", "agent_exit_status"}
FILES = {"full": {"config.json", "run.mcap", "summary.json"},
         "summary": {"config.json", "summary.json"}}


def _content(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in MEASUREMENTS}


@pytest.fixture
def scratch(tmp_path, monkeypatch) -> Path:
    """The folder temporary folders go to, so a test sees what a run leaves there."""
    folder = tmp_path / "scratch"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.fixture(scope="module")
def config():
    return cpsnav.load_scenario(FIG20, run={"duration_s": DURATION_S})


@pytest.mark.parametrize("transport", ["inproc", "zenoh"])
def test_every_mode_gives_the_summary_and_hash_of_a_recorded_run(config, transport, tmp_path,
                                                                scratch):
    summaries = {}
    for mode in ("full", "summary"):
        out = tmp_path / mode
        summary = cpsnav.run(config, out, transport=transport, record=mode)
        assert summary.completed, summary.error
        assert {p.name for p in out.iterdir()} - {"logs"} == FILES[mode]
        assert json.loads((out / "summary.json").read_text()) == summary.data
        assert json.loads((out / "config.json").read_text())["recording"]["mode"] == mode
        summaries[mode] = summary
    summary = cpsnav.run(config, transport=transport, record="none")
    assert summary.completed, summary.error
    assert summary.out_dir is None
    assert not list(scratch.iterdir())  # its scratch folder (config.json, logs) is gone
    summaries["none"] = summary
    full = summaries["full"]
    assert full.monitor["loss_hold_count"] >= 1 and full.links["controller.cmd->plant.cmd"].dropped
    for mode in ("summary", "none"):
        assert summaries[mode].content_hash == full.content_hash, mode
        assert _content(summaries[mode].data) == _content(full.data), mode
        assert set(summaries[mode].data) == set(full.data), mode


def test_the_hash_is_the_same_over_both_buses_without_recording(config):
    hashes = {t: cpsnav.run(config, transport=t, record="none").content_hash
              for t in ("inproc", "zenoh")}
    assert hashes["inproc"] == hashes["zenoh"]


def test_a_run_reports_its_step_times_and_processes(config):
    inproc = cpsnav.run(config, transport="inproc", record="none")
    zenoh = cpsnav.run(config, transport="zenoh", record="none")
    nodes = set(config.graph.nodes)
    for summary in (inproc, zenoh):
        steps = summary["step_time_s"]
        assert set(steps) == nodes and all(s > 0 for s in steps.values())
        assert sum(steps.values()) < summary.wall_time_s * (1 if summary is inproc else 5)
    assert steps["sensor"] > steps["controller"]  # the render is the run
    assert set(inproc["process_usage"]) == {"launcher"}
    assert set(zenoh["process_usage"]) == nodes | {"launcher", "recorder"}
    for summary in (inproc, zenoh):
        for name, usage in summary["process_usage"].items():
            assert usage["cpu_s"] > 0 and 10 < usage["max_rss_mb"] < 4000, name
    for name in nodes:  # an agent's CPU since the start is part of its life's
        usage = zenoh["process_usage"][name]
        assert 0 < usage["cpu_run_s"] < usage["cpu_s"], name


def test_none_refuses_an_output_folder(config, tmp_path):
    with pytest.raises(ConfigError, match="writes nothing"):
        cpsnav.run(config, tmp_path / "x", transport="inproc", record="none")
    assert not (tmp_path / "x").exists()


def test_cli_record_none_prints_the_summary_and_writes_nothing(tmp_path, monkeypatch, capsys,
                                                               scratch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(FIG20), "--transport", "inproc", "--duration", "1",
                 "--record", "none", "--expect", "collided == false"]) == 0
    out = capsys.readouterr().out
    assert "content_hash " in out and "nothing written" in out and "PASS" in out
    assert {p.name for p in tmp_path.iterdir()} == {"scratch"}  # no out/runs/...
    assert not list(scratch.iterdir())


def test_cli_record_summary_writes_no_mcap(tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(FIG20), "--transport", "inproc", "--duration", "1",
                 "--record", "summary", "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == FILES["summary"]


@pytest.mark.parametrize("argv, message", [
    (["--record", "none", "--out", "OUT"], "--record none writes nothing; give no --out"),
    (["--set", "recording.mode=none", "--out", "OUT"], "--record none writes nothing"),
    (["--set", "recording.mode=mcap"], "recording.mode"),
])
def test_cli_refuses_bad_record_arguments_before_the_run(argv, message, tmp_path, capsys):
    argv = [a.replace("OUT", str(tmp_path / "out")) for a in argv]
    assert main(["run", str(FIG20), "--transport", "inproc", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_record_choices_are_checked(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", str(FIG20), "--record", "mcap"])
    assert e.value.code == 2
    assert "invalid choice: 'mcap'" in capsys.readouterr().err
