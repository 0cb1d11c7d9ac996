"""The live status line: redrawn in place on a terminal, plain lines in a log."""

import io

from cpsnav.launch import StatusLine


class FakeRecorder:
    def status(self) -> dict:
        return {"sim_time_s": 1.5, "losses": 3, "loss_holds": 2,
                "failed": {"paper": 2, "reaching": 1, "signed": 0}, "first_fail_s": 1.4,
                "collided": False}


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_when_not_a_terminal():
    log = io.StringIO()
    line = StatusLine(FakeRecorder(), 30.0, True, stream=log)
    line.update(force=True)
    line.update(force=True)
    line.close()
    text = log.getvalue()
    assert "\r" not in text and "\033" not in text
    rows = text.splitlines()
    assert len(rows) == 3 and all(r.startswith("t   1.50/30 s") for r in rows)
    assert "losses 3" in rows[0] and "loss holds 2" in rows[0]
    assert "failed paper 2 reaching 1 signed 0, FIRST FAILURE at 1.40 s" in rows[0]


def test_redrawn_in_place_on_a_terminal():
    tty = Terminal()
    line = StatusLine(FakeRecorder(), 30.0, True, stream=tty)
    line.update(force=True)
    line.close()
    text = tty.getvalue()
    assert text.startswith("\rt   1.50/30 s") and text.endswith("\n")
    assert text.count("\n") == 1


def test_disabled_writes_nothing():
    log = io.StringIO()
    line = StatusLine(FakeRecorder(), 30.0, False, stream=log)
    line.update(force=True)
    line.close()
    assert log.getvalue() == ""


class ClosedPipe(Terminal):
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_stderr_silences_the_line_and_the_run_goes_on(tmp_path):
    line = StatusLine(FakeRecorder(), 30.0, True, stream=ClosedPipe())
    line.update(force=True)
    line.close()
    assert not line.enabled


def test_cpsnav_run_with_its_output_piped_into_head_still_writes_the_summary(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    config = Path(__file__).resolve().parent.parent / "configs/paper/fig19_random_loss.yaml"
    out = tmp_path / "run"
    cmd = (f"{sys.executable} -m cpsnav.cli run {config} --transport inproc --duration 3 "
           f"--out {out} 2>&1 | head -c 1")
    done = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True,
                          timeout=120)
    assert done.stdout and json.loads((out / "summary.json").read_text())["status"] == "completed"
