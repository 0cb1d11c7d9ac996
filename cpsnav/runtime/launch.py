"""The launcher behind `cpsnav run`: one config in, run.mcap and summary.json out.

`run(config, out_dir, status=True) -> summary` dispatches on config.run.transport and
config.run.mode. inproc: every node and the recorder in this process (cpsnav.runtime.inproc).
zenoh: this process writes the resolved config to `<out_dir>/config.json`, starts the
recorder process (`python -m agents.recorder`, cpsnav.record.remote), opens a peer session
listening on 127.0.0.1 at a free port (multicast scouting off), hosts the hub (lockstep:
start and progress, the agents schedule themselves; realtime: the relay with the channel)
and starts one agent process per node under the run's own key prefix `cpsnav/<run id>`, so
runs at once never hear each other. It waits until every agent is alive (liveliness),
runs, and shuts the agents down (stop, SIGINT, SIGTERM, SIGKILL). An agent that dies,
Ctrl-C (SIGINT) or SIGTERM end the run with status "aborted" and an error naming the
cause; what was recorded is kept. A live status line (~4 Hz, `\\r`) on stderr shows sim
time, real-time factor, losses and the monitor's state.

Measurements in the summary (wall clock, never hashed): zenoh runs add startup_s and
recorder_cpu_s; zenoh lockstep bus_hop_ms and bus_hop_ms_by_link (one-way latency of each
batch to each downstream agent), agent_busy_s and, with `probe`, raw_hop_ms(_by_link) and
raw_hop_malformed_dropped; zenoh realtime link_latency_ms, step_timing_ms and
control_period_jitter_ms.
"""

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

from channel.zenoh_session import TokenWatch, close_quietly, endpoint, free_port, loopback_config
from cpsnav.atomic import write_bytes_atomic
from cpsnav.config import ScenarioConfig
from cpsnav.runtime import wire
from cpsnav.runtime.node import NS_PER_S
from cpsnav.runtime.ports import NODE_PORTS
from cpsnav.runtime.procs import AgentFailure, AgentProcesses

READY_TIMEOUT_S = 60.0
STATUS_EVERY_S = 0.25
LOG_EVERY_S = 2.0  # s, between plain status lines when stderr is not a terminal
REPORT_TIMEOUT_S = 10.0  # for the agents' reports after the last batch


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM reached the launcher."""


class StatusLine:
    """The live status line on stderr, redrawn at most every STATUS_EVERY_S on a terminal;
    elsewhere (a log file, CI) one plain line every LOG_EVERY_S."""

    def __init__(self, recorder, end_s: float, enabled: bool, stream=sys.stderr):
        self.recorder, self.end_s, self.enabled, self.stream = recorder, end_s, enabled, stream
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
        v56, v57 = s.get("violations_56", 0), s.get("violations_57", 0)
        monitor = f"checks {s.get('checks', 0)}, violations (56) {v56} (57) {v57}"
        if s.get("last_violation_s") is not None:
            monitor += f", VIOLATION at {s['last_violation_s']:.2f} s"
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


def run(config: ScenarioConfig, out_dir: Path, status: bool = True,
        probe: bool = False) -> dict[str, Any]:
    """Run the scenario; write run.mcap and summary.json into out_dir; return the summary.
    `probe` (Zenoh, lockstep): the agents send a raw Zenoh probe before each batch, and the
    summary gives their one-way latency beside the bus hops' (benchmarks/graph_speed.py)."""
    from cpsnav.record import Recorder
    from cpsnav.record.remote import RecorderProcess

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    run_id = os.urandom(6).hex()
    meta = {"transport": config.run.transport, "mode": config.run.mode, "run_id": run_id}
    config_path = out_dir / "config.json"
    if config.run.transport == "inproc":
        recorder = Recorder(out_dir, config, meta)
    else:
        write_bytes_atomic(config_path, config.model_dump_json(by_alias=True, indent=2).encode())
        recorder = RecorderProcess(out_dir, config_path, meta)
    line = StatusLine(recorder, config.run.duration_s, status)
    timing: dict[str, Any] = {"mode": config.run.mode, "transport": config.run.transport,
                              "run_id": run_id}
    outcome = ("aborted", "did not start")
    previous = _install_signal_handlers()
    try:
        if config.run.transport == "inproc":
            outcome = _run_inproc(config, recorder, line, timing)
        else:
            outcome = _run_zenoh(config, config_path, f"cpsnav/{run_id}", recorder, line,
                                 timing, probe)
    finally:
        _hold_signals()  # finish writing whatever happens now
        try:
            line.close()
            timing.setdefault("sim_time_s", recorder.status().get("sim_time_s", 0.0))
            timing.setdefault("wall_time_s", time.monotonic() - line.start)
            summary = recorder.finish(outcome[0], outcome[1], timing)
        finally:
            _restore_signal_handlers(previous)
    return summary


def _raise_interrupted(signum, _frame) -> None:
    raise Interrupted(f"interrupted ({signal.Signals(signum).name})")


def _install_signal_handlers() -> dict | None:
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    return {sig: signal.signal(sig, _raise_interrupted) for sig in (signal.SIGINT, signal.SIGTERM)}


