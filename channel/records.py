"""Fate records: what the channel decided for one message, and per-link counters.

A `FateRecord` is one decision: link, seq, t_send, fate, model state, t_deliver.
- fate "delivered": t_deliver is when the receiver gets it;
- fate "late": it arrived at t_deliver, after its deadline, and the receiver discards it;
- fate "dropped": it never arrives (t_deliver is None). state "rate" marks a message the
  link's down-sampler skipped at the sender; any other state is the loss model's.

`LinkCounters` accumulates records; a copy (state "duplicate") was not sent and is not
counted. Messages skipped by the down-sampler never entered the
channel, so they count in `sent`, `dropped` and `rate_skipped` but not in `loss_rate` or
`max_burst`, which describe the channel only.
"""

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

Fate = Literal["delivered", "dropped", "late"]
FATES: tuple[Fate, ...] = ("delivered", "dropped", "late")
RATE_STATE = "rate"
COPY_STATE = "duplicate"  # a second arrival of a message (a duplicate fault, cpsnav.faults)


class FateRecord(NamedTuple):
    """One decision of one link (a named tuple: one is made per message and link, and a
    tuple is built three times faster than a frozen dataclass)."""

    link: str
    seq: int
    t_send: float
    fate: Fate
    state: str
    t_deliver: float | None = None

    @property
    def delivered(self) -> bool:
        return self.fate == "delivered"

    def to_dict(self) -> dict[str, Any]:
        """A flat, JSON-ready mapping (field names as keys)."""
        return {
            "link": self.link,
            "seq": self.seq,
            "t_send": self.t_send,
            "fate": self.fate,
            "state": self.state,
            "t_deliver": self.t_deliver,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "FateRecord":
        fate = data["fate"]
        if fate not in FATES:
            raise ValueError(f"fate must be one of {FATES}, got {fate!r}")
        t_deliver = data.get("t_deliver")
        return cls(
            link=str(data["link"]),
            seq=int(data["seq"]),
            t_send=float(data["t_send"]),
            fate=fate,
            state=str(data["state"]),
            t_deliver=None if t_deliver is None else float(t_deliver),
        )


@dataclass(slots=True)
class LinkCounters:
    """Running totals of one link's fates."""

    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    late: int = 0
    rate_skipped: int = 0
    max_burst: int = 0
    _burst: int = 0

    def add(self, record: FateRecord) -> None:
        if record.state == COPY_STATE:
            return
        self.sent += 1
        if record.fate == "delivered":
            self.delivered += 1
            self._burst = 0
            return
        if record.fate == "late":
            self.late += 1
        else:
            self.dropped += 1
            if record.state == RATE_STATE:
                self.rate_skipped += 1
                return
        self._burst += 1
        self.max_burst = max(self.max_burst, self._burst)

    @property
    def loss_rate(self) -> float:
        """Lost (dropped by the channel or late) over messages that entered the channel."""
        entered = self.sent - self.rate_skipped
        return (self.dropped - self.rate_skipped + self.late) / entered if entered else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "sent": self.sent,
            "delivered": self.delivered,
            "dropped": self.dropped,
            "late": self.late,
            "rate_skipped": self.rate_skipped,
            "loss_rate": self.loss_rate,
            "max_burst": self.max_burst,
        }
