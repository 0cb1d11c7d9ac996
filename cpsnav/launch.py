"""The launcher behind `cpsnav run` and `cpsnav.run`: one config in, run.mcap and
summary.json out.

`run(config, out_dir, status=True, overwrite=False) -> summary` resolves the scenario's graph
(every node kind, built-in or user) and dispatches on config.run.transport and
config.run.mode. The resolved config goes to `<out_dir>/config.json` (any run can be replayed
from it). The run is written into `<out_dir>.partial-<run id>` and renamed to out_dir once its
summary is written; an out_dir that holds a run is replaced only with `overwrite`
(cpsnav.rundir). config.recording.mode `summary` leaves run.mcap out; `none` writes nothing:
the run's files (config.json for the agents, logs, summary.json) live in a temporary folder
that is removed at the end, and out_dir must be None.
inproc: every node and the recorder in this process (cpsnav.runtime.inproc). zenoh: the
recorder runs in its own process
(`python -m agents.recorder`), and every node in one of its own (`python -m agents.node
--name NAME`) under the run's own key prefix `cpsnav/<run id>` (32 random hex digits), so
runs at once never hear each other; only the run's own processes, which hold its credentials,
are on its bus (cpsnav.runtime.zenoh_run). An agent that dies, Ctrl-C (SIGINT) or SIGTERM end
the run with status "aborted" and an error naming the cause; what was recorded is kept. A
live status line (~4 Hz, `\\r`) on stderr shows sim time, real-time factor, losses and the
monitor's state. `live_port`: the recorder also serves the run to Foxglove on
127.0.0.1:live_port (cpsnav.record.live), the URL said on stderr before the run starts.

A run over several hosts (the scenario's `deployment:` section, a cpsnav.Hosts given):
every session of the run is a client of the router (`deployment.router` or `Hosts.connect`);
the launcher starts the recorder and the nodes of its own host group, each other group's
nodes are started on their host (`cpsnav agent NAME --run RUN_ID`) under the same run id,
and the run waits for all of them (`deployment.ready_timeout_s`). The run id is
`Hosts.run_id`, or a new one, printed with the command that starts a remote agent. With
`Hosts.certs` every session of this host links by mutual TLS: the hub and the recorder as
`launcher`, each local agent as its node.

Measurements in the summary (wall clock, never hashed): every run step_time_s (each node's
seconds inside its steps) and process_usage (per process: cpu_s, max_rss_mb; the
launcher's CPU counted from the run's start, an agent's and the recorder's over its life);
inproc runs recorder_time_s (the wall time inside the recorder's calls); zenoh runs add
startup_s and recorder_cpu_s; zenoh lockstep bus_hop_ms and bus_hop_ms_by_link (one-way
latency of each batch to each downstream agent), agent_busy_s and, with `probe`,
raw_hop_ms(_by_link) and raw_hop_malformed_dropped; zenoh realtime link_latency_ms,
step_timing_ms and control_period_jitter_ms; every run node_drops (what nodes dropped
themselves, cpsnav.node).
"""

import secrets
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from cpsnav import rundir
from cpsnav.atomic import write_bytes_atomic
from cpsnav.config import ScenarioConfig, digest
from cpsnav.errors import ConfigError, Interrupted
from cpsnav.graph import Graph
from cpsnav.hosts import Hosts
from cpsnav.nodes import node_factory
from cpsnav.record import Recorder, live
from cpsnav.runtime import signals, wire
from cpsnav.runtime.stats import cpu_s, process_usage

STATUS_EVERY_S = 0.25
LOG_EVERY_S = 2.0  # s, between plain status lines when stderr is not a terminal
RECORDER_COMMAND = [sys.executable, "-m", "agents.recorder"]


class StatusLine:
    """The live status line on stderr, redrawn at most every STATUS_EVERY_S on a terminal;
    elsewhere (a log file, CI) one plain line every LOG_EVERY_S."""

    def __init__(self, recorder, end_s: float, enabled: bool, stream=None):
        self.recorder, self.end_s, self.enabled = recorder, end_s, enabled
        self.stream = stream or sys.stderr
        self._tty = bool(getattr(stream, "isatty", lambda: False)())
        self._every = STATUS_EVERY_S if self._tty else LOG_EVERY_S
        self.start = time.monotonic()
        self.stopped: float | None = None  # when the run phase ended
        self._last = 0.0
        self._shown = False

    def restart(self) -> None:
        self.start = time.monotonic()

    def stop(self) -> None:
        """The run phase is over: the RTF shown no longer counts the shutdown."""
        if self.stopped is None:
            self.stopped = time.monotonic()

    def text(self) -> str:
        s = self.recorder.status()
        wall = (self.stopped or time.monotonic()) - self.start
        sim = s.get("sim_time_s", 0.0)
        rtf = f"{sim / wall:5.1f}x" if wall > 0 else "  -  "
        failed = s.get("failed") or {}
        monitor = f"loss holds {s.get('loss_holds', 0)}, failed " + " ".join(
            f"{check} {n}" for check, n in failed.items())
        if s.get("first_fail_s") is not None:
            monitor += f", FIRST FAILURE at {s['first_fail_s']:.2f} s"
        hit = "  COLLIDED" if s.get("collided") else ""
        return (f"t {sim:6.2f}/{self.end_s:g} s  RTF {rtf}  losses {s.get('losses', 0)}  "
                f"monitor: {monitor}{hit}")

    def update(self, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not force and now - self._last < self._every):
            return
        self._last = now
        self._write("\r" + self.text() + "\033[K" if self._tty else self.text() + "\n")
        self._shown = True

    def close(self) -> None:
        if self._shown:
            self.update(force=True)
            if self._tty:
                self._write("\n")

    def _write(self, text: str) -> None:
        if not self.enabled:
            return
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError:  # e.g. stderr piped into `head`: the run goes on without the line
            self.enabled = False


