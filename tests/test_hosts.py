"""Runs over several hosts, on loopback (the real hosts are tests/test_multihost.py's): the
deployment section is validated, plain TCP off loopback is refused in one line unless
--insecure (cpsnav.deploy.tls.check_secure, tested in test_deploy.py, applied by every
command), the credentials are the owner's only, and a launcher names the remote agents that
did not come up (one without the run's credentials never does) or loaded another scenario.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import cpsnav
from cpsnav.cli import main
from cpsnav.deploy.certs import make_certs
from cpsnav.errors import ConfigError
from cpsnav.runtime import shm
from cpsnav.zenoh_session import free_port, write_credentials

ROOT = Path(__file__).resolve().parents[1]
FIG20 = str(ROOT / "configs/paper/fig20_burst_loss.yaml")
HOSTS = "hosts: {robot: [sensor, guidance, plant], base: [controller, monitor]}, launcher: base"
READY_S = 20  # the launcher's wait for every agent (a loaded machine imports slowly)


def _deployment(router: str = "tcp/127.0.0.1:7447", more: str = "") -> str:
    return f"deployment={{router: {router!r}, {HOSTS}{more}}}"


@pytest.mark.parametrize(("deployment", "error"), [
    ("{hosts: {a: [sensor, guidance, plant, controller, monitor]}, launcher: b}",
     "launcher 'b' is no host group"),
    ("{hosts: {a: [sensor, guidance, plant, controller], b: [monitor, plant]}, launcher: a}",
     "node 'plant' is in two host groups (a and b)"),
    ("{hosts: {a: [sensor, guidance, plant, controller]}, launcher: a}",
     "node(s) monitor in no host group"),
    ("{hosts: {a: [sensor, guidance, plant, controller, monitor, lidar]}, launcher: a}",
     "no node 'lidar' in the graph"),
    ("{router: 'udp/10.0.0.1:7447', hosts: {a: [sensor]}, launcher: a}",
     "expected 'tcp/HOST:PORT' or 'tls/HOST:PORT'"),
])
def test_a_deployment_is_checked_against_the_graph(deployment, error):
    with pytest.raises(ConfigError, match=error.replace("(", r"\(").replace(")", r"\)")):
        cpsnav.load_scenario(FIG20, [f"deployment={deployment}"])


def test_the_shipped_deployment_is_fig20_on_two_hosts():
    example = cpsnav.load_scenario(ROOT / "configs/examples/fig20_two_hosts.yaml")
    fig20 = cpsnav.load_scenario(FIG20)
    assert example.deployment.remote() == dict.fromkeys(("sensor", "guidance", "plant"), "robot")
    assert (example.model_copy(update={"name": fig20.name, "deployment": None}).model_dump()
            == fig20.model_dump())


def test_a_deployment_runs_in_lockstep_only():
    with pytest.raises(ConfigError, match="lockstep only"):
        cpsnav.load_scenario(FIG20, [_deployment()], run={"mode": "realtime"})


def test_every_command_refuses_plain_tcp_off_loopback_in_one_line(tmp_path, capsys):
    ep = "tcp/10.0.0.1:7447"
    refusal = ["cpsnav: config error:", f"endpoint {ep}: refusing a plain tcp link off "
               f"loopback; use tls/10.0.0.1:7447 with --certs DIR, or pass --insecure"]
    commands = [["router", "--listen", ep],
                ["agent", "plant", "--config", FIG20, "--run", "r", "--connect", ep],
                ["run", FIG20, "--set", _deployment(ep), "--out", str(tmp_path / "run")],
                ["run", FIG20, "--set", _deployment(), "--connect", ep, "--out",
                 str(tmp_path / "run")]]
    for argv in commands:
        assert main(argv) == 2, argv
        assert capsys.readouterr().err.splitlines() == refusal
    assert not list(tmp_path.glob("run*/*"))  # refused before anything started


def test_every_command_refuses_tls_without_its_certificates_in_one_line(tmp_path, capsys):
    ep = "tls/10.0.0.1:7447"
    certs = tmp_path / "certs"
    make_certs(certs, ["router"])  # none for the nodes or the launcher
    run = ["run", FIG20, "--set", _deployment(ep), "--out", str(tmp_path / "run")]
    agent = ["agent", "plant", "--config", FIG20, "--run", "r", "--connect", ep]
    refusals = [
        (["router", "--listen", ep], f"endpoint {ep}: tls needs certificates (--certs DIR, "
                                     f"made by `cpsnav certs DIR`)"),
        (agent, f"endpoint {ep}: tls needs certificates (--certs DIR, made by `cpsnav certs "
                f"DIR`)"),
        (run, f"endpoint {ep}: tls needs certificates (--certs DIR, made by `cpsnav certs "
              f"DIR`)"),
        ([*agent, "--certs", str(certs)], f"--certs {certs}: no plant.pem (make it with "
                                          f"`cpsnav certs {certs} --names plant`)"),
        ([*run, "--certs", str(certs)], f"--certs {certs}: no launcher.pem (make it with "
                                        f"`cpsnav certs {certs} --names launcher`)"),
        (["router", "--listen", ep, "--acl", str(tmp_path / "acl.json5")],
         f"--acl {tmp_path / 'acl.json5'}: its subjects are certificate names; give --certs "
         f"DIR too"),
        (["run", FIG20, "--certs", str(certs), "--out", str(tmp_path / "run")],
         f"--certs {certs}: a run on one host stays on loopback; only a deployment over "
         f"several hosts uses certificates")]
    for argv, message in refusals:
        assert main(argv) == 2, argv
        assert capsys.readouterr().err.splitlines() == ["cpsnav: config error:", message]
    assert not list(tmp_path.glob("run*/*"))  # refused before anything started


def test_credentials_are_new_private_and_never_overwritten(tmp_path, capsys):
    path = tmp_path / "creds"
    assert main(["credentials", str(path)]) == 0
    assert path.stat().st_mode & 0o777 == 0o600
    user, _, password = path.read_text().strip().partition(":")
    assert user == "cpsnav" and len(password) == 64
    before = path.read_text()
    assert main(["credentials", str(path)]) == 2
    assert "never overwritten" in capsys.readouterr().err and path.read_text() == before
    path.chmod(0o644)
    assert main(["router", "--listen", "tcp/127.0.0.1:7447", "--auth", str(path)]) == 2
    assert "readable or writable by others (mode 644); chmod 600 it" in capsys.readouterr().err


def _cpsnav(*args: str, log: Path) -> subprocess.Popen:
    with open(log, "wb") as out:
        return subprocess.Popen([sys.executable, "-m", "cpsnav.cli", *args], cwd=ROOT,
                                env={**os.environ, "PYTHONPATH": str(ROOT)},
                                stdin=subprocess.DEVNULL, stdout=out, stderr=out)


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM (each leaves as on a user's stop, removing its shared memory), SIGKILL after
    10 s."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture
def router(tmp_path):
    """`cpsnav router` from a zenohd json5 config on a free loopback port, admitting only
    the credentials `creds`: (endpoint, creds)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = tmp_path / "zenohd.json5"
    conf.write_text(f'// a zenohd config\n{{ mode: "router", listen: {{ endpoints: ["{ep}"] }},'
                    f' scouting: {{ multicast: {{ enabled: true }} }}, }}\n')
    creds = write_credentials(tmp_path / "creds")
    log = tmp_path / "router.log"
    proc = _cpsnav("router", "--config", str(conf), "--auth", str(creds), log=log)
    try:
        deadline = time.monotonic() + 30
        while f'["{ep}"]' not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        yield ep, creds
    finally:
        _stop([proc])


