"""summary.json of a run, built from the recorded stream.

Inputs: every emitted message (by type: Truth, Reference, Collision, MonitorSample, LossHold)
and every
edge decision (FateRecord). Output: the summary dict with the fields of issue 4. Everything is
kept until `build()` and sorted by simulated time (links by seq) there, because the order in
which a bus reports messages differs between buses; so the summary depends on the content
only, never on arrival order.

Definitions:
- collided: a Collision event or a Truth with `collided`; collisions: the Collision events.
- min_clearance_m: the smallest Truth.clearance (null when infinite: no obstacles).
- distance_travelled_m: the sum of the distances between consecutive Truth poses.
- tracking: RMS of the errors (25) of the Truth pose against the controller's Reference at
  each Reference time (both are emitted at the controller's step time; if the plant has no
  step then, the latest Truth before it).
- versions: Python and the distributions the content hash depends on (cpsnav.versions).
- monitor: the loss holds' verdicts, the theorems and the normal-gap diagnostics, from the
  monitor's LossHold records and MonitorSamples (cpsnav.record.monitor_summary).
- faults (only when the scenario has any, cpsnav.faults): each fault with its window; the
  fate records each edge fault marked, per edge and state; the corrupted messages the
  receivers rejected, per edge; the steps each crashed or stalled node missed.
"""

import bisect
import itertools
import math
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

from channel.records import RATE_STATE, FateRecord, LinkCounters
from cpsnav.config import ScenarioConfig
from cpsnav.control.tracking import tracking_error
from cpsnav.faults import CORRUPT, DUPLICATE, PARTITION, REORDER, target
from cpsnav.loss_holds import CHECKS
from cpsnav.messages import Collision, LossHold, Message, MonitorSample, Reference, Truth
from cpsnav.record.monitor_summary import monitor_summary
from cpsnav.versions import versions

LINK_FIELDS = ("sent", "delivered", "dropped", "late", "loss_rate", "max_burst")
TIMING_KEYS = ("mode", "transport", "sim_time_s", "wall_time_s")
FAULT_KEYS = ("fault_rejected", "fault_missed_steps")  # timing keys that go into `faults`
FAULT_STATES = (PARTITION, DUPLICATE, REORDER, CORRUPT)
SUMMARY_KEYS = ("seed", "mode", "transport", "sim_time_s", "wall_time_s", "real_time_factor",
                "status", "error", "collided", "collisions", "min_clearance_m",
                "distance_travelled_m", "links", "monitor", "tracking", "versions",
                "content_hash")


def tracking_errors(truth: list[tuple[float, float, float, float]],
                    reference: list[tuple[float, float, float, float]]
                    ) -> list[tuple[float, float, float, float]]:
    """(t, x_e, y_e, theta_e) of (25) at every reference time with a truth at or before it.

    `truth`: (t, x, y, theta) sorted by t; `reference`: (t, x_d, y_d, theta_d) sorted by t."""
    times = [row[0] for row in truth]
    out = []
    for t, xd, yd, thd in reference:
        i = bisect.bisect_right(times, t) - 1
        if i >= 0:
            _, x, y, th = truth[i]
            out.append((t, *tracking_error((x, y, th), (xd, yd, thd))))  # (25)
    return out


