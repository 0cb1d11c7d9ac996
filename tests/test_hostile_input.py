"""A stranger on the run's bus: garbage and forged messages under a real run's prefix are
dropped and counted (summary.json malformed_dropped), and the run completes as it would
have. Each test starts `cpsnav run` as a subprocess, learns the launcher's endpoint and the
run's prefix from an agent's command line and the run's credentials from its environment
(an insider: only the run's own user can read them), and publishes on its own loopback
session."""

import json
import time
from pathlib import Path

from run_bus import end_run, flag, run_agent, start_run

from cpsnav import messages as m
from cpsnav.runtime import wire
from cpsnav.zenoh_session import AUTH_ENV, open_session, wait_for_liveliness

LOCKSTEP_S = 30.0  # about 4 s of wall time: the attack lands while the run goes on
REALTIME_S = 4.0


def _hostile_run(tmp_path: Path, attack, duration_s: float, *sets: str) -> dict:
    """Run the scenario for duration_s; `attack(session, prefix)` once every agent is alive,
    from a session with the run's credentials (an insider's: read from an agent's
    environment); the summary."""
    out = tmp_path / "run"
    proc = start_run(out, duration_s, *sets)
    try:
        argv, env = run_agent(out)
        prefix, auth = flag(argv, "--prefix"), Path(env[AUTH_ENV])
        with open_session(connect=[flag(argv, "--connect")], auth=auth) as session:
            bus_recorder = ("recorder",) if "run.mode=realtime" not in sets else ()
            for name in ("sensor", "guidance", "controller", "plant", "monitor", *bus_recorder):
                assert wait_for_liveliness(session, wire.alive_key(prefix, name), 60)
            time.sleep(0.5)  # gossip links this session to every peer: they hear it directly
            attack(session, prefix)
            proc.wait(120)
    finally:
        end_run(proc)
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