def _hold_signals() -> None:
    """Ignore SIGINT and SIGTERM from now on (shutdown and the final write must complete)."""
    import threading

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def _restore_signal_handlers(previous: dict | None) -> None:
    if previous is None:
        return
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def _run_inproc(config, recorder, line: StatusLine, timing: dict) -> tuple[str, str | None]:
    from cpsnav.runtime.inproc import run_inproc

    realtime = config.run.mode == "realtime"
    try:
        result = run_inproc(config, recorder, on_progress=lambda _t: line.update(),
                            realtime=realtime)
    except Interrupted as e:
        return "aborted", str(e)
    finally:
        line.stop()
    timing["sim_time_s"] = result.sim_time_s
    timing["wall_time_s"] = result.wall_time_s
    if result.traceback:
        sys.stderr.write(result.traceback)
    return result.status, result.error


def _agent_args(ep: str, prefix: str, config_path: Path, mode: str, probe: bool):
    def args(kind: str) -> list[str]:
        return ["--connect", ep, "--prefix", prefix, "--config", str(config_path),
                "--mode", mode, *(["--probe"] if probe else [])]

    return args


def _run_zenoh(config: ScenarioConfig, config_path: Path, prefix: str, recorder,
               line: StatusLine, timing: dict, probe: bool) -> tuple[str, str | None]:
    from cpsnav.record.remote import RecorderFailure
    from cpsnav.runtime.hub import Inbox, InboxPublishers

    out_dir = config_path.parent
    ep = endpoint(free_port())
    timing["endpoint"] = ep
    session = _open_hub_session(ep)
    opened: list = []  # what to close, last first
    agents = pubs = None
    try:
        # subscribed before the token says the hub is there
        inbox = Inbox(session, prefix, "*/report" if config.run.mode == "lockstep" else "**")
        opened.append(inbox)
        pubs = InboxPublishers(session, prefix)
        opened.append(session.liveliness().declare_token(wire.alive_key(prefix, "hub")))
        watch = TokenWatch(session, wire.alive_key(prefix, "*"))
        opened.append(watch)
        agents = AgentProcesses(tuple(NODE_PORTS), watch, prefix, out_dir / "logs")
        if config.run.mode == "lockstep":
            recorder.attach_bus(ep, prefix)
        agents.start(_agent_args(ep, prefix, config_path, config.run.mode, probe))
        timing["startup_s"] = agents.wait_ready(READY_TIMEOUT_S)
        line.restart()
        if config.run.mode == "lockstep":
            _lockstep(config, recorder, inbox, pubs, agents, line, timing)
        else:
            from cpsnav.runtime.realtime import run_realtime

            run_realtime(config, session, prefix, recorder, inbox, pubs, agents, line, timing)
        return "completed", None
    except (AgentFailure, RecorderFailure, Interrupted) as e:
        return "aborted", str(e)
    except Exception as e:  # noqa: BLE001 - a bus error ends the run, reported
        return "aborted", f"{type(e).__name__}: {e}"
    finally:
        _hold_signals()
        line.stop()
        timing.setdefault("wall_time_s", time.monotonic() - line.start)
        if agents is not None:
            timing["agent_exit_status"] = agents.shutdown(
                None if pubs is None else pubs.stop_all
            )
        for entity in reversed(opened):
            try:
                (entity.close if hasattr(entity, "close") else entity.undeclare)()
            except Exception:  # noqa: BLE001 - closing the session cleans up
                pass
        close_quietly(session)


def _open_hub_session(ep: str):
    import zenoh

    return zenoh.open(loopback_config(listen=[ep]))


def _lockstep(config, recorder, inbox, pubs, agents, line: StatusLine, timing: dict) -> None:
    from cpsnav.runtime.hub import LockstepWatch
    from cpsnav.runtime.stats import summarize_ns

    watch = LockstepWatch(config, recorder, inbox, pubs)

    def check() -> None:
        agents.check()
        recorder.check()
        line.update()

    start = time.monotonic()
    try:
        watch.run(check)
        recorder.flush()  # the run is over once all of it is on disk
    finally:
        line.stop()
        _hold_signals()
        timing["wall_time_s"] = time.monotonic() - start
        timing["sim_time_s"] = watch.sim_time_ns / NS_PER_S
        watch.collect_reports(REPORT_TIMEOUT_S)
    reports = watch.reports
    for name, field in (("bus_hop", "hop_ns"), ("raw_hop", "probe_ns")):
        hops = {f"{src}->{node}": h for node, r in reports.items()
                for src, h in r[field].items()}
        if hops or name == "bus_hop":  # raw hops only when probing
            timing[f"{name}_ms"] = summarize_ns([h for h in hops.values() for h in h])
            timing[f"{name}_ms_by_link"] = {link: summarize_ns(h)
                                            for link, h in sorted(hops.items())}
    if "raw_hop_ms" in timing:
        timing["raw_hop_malformed_dropped"] = sum(r["probes_malformed"] for r in reports.values())
    timing["agent_busy_s"] = {n: r["busy_ns"] / 1e9 for n, r in sorted(reports.items())}
    missing = sorted(set(NODE_PORTS) - set(reports))
    if missing:
        timing["reports_missing"] = missing