def _rms(values: list[float]) -> float | None:
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else None


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass
class SummaryBuilder:
    """Collects the stream; `status()` for the live line, `build()` for summary.json."""

    truth: list[Truth] = field(default_factory=list)
    reference: list[Reference] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)
    samples: list[MonitorSample] = field(default_factory=list)
    holds: list[LossHold] = field(default_factory=list)
    fates: list[FateRecord] = field(default_factory=list)
    t_max_ns: int = 0
    losses: int = 0
    loss_holds: set[float] = field(default_factory=set)  # start_s of the loss holds so far
    failed: dict[str, set[float]] = field(default_factory=lambda: {c: set() for c in CHECKS})
    first_fail_s: float | None = None

    def __post_init__(self) -> None:
        self._kept = {Truth: self.truth, Reference: self.reference, Collision: self.collisions,
                      MonitorSample: self.samples, LossHold: self.holds}  # by message type

    def add_time(self, t_ns: int) -> None:
        """An emit at t_ns of a message the summary does not read (a depth frame)."""
        self.t_max_ns = max(self.t_max_ns, t_ns)

    def add_emit(self, t_ns: int, msg: Message) -> None:
        if t_ns > self.t_max_ns:
            self.t_max_ns = t_ns
        kept = self._kept.get(type(msg))
        if kept is not None:
            kept.append(msg)
            if type(msg) is MonitorSample and msg.loss:
                self._tally_live(msg)

    def _tally_live(self, msg: MonitorSample) -> None:
        self.loss_holds.add(msg.hold_start_s)
        for check in CHECKS:
            if getattr(msg, f"fail_{check}"):
                self.failed[check].add(msg.hold_start_s)
                if self.first_fail_s is None:
                    self.first_fail_s = msg.t

    def add_fate(self, record: FateRecord) -> None:
        self.fates.append(record)
        self.losses += not record.delivered and record.state != RATE_STATE

    def status(self) -> dict[str, Any]:
        """What the live status line shows: sim time, losses, the loss holds so far and how
        many of them failed each check, the first failure's time, collided."""
        return {
            "sim_time_s": self.t_max_ns / 1e9,
            "losses": self.losses,
            "loss_holds": len(self.loss_holds),
            "failed": {c: len(starts) for c, starts in self.failed.items()},
            "first_fail_s": self.first_fail_s,
            "collided": bool(self.collisions),
        }

    def links(self) -> dict[str, dict[str, Any]]:
        by_link: dict[str, list[FateRecord]] = {}
        for r in self.fates:
            by_link.setdefault(r.link, []).append(r)
        counters: dict[str, LinkCounters] = {}
        for link, records in by_link.items():
            c = counters[link] = LinkCounters()
            for r in sorted(records, key=attrgetter("seq")):  # a link's fates in seq order
                c.add(r)
        return {name: {k: c.to_dict()[k] for k in LINK_FIELDS}
                for name, c in sorted(counters.items())}

    def build(self, config: ScenarioConfig, status: str, error: str | None,
              timing: dict[str, Any], content_hash: str) -> dict[str, Any]:
        check_timing(timing)
        truth = sorted(self.truth, key=lambda m: m.t)
        reference = sorted(self.reference, key=lambda m: m.t)
        collisions = sorted(self.collisions, key=lambda m: (m.t, m.obstacle))
        sim_s, wall_s = float(timing["sim_time_s"]), float(timing["wall_time_s"])
        clearance = min((m.clearance for m in truth), default=math.inf)
        distance = sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in itertools.pairwise(truth))
        errors = tracking_errors([(m.t, m.x, m.y, m.theta) for m in truth],
                                 [(m.t, m.x_d, m.y_d, m.theta_d) for m in reference])
        summary = {
            "seed": config.run.seed,
            "mode": timing["mode"],
            "transport": timing["transport"],
            "sim_time_s": sim_s,
            "wall_time_s": wall_s,
            "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
            "status": status,
            "error": error,
            "collided": bool(collisions) or any(m.collided for m in truth),
            "collisions": [{"time_s": c.t, "x": c.x, "y": c.y, "obstacle": c.obstacle}
                           for c in collisions],
            "min_clearance_m": _finite_or_none(clearance),
            "distance_travelled_m": distance,
            "links": self.links(),
            "monitor": monitor_summary(config.monitor, self.holds, self.samples),
            "tracking": {f"rms_{k}": _rms([e[i] for e in errors])
                         for i, k in enumerate(("xe", "ye", "te"), start=1)},
            "versions": versions(),
            "content_hash": content_hash,
        }
        assert tuple(summary) == SUMMARY_KEYS
        if config.faults:
            summary["faults"] = self.faults(config, timing)
        summary.update({k: v for k, v in timing.items()
                        if k not in TIMING_KEYS and k not in FAULT_KEYS})
        return json_safe(summary)

    def faults(self, config: ScenarioConfig, timing: dict[str, Any]) -> dict[str, Any]:
        """The summary's `faults` (see the module's docstring)."""
        marked: dict[str, dict[str, int]] = {}
        for r in self.fates:
            if r.state in FAULT_STATES:
                by_state = marked.setdefault(r.link, {})
                by_state[r.state] = by_state.get(r.state, 0) + 1
        return {
            "list": [{"kind": f.kind, "target": target(f),
                      "at_s": f.at_s, "until_s": f.until_s} for f in config.faults],
            "messages": {link: dict(sorted(c.items())) for link, c in sorted(marked.items())},
            "rejected": dict(sorted(timing.get("fault_rejected", {}).items())),
            "missed_steps": dict(sorted(timing.get("fault_missed_steps", {}).items())),
        }


def check_timing(timing: dict[str, Any]) -> None:
    """ValueError unless `timing` has TIMING_KEYS and no other key that is a summary field."""
    missing = [k for k in TIMING_KEYS if k not in timing]
    if missing:
        raise ValueError(f"timing lacks {missing}; it needs {list(TIMING_KEYS)}")
    clash = sorted((set(timing) - set(TIMING_KEYS)) & set(SUMMARY_KEYS))
    if clash:
        raise ValueError(f"timing keys {clash} would overwrite summary fields")


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float (and numpy scalar) made JSON-ready: null, float."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, bool | int | str) or value is None:
        return value
    if hasattr(value, "item"):  # numpy scalar
        return json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    raise TypeError(f"summary value {value!r} of type {type(value).__name__} is not JSON")