def run(config: ScenarioConfig, out_dir: Path | None, status: bool = True,
        probe: bool = False, overwrite: bool = False,
        live_port: int | None = None, hosts=None) -> dict[str, Any]:
    """Run the scenario; write run.mcap and summary.json into out_dir; return the summary.
    The run is written into a partial folder beside out_dir and moved into place once its
    summary is written (cpsnav.rundir); ConfigError before anything starts if out_dir holds
    a run and `overwrite` is not given, or if recording.mode is `none` and out_dir is given
    (or not `none` and out_dir is None). `probe` (Zenoh, lockstep): the agents send a raw
    Zenoh probe before each batch, and the summary gives their one-way latency beside the
    bus hops' and where the run's time went along its critical path (`critical_path`,
    cpsnav.runtime.critical_path; benchmarks/graph_speed.py). `live_port`: serve the run
    live to Foxglove (ConfigError before anything starts if foxglove-sdk is missing, the
    port is taken or recording.mode is not `full`). `hosts` (a cpsnav.Hosts): how to join a run over
    several hosts (the scenario's deployment); ConfigError before anything starts if it
    cannot be (e.g. a plain link off loopback without `insecure`,
    cpsnav.deploy.tls.check_secure)."""
    if live_port is not None:
        if config.recording.mode != "full":
            raise ConfigError(f"a live view serves run.mcap's messages: recording.mode "
                              f"{config.recording.mode} records none (use full)")
        live.check_available(live_port)
    graph, factory = node_factory(config)
    run_id = (hosts and hosts.run_id) or secrets.token_hex(16)  # the key prefix cpsnav/<id>
    routed = _routed(config, hosts, run_id)
    if config.recording.mode == "none":
        if out_dir is not None:
            raise ConfigError(f"{out_dir}: recording.mode none writes nothing; give no "
                              f"output folder")
        with tempfile.TemporaryDirectory(prefix="cpsnav-run-") as scratch, signals.handled():
            return _record(config, graph, factory, Path(scratch), run_id, status, probe, None,
                           routed)
    if out_dir is None:
        raise ConfigError(f"recording.mode {config.recording.mode} needs an output folder")
    out_dir = Path(out_dir)
    rundir.check_free(out_dir, overwrite)
    with rundir.Staging(out_dir, run_id) as stage, signals.handled():
        summary = _record(config, graph, factory, stage.path, run_id, status, probe,
                          live_port, routed)
        stage.commit(overwrite)  # signals still held: the run is moved in whole
    return summary


def _routed(config: ScenarioConfig, hosts, run_id: str):
    """The Routed run of a scenario with a deployment over Zenoh (None: a run on this
    host); ConfigError if it cannot be joined as `hosts` (a cpsnav.Hosts) says."""
    wire.run_prefix(run_id)  # a valid id
    hosts = hosts or Hosts()
    deployment = config.deployment
    if deployment is None or config.run.transport == "inproc":
        if hosts.connect is not None:
            raise ConfigError(f"--connect {hosts.connect}: only a zenoh run with a deployment "
                              f"section (which node runs on which host) uses a router")
        return None
    # imported here, as the other Zenoh-only modules: an in-process run loads none of them
    from cpsnav.deploy.tls import LAUNCHER, check_secure, tls_settings
    from cpsnav.runtime.zenoh_run import Routed
    from cpsnav.zenoh_session import check_credentials

    router = hosts.connect or deployment.router
    if router is None:
        raise ConfigError("deployment.router is not set: give --connect tcp/HOST:PORT")
    check_secure([router], tls=hosts.certs is not None, insecure=hosts.insecure)
    auth = None if hosts.auth is None else check_credentials(hosts.auth)
    remote = deployment.remote()
    if hosts.certs is not None:  # the certificates of this host's sessions are there
        for name in [LAUNCHER, *(n for n in config.graph.nodes if n not in remote)]:
            tls_settings(hosts.certs, name)
    if remote:
        print(f"cpsnav run: run id {run_id}; start the other hosts' agents with `cpsnav "
              f"agent NAME --config CONFIG --connect {router} --run {run_id}`: "
              f"{', '.join(f'{n} ({g})' for n, g in remote.items())}", file=sys.stderr)
    return Routed(router, auth, hosts.insecure, remote, deployment.ready_timeout_s,
                  hosts.certs)


