"""A run over Zenoh, from the launcher's side: its session, the agents, and following the run.

`run_zenoh(graph, mode, prefix, sink, agent_commands, log_dir, line, timing)` makes the run's
credentials (the agents get the path of their 0600 file in their environment, AUTH_ENV; the
recorder over its private pipe), opens a peer session listening on 127.0.0.1 at a free port
(multicast scouting off, only peers with those credentials admitted), declares the hub's
report inbox, its start and stop publishers and its liveliness token `<prefix>/alive/hub`,
starts one process per node (the command `agent_commands(endpoint)` gives for it), waits
until every agent is alive, runs, and shuts the agents down (stop, SIGINT, SIGTERM,
SIGKILL). Lockstep: the agents schedule themselves (cpsnav.runtime.peer) and send their
batches straight to their downstream nodes and to the recorder process, which follows every
node's progress; the hub sends `start`, waits until the recorder says every node has run
its last step (a stall: no progress for STALL_S) and collects the agents' reports on
`<prefix>/out/*/report`. It is on no node's critical path. Realtime: cpsnav.runtime.realtime.
An agent or recorder that dies, Ctrl-C or SIGTERM end the run "aborted" with the cause. In
lockstep an interrupt stops the run in simulated time (LockstepWatch.interrupt): the
recorder picks a stop time T at or after every progress it has seen, the hub sends every
agent `stop` carrying T, each runs its steps up to T (it waits only on upstream nodes, which
reach T too) and no further, and the recording and summary's sim_time_s end at T, within
DRAIN_S; then the agents are shut down as after a complete run.
A run over several hosts (`routed`, a Routed) goes through a router instead: the hub, the
recorder and the local agents are its clients, with the credentials file the user gave (the
same on every host); the agents of the other host groups were started there with the same
run id, and the run waits for their tokens like for the local ones'.
"""

import queue
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import zenoh

from cpsnav.endpoints import endpoint
from cpsnav.errors import (
    AgentFailure,
    BusError,
    Interrupted,
    MessageError,
    RecorderFailure,
    Rejected,
)
from cpsnav.graph import Graph
from cpsnav.node import NS_PER_S
from cpsnav.runtime import inbound, signals, wire
from cpsnav.runtime.critical_path import check_timeline, critical_path
from cpsnav.runtime.inbound import Drops
from cpsnav.runtime.procs import AgentProcesses
from cpsnav.runtime.shm import SegmentLog
from cpsnav.runtime.stats import summarize_ns
from cpsnav.zenoh_session import (
    AUTH_ENV,
    Received,
    TokenWatch,
    client_config,
    close_all_quietly,
    close_quietly,
    free_port,
    loopback_config,
    run_credentials,
    subscribe_queue,
)

_POLL_S = 0.05
STALL_S = 60.0  # no batch from any agent this long: the run is stuck
READY_TIMEOUT_S = 60.0
REPORT_TIMEOUT_S = 10.0  # for the agents' reports after the last batch
DRAIN_S = 1.2  # an interrupt: how long the agents may take to reach the stop time


@dataclass(frozen=True)
class Routed:
    """A run through the router at `router`: the credentials file every session of the run
    presents (None: none), whether plain TCP off loopback is allowed, the nodes started on
    other hosts (name: host group), how long the run waits for every agent and the
    certificate folder of mutual TLS (None: none; the hub and recorder are `launcher`)."""

    router: str
    auth: Path | None
    insecure: bool
    remote: dict[str, str]
    ready_timeout_s: float = READY_TIMEOUT_S
    certs: Path | None = None


class Inbox:
    """The hub's one subscriber on `key` (under `<prefix>/out/`): samples queued for the
    caller's thread."""

    def __init__(self, session: zenoh.Session, prefix: str, key: str = "**"):
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self._sub = subscribe_queue(session, f"{prefix}/out/{key}", self.queue.put)

    def get(self, timeout: float) -> Received | None:
        """(key, attachment, payload, arrival monotonic ns), or None after `timeout`."""
        try:
            return self.queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def close(self) -> None:
        close_all_quietly(self._sub.undeclare)


class InboxPublishers:
    """The hub's publishers on every node's control keys: start, stop."""

    def __init__(self, session: zenoh.Session, prefix: str, names: tuple[str, ...]):
        block = zenoh.CongestionControl.BLOCK
        self.names = names
        self.pubs = {
            (node, leaf): session.declare_publisher(
                wire.in_key(prefix, node, leaf), congestion_control=block
            )
            for node in names
            for leaf in ("start", "stop")
        }

    def put(self, node: str, leaf: str, payload: bytes, header: bytes) -> None:
        self.pubs[(node, leaf)].put(payload, attachment=header)

    def start_all(self, t0_ns: int) -> None:
        for node in self.names:
            self.put(node, "start", b"", wire.StartHeader(t0_ns).pack())

    def stop_all(self) -> None:
        for node in self.names:
            self.put(node, "stop", b"", wire.StopHeader().pack())


