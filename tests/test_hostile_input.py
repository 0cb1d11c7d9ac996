"""A stranger on the run's bus: garbage and forged messages under a real run's prefix are
dropped and counted (summary.json malformed_dropped), and the run completes as it would
have. Each test starts `cpsnav run` as a subprocess, learns the launcher's endpoint and the
run's prefix from an agent's command line, and publishes on its own loopback session."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from cpsnav import messages as m
from cpsnav.runtime import wire
from cpsnav.zenoh_session import open_session, wait_for_liveliness

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs/paper/fig20_burst_loss.yaml"
LOCKSTEP_S = 30.0  # about 4 s of wall time: the attack lands while the run goes on
REALTIME_S = 4.0


def _agent_argv(out: Path, timeout_s: float = 60.0) -> list[str]:
    """The command line of one agent of the run into `out` (it runs in `out`.partial-<id>
    until it is complete)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for entry in Path("/proc").iterdir():
            try:
                argv = (entry / "cmdline").read_bytes().decode().split("\0")
            except OSError:
                continue
            if "agents.node" in argv and any(
                    a.startswith(f"{out}.partial-") and a.endswith("config.json") for a in argv):
                return argv
        time.sleep(0.05)
    raise AssertionError("no agent of the run appeared")


def _hostile_run(tmp_path: Path, attack, duration_s: float, *sets: str) -> dict:
    """Run the scenario for duration_s; `attack(session, prefix)` once every agent is alive;
    the summary."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cpsnav.cli", "run", str(CONFIG), "--set",
         f"run.duration_s={duration_s}", *(a for s in sets for a in ("--set", s)),
         "--out", str(out)],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        argv = _agent_argv(out)
        connect, prefix = (argv[argv.index(flag) + 1] for flag in ("--connect", "--prefix"))
        with open_session(connect=[connect]) as session:
            bus_recorder = ("recorder",) if "run.mode=realtime" not in sets else ()
            for name in ("sensor", "guidance", "controller", "plant", "monitor", *bus_recorder):
                assert wait_for_liveliness(session, wire.alive_key(prefix, name), 60)
            time.sleep(0.5)  # gossip links this session to every peer: they hear it directly
            attack(session, prefix)
            proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return json.loads((out / "summary.json").read_text())


def _put(session, key: str, payload: bytes, attachment: bytes | None = None) -> None:
    if attachment is None:
        session.put(key, payload)
    else:
        session.put(key, payload, attachment=attachment)


def test_garbage_envelopes_are_dropped_and_counted(tmp_path):
    def attack(session, prefix):
        stop = wire.in_key(prefix, "plant", "stop")
        _put(session, stop, b"garbage", b"\xff\x00garbage")
        _put(session, stop, b"no attachment")
        _put(session, stop, b"", b"\x07")
        _put(session, wire.out_key(prefix, "plant", "batch"), b"junk", b"\x01junk")

    summary = _hostile_run(tmp_path, attack, LOCKSTEP_S)
    assert summary["status"] == "completed", summary["error"]
    assert summary["sim_time_s"] == LOCKSTEP_S
    dropped = summary["malformed_dropped"]
    assert dropped["plant"]["in/plant/stop"] == {"envelope": 2, "attachment": 1}
    for node in ("sensor", "controller"):
        assert dropped[node]["out/plant/batch"] == {"envelope": 1}


def test_a_forged_progress_is_refused(tmp_path):
    def attack(session, prefix):
        forged = wire.BatchHeader(10**15, 0, [], [])
        _put(session, wire.out_key(prefix, "plant", "bulk"), b"", forged.pack())
        _put(session, wire.out_key(prefix, "plant", "batch"), b"", forged.pack())

    summary = _hostile_run(tmp_path, attack, LOCKSTEP_S)
    assert summary["status"] == "completed", summary["error"]
    assert summary["sim_time_s"] == LOCKSTEP_S
    dropped = summary["malformed_dropped"]
    assert dropped["recorder"]["out/plant/bulk"] == {"progress": 1}
    assert dropped["monitor"]["out/plant/bulk"] == {"progress": 1}
    assert dropped["sensor"]["out/plant/batch"] == {"progress": 1}


def test_future_stamped_commands_and_emits_are_dropped_in_realtime(tmp_path):
    def attack(session, prefix):
        cmd = m.encode(m.Command(1e6, 5.0, 5.0))
        _put(session, wire.in_key(prefix, "plant", "cmd"), cmd,
             wire.EmitHeader(0, 0, time.monotonic_ns()).pack())
        _put(session, wire.out_key(prefix, "controller", "cmd"), cmd,
             wire.EmitHeader(10**15, 0, time.monotonic_ns()).pack())

    summary = _hostile_run(tmp_path, attack, REALTIME_S, "run.mode=realtime")
    assert summary["status"] == "completed", summary["error"]
    assert summary["malformed_dropped"]["plant"]["in/plant/cmd"] == {"time": 1}
    assert summary["relay"]["malformed"] == 2  # the relay's link and the recording
    cmd_link = next(v for k, v in summary["links"].items() if "cmd" in k)
    # commands after the forged ones still get through: about 4 s at the controller's rate
    assert cmd_link["delivered"] + cmd_link["dropped"] >= 0.8 * REALTIME_S * 10
    assert summary["step_timing_ms"]["plant"]["malformed_dropped"] == 1
