"""A typed view of summary.json: what a person asks first about a run, as attributes.

`Summary.from_dict(d, out_dir)`; every field of the file stays reachable as `summary["key"]` (and in
`data`), including the measurements the typed fields leave out.
`monitor` and `tracking` stay mappings (their fields: cpsnav.record.monitor_summary and
cpsnav.record.summary).
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class LinkStats:
    """One edge's counters: messages sent, delivered, dropped, late; the channel's realized
    loss rate and longest burst."""

    sent: int
    delivered: int
    dropped: int
    late: int
    loss_rate: float | None
    max_burst: int


@dataclass(frozen=True)
class Summary:
    status: str
    error: str | None
    seed: int
    mode: str
    transport: str
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float | None
    collided: bool
    min_clearance_m: float | None
    distance_travelled_m: float
    links: dict[str, LinkStats]
    monitor: dict[str, Any]
    tracking: dict[str, float | None]
    content_hash: str
    data: dict[str, Any]
    out_dir: Path | None = None  # the run's folder, when known

    @property
    def completed(self) -> bool:
        return self.status == "completed"

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    @classmethod
    def from_dict(cls, data: dict[str, Any], out_dir: Path | None = None) -> "Summary":
        links = {name: LinkStats(**{f: link[f] for f in LinkStats.__dataclass_fields__})
                 for name, link in data["links"].items()}
        skip = ("links", "data", "out_dir")
        fields = {f: data[f] for f in cls.__dataclass_fields__ if f not in skip}
        return cls(**fields, links=links, data=data, out_dir=out_dir)