class LockstepWatch:
    """Follows the run until every node has run its last step; `run(check)` raises what
    `check` raises, and BusError when no node made progress for STALL_S."""

    def __init__(self, graph: Graph, recorder, reports: Inbox, pubs: InboxPublishers):
        self.end_ns = graph.end_ns
        self.names = tuple(graph.nodes)
        self.recorder = recorder
        self.inbox = reports
        self.pubs = pubs
        self.reports: dict[str, dict] = {}
        self.drops = Drops("hub")
        self.stop_ns: int | None = None  # an interrupt: the run ends at this step time

    @property
    def sim_time_ns(self) -> int:
        """Every node has run every step before this time (and the one at it, at the end
        or the stop time)."""
        end = self.end_ns if self.stop_ns is None else self.stop_ns
        return min(end, self.recorder.progress_ns)

    def interrupt(self, timeout_s: float = DRAIN_S) -> bool:
        """Stop the run in simulated time: the recorder picks the stop time T (at or after
        every node's progress it has seen), every agent runs its steps up to T and no
        further, and the recording ends at T. True once all of it is on disk, within
        `timeout_s`; False if the agents did not get there (the recording then ends where
        they were)."""
        deadline = time.monotonic() + timeout_s
        self.stop_ns = self.recorder.stop(timeout_s)
        if self.stop_ns is None:
            return False
        for node in self.names:
            self.pubs.put(node, "stop", b"", wire.StopHeader(self.stop_ns).pack())
        while not self.recorder.finished.wait(_POLL_S):
            if time.monotonic() > deadline:
                return False
        self.recorder.flush(max(0.1, deadline - time.monotonic()))
        return True

    def run(self, check: Callable[[], None]) -> None:
        self.pubs.start_all(0)
        progress, since = -1, time.monotonic()
        while not self.recorder.finished.wait(_POLL_S):
            check()
            now = time.monotonic()
            if self.recorder.progress_ns != progress:
                progress, since = self.recorder.progress_ns, now
            elif now - since > STALL_S:
                raise BusError(f"lockstep stalled at sim time {self.sim_time_ns} ns: no "
                               f"progress for {STALL_S:g} s")

    def collect_reports(self, timeout_s: float) -> None:
        """Wait for the agents' reports (they follow their last batch)."""
        deadline = time.monotonic() + timeout_s
        while len(self.reports) < len(self.names) and time.monotonic() < deadline:
            item = self.inbox.get(_POLL_S)
            if item is None:
                continue
            key, att, payload, _ = item
            node = wire.split_key(key)[0]
            try:
                inbound.envelope(att, (wire.ReportHeader,))
                self.reports[node] = _lockstep_report(node, self.names, payload)
            except Rejected as e:
                self.drops.count(key.split("/", 2)[2], e)  # below the prefix cpsnav/<run id>


_REPORT_FIELDS = ("hop_ns", "busy_ns", "step_s", "usage", "probe_ns", "probes_malformed",
                  "malformed_dropped", "node_drops")


def _lockstep_report(node: str, names: tuple[str, ...], payload: bytes) -> dict:
    """The report of agent `node`; Rejected if it is not one."""
    try:
        report = wire.decode_report(payload)
    except MessageError as e:
        raise Rejected("message", str(e)) from e
    if node not in names or not isinstance(report, dict) or report.get("node") != node or any(
            f not in report for f in _REPORT_FIELDS):
        raise Rejected("message", f"not a report of {node}")
    if "timeline" in report:
        check_timeline(report["timeline"])
    return report


def run_zenoh(graph: Graph, mode: str, prefix: str, recorder,
              agent_commands: Callable[[str], dict[str, list[str]]], log_dir: Path, line,
              timing: dict, segments: SegmentLog | None = None,
              routed: Routed | None = None, digest: str | None = None) -> tuple[str, str | None]:
    """Run `graph` over Zenoh with one agent process per node; (status, error). `recorder`
    is the recorder process's Sink; `line` the live status line (update, restart, stop);
    measurements go into `timing` (see cpsnav.launch). Every session of the run presents
    and demands the run's own new credentials (cpsnav.zenoh_session.run_credentials), or
    with `routed` (a run through a router, whose remote agents are not started here) the
    credentials it names. `segments` records the shared-memory segments the run's processes
    map, once all are alive and again before they are stopped (the caller removes them after
    the run, cpsnav.runtime.shm). `digest`: the scenario's (cpsnav.config.digest), which
    every agent's must be (None: not checked)."""
    credentials = run_credentials() if routed is None else nullcontext(routed.auth)
    with credentials as auth:
        return _run(graph, mode, prefix, recorder, agent_commands, log_dir, line, timing, auth,
                    segments or SegmentLog(), routed, digest)