def _record(config: ScenarioConfig, graph: Graph, factory, out_dir: Path, run_id: str,
            status: bool, probe: bool, live_port: int | None,
            routed=None) -> dict[str, Any]:
    """Run the scenario into out_dir (config.json, run.mcap, summary.json); the summary.
    SIGINT and SIGTERM (installed by the caller) are held from the shutdown on. `routed`:
    a run over several hosts (cpsnav.runtime.zenoh_run.Routed)."""
    meta = {"transport": config.run.transport, "mode": config.run.mode, "run_id": run_id}
    config_path = out_dir / rundir.CONFIG_NAME  # every run's: `cpsnav verify DIR` replays it
    write_bytes_atomic(config_path, config.model_dump_json(by_alias=True, indent=2).encode())
    if config.run.transport == "inproc":
        recorder = Recorder(out_dir, config, meta, live_port)
    else:
        from cpsnav.record.recorder_process import RecorderProcess

        live_args = [] if live_port is None else ["--live-port", str(live_port)]
        recorder = RecorderProcess([*RECORDER_COMMAND, *live_args], out_dir, config_path, meta)
    if live_port is not None:
        sys.stderr.write(f"live view: {live.url(live_port)} (Foxglove: open a connection, "
                         f"Foxglove WebSocket; layout {live.LAYOUT})\n")
    line = StatusLine(recorder, config.run.duration_s, status)
    timing: dict[str, Any] = {"mode": config.run.mode, "transport": config.run.transport,
                              "run_id": run_id}
    outcome = ("aborted", "did not start")
    cpu_start = cpu_s()
    segments = None  # zenoh: the shared-memory segments its processes map
    try:
        if config.run.transport == "inproc":
            outcome = _run_inproc(graph, factory, config.run.mode, recorder, line, timing)
        else:
            from cpsnav.runtime.shm import SegmentLog
            from cpsnav.runtime.zenoh_run import run_zenoh

            segments = SegmentLog()
            local = [n for n in graph.nodes if routed is None or n not in routed.remote]
            flags = [] if routed is None else [
                "--router", *(["--insecure"] if routed.insecure else []),
                *([] if routed.certs is None else ["--certs", str(routed.certs)])]
            commands = _agent_commands(local, wire.run_prefix(run_id), config_path,
                                       config.run.mode, [*(["--probe"] if probe else []),
                                                         *flags])
            outcome = run_zenoh(graph, config.run.mode, wire.run_prefix(run_id), recorder,
                                commands, out_dir / "logs", line, timing, segments, routed,
                                digest(config))
            if "step_timing_ms" in timing:  # realtime: the controller's period jitter
                timing["control_period_jitter_ms"] = _controller_jitter(graph, timing)
    finally:
        signals.hold()  # finish writing whatever happens now
        line.close()
        timing.setdefault("sim_time_s", recorder.status().get("sim_time_s", 0.0))
        timing.setdefault("wall_time_s", time.monotonic() - line.start)
        timing["process_usage"] = {**timing.get("process_usage", {}),
                                   "launcher": process_usage(cpu_start)}
        summary = recorder.finish(outcome[0], outcome[1], timing)
        if segments is not None:  # every process of the run has stopped now
            segments.remove()
    return summary


def _run_inproc(graph: Graph, factory, mode: str, recorder, line: StatusLine,
                timing: dict) -> tuple[str, str | None]:
    from cpsnav.runtime.inproc import run_inproc

    try:
        progress = (lambda _t: line.update()) if line.enabled else None
        result = run_inproc(graph, factory, recorder, on_progress=progress,
                            realtime=mode == "realtime")
    except Interrupted as e:
        return "aborted", str(e)
    finally:
        line.stop()
    timing["sim_time_s"] = result.sim_time_s
    timing["wall_time_s"] = result.wall_time_s
    timing["node_drops"] = result.node_drops
    timing["step_time_s"] = result.step_time_s
    timing["recorder_time_s"] = result.sink_time_s
    if graph.faults:
        timing["fault_rejected"] = result.fault_rejected
        timing["fault_missed_steps"] = result.fault_missed_steps
    if result.traceback:
        sys.stderr.write(result.traceback)
    return result.status, result.error


def _controller_jitter(graph: Graph, timing: dict) -> dict | None:
    """The period jitter of the (first) node of kind controller."""
    name = next((n for n, node in graph.nodes.items() if node.kind == "controller"), None)
    return timing["step_timing_ms"].get(name, {}).get("period_jitter")


def _agent_commands(names: list[str], prefix: str, config_path: Path, mode: str,
                    flags: list[str]):
    """The command of each named node's process, given the launcher's endpoint."""
    def commands(ep: str) -> dict[str, list[str]]:
        return {name: [sys.executable, "-m", "agents.node", "--name", name, "--connect", ep,
                       "--prefix", prefix, "--config", str(config_path), "--mode", mode,
                       *flags]
                for name in names}

    return commands
