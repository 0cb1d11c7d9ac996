"""A lockstep run split over three hosts records the same content as the run in process,
over plain TCP (--insecure) and over mutual TLS with the graph's access control.

The hosts are network namespaces on one bridged LAN that the test makes and always removes
(tests/netns.py, 10.77.0.0/24 inside them only): `router` runs `cpsnav router` on
10.77.0.1:7447, `robot` the sensor, guidance and plant (`cpsnav agent NAME`), and `base` the
launcher (`cpsnav run`) with the controller, the monitor and the recorder. The scenario is
the shipped configs/examples/fig20_two_hosts.yaml (Fig. 20 in full, 30 s of simulated time,
with its deployment; test_hosts.py checks it is Fig. 20).
- Plain TCP: every process has one shared credentials file (`cpsnav credentials`) and, the
  links being off loopback, --insecure; without it the launcher refuses to start. `cpsnav
  verify` then replays the split run on one host.
- TLS: `cpsnav certs` (the router's certificate names its address), `cpsnav deploy acl`,
  the router on tls/10.77.0.1:7447 with --certs and --acl, everyone else with --certs and
  no --insecure, no credentials. Three intruders are there during the whole run
  (tests/intruder.py): a session with no certificate and one with another authority's,
  which must link with no one and hear nothing (they also subscribe to what a sensor
  certificate may hear), and a process with our `guidance` certificate that keeps forging
  the controller's batches and the plant's stop, which the router's access control must
  refuse: no malformed message anywhere, and the content hash still equals in process.
Needs root and `ip`: without them the tests fail, saying so.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import netns
import pytest

import cpsnav
from cpsnav.replay import verify

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "configs/examples/fig20_two_hosts.yaml"  # Fig. 20, deployed
ROUTER = f"tcp/{netns.address(0)}:7447"
HOSTS = {"router": [], "robot": ["sensor", "guidance", "plant"],
         "base": ["controller", "monitor"]}  # as the scenario's deployment
RUN_ID = "multihost-fig20"
TIMEOUT_S = 120.0
TLS_ROUTER = f"tls/{netns.address(0)}:7447"
TLS_RUN_ID = "multihost-tls"
FORGED = ["out/controller/batch", "in/plant/stop"]  # another node's output, the stop
SENSOR_INPUTS = ["out/plant/batch", "in/sensor/**"]  # what a sensor certificate may hear
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cpsnav(ns: str, *args: str) -> list[str]:
    """The command line of `cpsnav ARGS` inside namespace `ns`."""
    return ["ip", "netns", "exec", ns, sys.executable, "-m", "cpsnav.cli", *args]


def _intruder(ns: str, *args: str) -> list[str]:
    """The command line of tests/intruder.py ARGS inside namespace `ns`."""
    return ["ip", "netns", "exec", ns, sys.executable, str(ROOT / "tests/intruder.py"), *args]


def _cli(*args: str) -> None:
    """`cpsnav ARGS` on this host; AssertionError with its output if it fails."""
    done = subprocess.run([sys.executable, "-m", "cpsnav.cli", *args], cwd=ROOT, env=ENV,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def _start(command: list[str], log: Path) -> subprocess.Popen:
    with open(log, "wb") as out:
        return subprocess.Popen(command, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
                                stdin=subprocess.DEVNULL, stdout=out, stderr=out,
                                start_new_session=True)


def _wait_for_line(log: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in log.read_text(errors="replace"):
        assert proc.poll() is None, f"exited {proc.returncode}: {log.read_text()}"
        assert time.monotonic() < deadline, f"no {text!r} in {log}: {log.read_text()}"
        time.sleep(0.05)


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait()


def _split_run(ns: dict[str, str], scenario: str, args: list[str], out: Path,
               procs: list[subprocess.Popen], tmp_path: Path) -> None:
    """The robot group's agents in their namespace, the launcher (the base group) in its
    own, with `args` (router, run id, security) for all; each must end the run with 0."""
    agents = {name: _start(_cpsnav(ns["robot"], "agent", name, "--config", scenario, *args),
                           tmp_path / f"{name}.log")
              for name in HOSTS["robot"]}
    procs += agents.values()
    launcher = subprocess.run(_cpsnav(ns["base"], "run", scenario, *args, "--out", str(out)),
                              cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S,
                              env=ENV)
    assert launcher.returncode == 0, launcher.stdout + launcher.stderr
    for name, proc in agents.items():  # they leave with the run
        assert proc.wait(30) == 0, (tmp_path / f"{name}.log").read_text()


def _split_summary(out: Path, router: str, run_id: str) -> dict:
    """The split run's summary, once its namespaces are gone: completed through `router` as
    run `run_id`, no message dropped as malformed."""
    assert not [n for n in netns.namespaces() if n.startswith(f"{netns.PREFIX}{os.getpid()}-")]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed", summary["error"]
    assert summary["endpoint"] == router and summary["run_id"] == run_id
    assert summary["malformed_dropped"] == {}
    return summary


def test_fig20_over_three_hosts_hashes_as_in_process(tmp_path):
    scenario = str(SCENARIO)
    connect = ["--connect", ROUTER]  # the scenario's router is a placeholder
    creds = tmp_path / "credentials"
    subprocess.run([sys.executable, "-m", "cpsnav.cli", "credentials", str(creds)], cwd=ROOT,
                   check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    auth = ["--auth", str(creds)]
    out = tmp_path / "run"
    start = time.monotonic()
    procs: list[subprocess.Popen] = []
    with netns.lan(list(HOSTS)) as ns:
        try:
            refused = subprocess.run(
                _cpsnav(ns["base"], "run", scenario, *connect, "--run", RUN_ID, *auth,
                        "--out", str(tmp_path / "refused")),
                cwd=ROOT, capture_output=True, text=True, timeout=60, env=ENV)
            assert refused.returncode == 2, refused.stderr
            assert refused.stderr.strip().splitlines() == [
                "cpsnav: config error:", f"endpoint {ROUTER}: refusing a plain tcp link off "
                f"loopback; use tls/{ROUTER[4:]} with --certs DIR, or pass --insecure"]
            router_log = tmp_path / "router.log"
            router = _start(_cpsnav(ns["router"], "router", "--listen", ROUTER, *auth,
                                    "--insecure"), router_log)
            procs.append(router)
            _wait_for_line(router_log, "cpsnav router: listening", router, 60)
            _split_run(ns, scenario, [*connect, "--run", RUN_ID, *auth, "--insecure"], out,
                       procs, tmp_path)
        finally:
            _stop(procs)
    wall = time.monotonic() - start
    summary = _split_summary(out, ROUTER, RUN_ID)
    assert set(summary["agent_exit_status"]) == set(HOSTS["base"])  # the others ran elsewhere
    inproc = cpsnav.run(cpsnav.load_scenario(scenario), tmp_path / "inproc",
                        transport="inproc")
    print(f"\nfig20 over 3 namespaces: {summary['content_hash']} "
          f"(in process: {inproc.content_hash}); {wall:.1f} s with the namespaces")
    assert summary["content_hash"] == inproc.content_hash
    replay = verify(out)  # over Zenoh, every node on this host
    assert replay.equal and replay.rerun.data["endpoint"].startswith("tcp/127.0.0.1:")


def _intruder_report(proc: subprocess.Popen, log: Path) -> dict:
    """SIGTERM an intruder; the JSON line it prints on the way out."""
    proc.terminate()
    assert proc.wait(30) == 0, log.read_text()
    lines = log.read_text().splitlines()
    assert lines[0] == "ready", lines
    return json.loads(lines[-1])


def test_fig20_over_tls_with_the_acl_keeps_intruders_out(tmp_path):
    scenario = str(SCENARIO)
    certs, theirs = tmp_path / "certs", tmp_path / "theirs"
    _cli("certs", str(certs), "--config", scenario, "--router-san", netns.address(0))
    _cli("certs", str(theirs), "--names", "sensor")  # another authority
    acl = tmp_path / "acl.json5"
    _cli("deploy", "acl", scenario, "--out", str(acl))
    common = ["--connect", TLS_ROUTER, "--run", TLS_RUN_ID, "--certs", str(certs)]
    prefix = f"cpsnav/{TLS_RUN_ID}"
    out = tmp_path / "run"
    start = time.monotonic()
    procs: list[subprocess.Popen] = []
    with netns.lan(list(HOSTS)) as ns:
        try:
            router_log = tmp_path / "router.log"
            router = _start(_cpsnav(ns["router"], "router", "--listen", TLS_ROUTER,
                                    "--certs", str(certs), "--acl", str(acl)), router_log)
            procs.append(router)
            _wait_for_line(router_log, "cpsnav router: listening", router, 60)
            intruders = {
                "no certificate": _intruder(ns["robot"], "listen", TLS_ROUTER, prefix,
                                            *SENSOR_INPUTS, "--ca", str(certs / "ca.pem")),
                "another authority": _intruder(ns["base"], "listen", TLS_ROUTER, prefix,
                                               *SENSOR_INPUTS, "--ca", str(certs / "ca.pem"),
                                               "--theirs", str(theirs)),
                "forger": _intruder(ns["robot"], "forge", TLS_ROUTER, prefix, *FORGED,
                                    "--certs", str(certs), "--as", "guidance")}
            started = {who: (_start(cmd, tmp_path / f"{who}.log"), tmp_path / f"{who}.log")
                       for who, cmd in intruders.items()}
            procs += [p for p, _ in started.values()]
            for proc, log in started.values():
                _wait_for_line(log, "ready", proc, 60)
            _split_run(ns, scenario, common, out, procs, tmp_path)
            reports = {who: _intruder_report(p, log) for who, (p, log) in started.items()}
        finally:
            _stop(procs)
    wall = time.monotonic() - start
    summary = _split_summary(out, TLS_ROUTER, TLS_RUN_ID)  # no forged batch reached a node
    inproc = cpsnav.run(cpsnav.load_scenario(scenario), tmp_path / "inproc",
                        transport="inproc")
    print(f"\nfig20 over TLS + ACL, 3 namespaces: "
          f"{summary['content_hash']} (in process: {inproc.content_hash}); {wall:.1f} s; "
          f"intruders {reports}")
    assert summary["content_hash"] == inproc.content_hash
    for who in ("no certificate", "another authority"):  # heard nothing, linked no one
        assert reports[who] == {"heard": [], "routers": 0, "peers": 0}, (who, reports[who])
    forger = reports["forger"]  # linked, kept forging while subscribers were there: refused
    assert forger["routers"] == 1 and forger["puts"] > 100 and forger["matched"] > 0, forger


def test_namespaces_are_removed_when_the_body_fails():
    sleeper = None
    try:
        with pytest.raises(RuntimeError, match="the body failed"):  # noqa: PT012
            with netns.lan(["a", "b"]) as ns:
                sleeper = subprocess.Popen(["ip", "netns", "exec", ns["b"], "sleep", "600"],
                                           start_new_session=True)
                deadline = time.monotonic() + 30
                while str(sleeper.pid) not in netns.ip("netns", "pids", ns["b"]).split():
                    assert time.monotonic() < deadline, "the sleeper never entered b"
                    time.sleep(0.02)
                raise RuntimeError("the body failed")
        assert sleeper.wait(10) is not None  # killed with its namespace
        assert not [n for n in netns.namespaces()
                    if n.startswith(f"{netns.PREFIX}{os.getpid()}-")]
    finally:
        if sleeper is not None and sleeper.poll() is None:
            sleeper.kill()
            sleeper.wait()


def test_leftovers_of_a_crashed_run_are_removed():
    netns.require()
    dead = next(pid for pid in range(4_000_000, 4_100_000) if not netns._pid_alive(pid))
    name = f"{netns.PREFIX}{dead}-router"
    netns.ip("netns", "add", name)
    try:
        assert name in netns.remove_leftovers()
        assert name not in netns.namespaces()
    finally:
        if name in netns.namespaces():
            netns.remove(name)


def test_without_root_the_multihost_tests_fail_saying_why():
    netns.require()  # this test drops root itself: it needs root to start with
    done = subprocess.run(
        ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable, "-c",
         "import netns; netns.require()"], cwd=ROOT / "tests", capture_output=True, text=True,
        timeout=60)
    assert done.returncode != 0
    assert ("multi-host test cannot run: not root (euid 65534): network namespaces need "
            "root") in done.stderr