def _run(graph: Graph, mode: str, prefix: str, recorder,
         agent_commands: Callable[[str], dict[str, list[str]]], log_dir: Path, line,
         timing: dict, auth: Path | None, segments: SegmentLog,
         routed: Routed | None = None, digest: str | None = None) -> tuple[str, str | None]:
    """`run_zenoh` with the credentials file `auth`."""
    ep = endpoint(free_port()) if routed is None else routed.router
    timing["endpoint"] = ep
    opened: list[Callable[[], None]] = []  # how to close what was opened, last first
    agents = pubs = session = None
    try:
        session = zenoh.open(loopback_config(listen=[ep], auth=auth) if routed is None
                             else client_config(ep, auth, routed.insecure, routed.certs))
        # subscribed before the token says the hub is there
        inbox = Inbox(session, prefix, "*/report" if mode == "lockstep" else "**")
        opened.append(inbox.close)
        pubs = InboxPublishers(session, prefix, tuple(graph.nodes))
        opened.append(session.liveliness().declare_token(wire.alive_key(prefix, "hub")).undeclare)
        watch = TokenWatch(session, wire.alive_key(prefix, "*"))
        opened.append(watch.close)
        configs = None if digest is None else TokenWatch(session, wire.config_key(prefix, "*",
                                                                                  "*"))
        if configs is not None:
            opened.append(configs.close)
        agents = AgentProcesses(agent_commands(ep), watch, prefix, log_dir,
                                {} if auth is None else {AUTH_ENV: str(auth)},
                                None if routed is None else routed.remote, configs, digest)
        if mode == "lockstep":
            recorder.attach_bus(ep, prefix, auth, routed is not None,
                                routed is not None and routed.insecure,
                                None if routed is None else routed.certs)
        agents.start()
        timing["startup_s"] = agents.wait_ready(
            READY_TIMEOUT_S if routed is None else routed.ready_timeout_s)
        segments.record(_pids(agents, recorder))
        line.restart()
        if mode == "lockstep":
            _lockstep(graph, recorder, inbox, pubs, agents, line, timing)
        else:
            from cpsnav.runtime.realtime import run_realtime

            run_realtime(graph, session, prefix, recorder, inbox, pubs, agents, line, timing)
        return "completed", None
    except (AgentFailure, RecorderFailure, Interrupted) as e:
        return "aborted", str(e)
    except Exception as e:  # noqa: BLE001 - a bus error ends the run, reported
        return "aborted", f"{type(e).__name__}: {e}"
    finally:
        signals.hold()
        line.stop()
        timing.setdefault("wall_time_s", time.monotonic() - line.start)
        if agents is not None:
            segments.record(_pids(agents, recorder))
            timing["agent_exit_status"] = agents.shutdown(
                None if pubs is None else pubs.stop_all
            )
        close_all_quietly(*reversed(opened))
        if session is not None:
            close_quietly(session)


def _pids(agents: AgentProcesses, recorder) -> list[int]:
    """The run's live child processes: its agents and (if it is one) the recorder process."""
    pids = [p.pid for p in agents.procs.values() if p.poll() is None]
    pid = getattr(recorder, "pid", None)
    return pids if pid is None else [*pids, pid]


def _lockstep(graph: Graph, recorder, inbox, pubs, agents, line, timing: dict) -> None:
    watch = LockstepWatch(graph, recorder, inbox, pubs)

    def check() -> None:
        agents.check()
        recorder.check()
        line.update()

    start = time.monotonic()
    try:
        try:
            watch.run(check)
        except Interrupted as e:
            signals.hold()  # a second signal must not break the stop
            try:
                stopped = watch.interrupt()
            except Exception:  # noqa: BLE001 - the run still ends aborted by the signal
                stopped = False
            timing["stop_time_s"] = watch.stop_ns / NS_PER_S if stopped else None
            raise e
        recorder.flush()  # the run is over once all of it is on disk
    finally:
        line.stop()
        signals.hold()
        timing["wall_time_s"] = time.monotonic() - start
        timing["sim_time_s"] = watch.sim_time_ns / NS_PER_S
    watch.collect_reports(REPORT_TIMEOUT_S)  # only after a complete run: a dead agent sends none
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
        timing["critical_path"] = critical_path({n: r["timeline"] for n, r in reports.items()
                                                 if "timeline" in r})
    timing["agent_busy_s"] = {n: r["busy_ns"] / 1e9 for n, r in sorted(reports.items())}
    timing.update(inbound.report_figures(
        reports, {"hub": {"malformed_dropped": watch.drops.counts}}))
    if graph.faults:
        timing["fault_rejected"] = {edge: n for r in reports.values()
                                    for edge, n in r.get("fault_rejected", {}).items()}
        timing["fault_missed_steps"] = {node: n for r in reports.values()
                                        for node, n in r.get("fault_missed_steps", {}).items()}
    missing = sorted(set(graph.nodes) - set(reports))
    if missing:
        timing["reports_missing"] = missing