def _launch(tmp_path: Path, ep: str, creds: Path, run_id: str, *more: str):
    return subprocess.run(
        [sys.executable, "-m", "cpsnav.cli", "run", FIG20, "--duration", "2", "--set",
         _deployment(ep, f", ready_timeout_s: {READY_S}"), "--run", run_id, "--auth", str(creds),
         "--out", str(tmp_path / run_id), *more],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
        text=True, timeout=120)


def test_the_launcher_names_the_remote_agent_that_lacks_the_credentials(router, tmp_path):
    ep, creds = router
    wrong = write_credentials(tmp_path / "wrong")
    agents = {name: _cpsnav("agent", name, "--config", FIG20, "--duration", "2", "--set",
                            _deployment(ep, f", ready_timeout_s: {READY_S}"), "--run", "r1",
                            "--auth", str(wrong if name == "plant" else creds),
                            log=tmp_path / f"{name}.log")
              for name in ("sensor", "guidance", "plant")}
    try:
        done = _launch(tmp_path, ep, creds, "r1")
        assert done.returncode == 1, done.stderr
        assert ("status aborted (remote agent(s) plant of host group robot did not come up "
                f"within {READY_S} s (no liveliness token cpsnav/r1/alive/plant))") in done.stdout
        for name in ("sensor", "guidance"):  # they leave with the launcher
            assert agents[name].wait(30) == 0, (tmp_path / f"{name}.log").read_text()
    finally:
        _stop(list(agents.values()))


def test_the_launcher_refuses_a_remote_agent_with_another_scenario(router, tmp_path):
    ep, creds = router
    agents = [_cpsnav("agent", name, "--config", FIG20, "--duration",
                      "3" if name == "guidance" else "2", "--set",
                      _deployment(ep, f", ready_timeout_s: {READY_S}"), "--run", "r2",
                      "--auth", str(creds), log=tmp_path / f"{name}.log")
              for name in ("sensor", "guidance", "plant")]
    try:
        done = _launch(tmp_path, ep, creds, "r2")
        assert done.returncode == 1, done.stderr
        assert "agent guidance (host group robot) loaded another scenario" in done.stdout
    finally:
        _stop(agents)


def test_a_remote_agent_that_dies_mid_run_is_named(router, tmp_path):
    ep, creds = router
    agents = {name: _cpsnav("agent", name, "--config", FIG20, "--duration", "30", "--set",
                            _deployment(ep, f", ready_timeout_s: {READY_S}"), "--run", "r3",
                            "--auth", str(creds), log=tmp_path / f"{name}.log")
              for name in ("sensor", "guidance", "plant")}
    err = tmp_path / "launcher.err"
    killed = shm.SegmentLog()
    with open(err, "wb") as log:
        launcher = subprocess.Popen(
            [sys.executable, "-m", "cpsnav.cli", "run", FIG20, "--duration", "30", "--set",
             _deployment(ep, f", ready_timeout_s: {READY_S}"), "--run", "r3", "--auth",
             str(creds), "--out", str(tmp_path / "r3")],
            cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
            stderr=log, text=True)
    try:
        deadline = time.monotonic() + 60
        while "RTF" not in err.read_text():  # the status line: the run is under way
            assert launcher.poll() is None and time.monotonic() < deadline, err.read_text()
            time.sleep(0.05)
        killed.record([agents["plant"].pid])  # killed so, it removes none of its segments
        agents["plant"].kill()
        out, _ = launcher.communicate(timeout=60)
        assert launcher.returncode == 1
        assert ("status aborted (remote agent plant (host group robot) lost its liveliness "
                "token (died, hung or disconnected))") in out
    finally:
        _stop([launcher, *agents.values()])
        killed.remove()
