"""The shim over real Zenoh on loopback: publisher, shim and subscriber as three processes.

The subscriber must receive exactly the messages that `Link`, run offline with the same seed,
delivers, in order; the shim's own records must replay identically from their send times.
"""

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import yaml

from channel.config import load_shim_config
from channel.link import Link
from channel.records import FateRecord
from cpsnav.zenoh_session import (
    endpoint,
    free_port,
    open_session,
    run_credentials,
    wait_for_liveliness,
)

ROOT = Path(__file__).resolve().parents[1]
PEER = ROOT / "tests" / "zenoh_peer.py"
N = 200
SEED = 42


def _spawn(args: list[str]) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=10)


def _write_config(tmp_path: Path, prefix: str, port: int) -> Path:
    data = {
        "seed": 0,  # overridden on the command line
        "prefix": prefix,
        "zenoh": {"listen": [endpoint(port)]},
        "links": [
            {
                "name": "data",
                "source": f"{prefix}/in/data",
                "destination": f"{prefix}/out/data",
                "loss": [{"kind": "bernoulli", "p": 0.3}],
                "delay": {"kind": "uniform", "base_s": 0.001, "jitter_s": 0.004},
            },
            {"name": "probe", "source": f"{prefix}/in/probe", "destination": f"{prefix}/out/probe"},
        ],
    }
    path = tmp_path / "shim.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_subscriber_gets_exactly_the_offline_delivered_set(tmp_path):
    prefix = f"test/shim{uuid.uuid4().hex[:8]}"
    port = free_port()
    cfg_path = _write_config(tmp_path, prefix, port)
    records_path = tmp_path / "records.jsonl"
    common = [
        "--connect", endpoint(port),
        "--data-key", f"{prefix}/out/data",
        "--probe-key", f"{prefix}/out/probe",
        "--sub-ready", f"{prefix}/ready/sub",
        "--sub-done", f"{prefix}/done/sub",
    ]  # fmt: skip
    config = load_shim_config(cfg_path)
    offline = Link(config.links[0].name, config.links[0], SEED)
    expected = [r.seq for r in (offline.send(i * 1e-3) for i in range(N)) if r.delivered]
    assert 0 < len(expected) < N

    procs = []
    try:
        shim = _spawn(
            ["-m", "channel.shim", "--config", str(cfg_path), "--seed", str(SEED),
             "--records", str(records_path)]
        )  # fmt: skip
        procs.append(shim)
        sub = _spawn(
            [str(PEER), "sub", *common, "--outputs", f"{prefix}/out/**",
             "--expect", str(len(expected)), "--timeout", "30"]
        )  # fmt: skip
        procs.append(sub)
        pub = _spawn(
            [str(PEER), "pub", *common, "--data-key", f"{prefix}/in/data",
             "--probe-key", f"{prefix}/in/probe", "--shim-ready", f"{prefix}/ready/shim",
             "--count", str(N)]
        )  # fmt: skip
        procs.append(pub)

        sub_out, sub_err = sub.communicate(timeout=50)
        assert sub.returncode == 0, sub_err
        pub_out, pub_err = pub.communicate(timeout=10)
        assert pub.returncode == 0, pub_err
        shim.send_signal(signal.SIGTERM)
        shim_out, shim_err = shim.communicate(timeout=10)
        assert shim.returncode == 0, shim_err
    finally:
        for proc in procs:
            _stop(proc)

    received = json.loads(sub_out)["received"]
    assert received == expected  # the exact set, in FIFO order

    summary = json.loads(shim_out.strip().splitlines()[-1])
    assert summary["malformed"] == 1  # the DELETE sample: counted and dropped
    data = summary["links"]["data"]
    assert (data["sent"], data["delivered"]) == (N, len(expected))

    # the shim's records replay exactly from their own send times
    records = [
        FateRecord.from_dict(json.loads(line)) for line in records_path.read_text().splitlines()
    ]
    mine = [r for r in records if r.link == "data"]
    replay = Link(config.links[0].name, config.links[0], SEED)
    assert [replay.send(r.t_send) for r in mine] == mine


def _run_shim(*args: str) -> subprocess.CompletedProcess:
    """Run the shim to completion (for runs that must exit before starting)."""
    return subprocess.run(
        [sys.executable, "-m", "channel.shim", *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=30,
    )


def test_config_error_exits_2_before_starting(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("links:\n  - {name: a, source: x, destination: y, delay: {kind: uniform}}\n")
    proc = _run_shim("--config", str(bad))
    assert proc.returncode == 2
    assert f"{bad}: links[0].delay.jitter_s: Field required" in proc.stderr


def test_bad_seed_override_exits_2(tmp_path):
    cfg = tmp_path / "ok.yaml"
    cfg.write_text("links:\n  - {name: a, source: x, destination: y}\n")
    proc = _run_shim("--config", str(cfg), "--seed", "-1")
    assert proc.returncode == 2
    assert f"{cfg}: seed: Input should be greater than or equal to 0" in proc.stderr


def test_with_auth_the_shim_relays_for_sessions_with_the_credentials_only(tmp_path):
    prefix, port = f"test/shim{uuid.uuid4().hex[:8]}", free_port()
    cfg_path = tmp_path / "shim.yaml"
    cfg_path.write_text(yaml.safe_dump({"prefix": prefix, "zenoh": {"listen": [endpoint(port)]},
                                        "links": [{"name": "data", "source": f"{prefix}/in",
                                                   "destination": f"{prefix}/out"}]}))
    with run_credentials() as auth:
        shim = _spawn(["-m", "channel.shim", "--config", str(cfg_path), "--auth", str(auth)])
        try:
            with (open_session(connect=[endpoint(port)], auth=auth) as ours,
                  open_session(connect=[endpoint(port)]) as theirs):
                assert wait_for_liveliness(ours, f"{prefix}/ready/shim", 30)
                heard: dict[str, list[bytes]] = {"ours": [], "theirs": []}
                subs = [s.declare_subscriber(f"{prefix}/out", lambda x, k=k: heard[k].append(
                    x.payload.to_bytes())) for k, s in (("ours", ours), ("theirs", theirs))]
                time.sleep(0.5)  # the subscribers are declared to the shim
                for i in range(20):
                    ours.put(f"{prefix}/in", b"ours %d" % i)
                    theirs.put(f"{prefix}/in", b"theirs %d" % i)
                deadline = time.monotonic() + 10
                while len(heard["ours"]) < 20 and time.monotonic() < deadline:
                    time.sleep(0.05)
                time.sleep(0.3)
                for sub in subs:
                    sub.undeclare()
            shim.send_signal(signal.SIGTERM)
            out, err = shim.communicate(timeout=10)
            assert shim.returncode == 0, err
        finally:
            _stop(shim)
    assert heard["ours"] == [b"ours %d" % i for i in range(20)]  # nothing of the outsider's
    assert heard["theirs"] == []
    assert json.loads(out.strip().splitlines()[-1])["links"]["data"]["sent"] == 20


def test_a_missing_credentials_file_exits_2(tmp_path):
    cfg = _write_config(tmp_path, "test/shim", free_port())
    result = _run_shim("--config", str(cfg), "--auth", str(tmp_path / "none"))
    assert result.returncode == 2 and "no such file" in result.stderr
