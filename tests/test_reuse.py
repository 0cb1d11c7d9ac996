"""A run's folder is written whole or not at all: reusing --out never destroys a run."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import cpsnav
from cpsnav.cli import main
from cpsnav.errors import ConfigError
from cpsnav.record.read import MAGIC, read_run
from cpsnav.record.recorder import Recorder
from cpsnav.rundir import PARTIAL, REPLACED, Staging

FIG20 = Path(__file__).resolve().parents[1] / "configs" / "paper" / "fig20_burst_loss.yaml"
RUN_FILES = ("config.json", "summary.json", "run.mcap")


def _argv(out: Path, *extra: str) -> list[str]:
    return ["run", str(FIG20), "--transport", "inproc", "--set", "run.duration_s=2",
            "--out", str(out), *extra]


def _snapshot(out: Path) -> dict[str, bytes]:
    return {name: (out / name).read_bytes() for name in RUN_FILES}


def _leftovers(out: Path) -> list[Path]:
    """The partial and replaced folders beside `out`."""
    return [p for p in out.parent.iterdir() if p.name.startswith((out.name + PARTIAL,
                                                                  out.name + REPLACED))]


@pytest.fixture
def first(tmp_path) -> Path:
    """A finished run in tmp_path/run."""
    out = tmp_path / "run"
    assert main(_argv(out)) == 0
    return out


def test_a_second_run_without_overwrite_exits_2_and_keeps_the_first(first, capsys):
    before = _snapshot(first)
    capsys.readouterr()
    assert main(_argv(first, "--seed", "9")) == 2
    err = capsys.readouterr().err
    assert str(first) in err and "--overwrite" in err
    assert _snapshot(first) == before
    assert _leftovers(first) == []


def test_overwrite_replaces_the_run_once_it_is_written(first):
    before = _snapshot(first)
    assert main(_argv(first, "--seed", "9", "--overwrite")) == 0
    after = _snapshot(first)
    assert all(after[name] != before[name] for name in RUN_FILES)
    assert '"seed": 9' in after["config.json"].decode()
    assert cpsnav.run(cpsnav.load_scenario(FIG20), first, transport="inproc", duration=2.0,
                      overwrite=True).out_dir == first
    assert _leftovers(first) == []


def test_a_folder_that_holds_no_run_is_never_replaced(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="holds no run"):
        cpsnav.run(cpsnav.load_scenario(FIG20), out, transport="inproc", overwrite=True)
    assert [p.name for p in out.iterdir()] == ["notes.txt"] and _leftovers(out) == []


def _wait_for(predicate, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.02)
    raise AssertionError("timed out")


def test_a_killed_overwrite_leaves_the_first_run_byte_identical(first):
    before = _snapshot(first)
    argv = [sys.executable, "-m", "cpsnav.cli", *_argv(first, "--overwrite"),
            "--set", "run.duration_s=60"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        partial = _wait_for(lambda: [p for p in _leftovers(first)
                                     if (p / "run.mcap").exists()], 60)[0]
        time.sleep(0.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _snapshot(first) == before
    assert partial.name.startswith(f"{first.name}{PARTIAL}") and partial.exists()
    assert main(_argv(first, "--overwrite")) == 0  # a later run removes the stale partial
    assert _leftovers(first) == []


def test_a_live_runs_partial_folder_is_kept(tmp_path):
    out = tmp_path / "run"
    stale = tmp_path / f"run{PARTIAL}dead"
    stale.mkdir()
    with Staging(out, "live") as live, Staging(out, "other") as other:
        assert live.path.exists() and other.path.exists() and not stale.exists()


def test_a_recording_cut_right_after_its_start_reads(tmp_path):
    Recorder(tmp_path, cpsnav.load_scenario(FIG20), {"run_id": "x"})  # never finished
    data = (tmp_path / "run.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data)
    rec = read_run(cut)
    assert not rec.complete and set(rec.messages) == {"/scene"} and "cpsnav.run" in rec.metadata
    header_end = len(MAGIC) + 9 + int.from_bytes(data[len(MAGIC) + 1:len(MAGIC) + 9], "little")
    for size in (header_end, header_end - 3, len(MAGIC)):  # the header only, or cut in it
        cut.write_bytes(data[:size])
        rec = read_run(cut)
        assert (rec.count, rec.metadata, rec.complete) == (0, {}, False)
