"""What a receiver accepts from the bus: every received message is checked, a bad one dropped.

Anyone on the run's bus can publish under its prefix, so nothing received is trusted: an
envelope must unpack (`attachment`: none at all; `envelope`: not one), be of a kind expected
on its key (`type`); a message must fit its port's `max_bytes` (`size`), decode (`message`),
be of the port's type (`type`), have a non-empty image (`shape`), finite values (`non_finite`)
and a t within the run and not after its envelope's step time (`time`); a batch's progress
must lie within the sender's steps and never go back (`progress`), its emits before that
progress (`time`), its fates refer to edges of the sender (`sender`) and the bytes of each
message delivered to the receiver have the CRC-32 the sender stamped (`checksum`; a message
that a corrupt fault flipped is rejected by that check and counted apart, per edge). A failed
check is a Rejected error; `Drops` counts it per port and reason and logs at most one line per
reason per second, and the receiver goes on.
"""

import functools
import logging
import math
import operator
import time
from collections.abc import Callable
from dataclasses import fields
from typing import Any

from cpsnav.errors import MessageError, Rejected
from cpsnav.faults import crc, flip_bits
from cpsnav.messages import DepthFrame, Message, Truth, decode, encode, max_bytes
from cpsnav.node import NS_PER_S, NodeSpec, node_drops
from cpsnav.runtime import wire

log = logging.getLogger("cpsnav.inbound")
_LOG_EVERY_S = 1.0
CLOCK_SLACK_NS = 1_000_000  # realtime: an emit's step time may lead the receiver's clock
_MAY_BE_INFINITE = {Truth: ("clearance",)}  # no obstacle in sight: infinitely far


class Drops:
    """Dropped messages of receiver `name`, per port and reason."""

    def __init__(self, name: str):
        self.name = name
        self.counts: dict[str, dict[str, int]] = {}
        self._logged: dict[str, float] = {}

    def count(self, port: str, error: Rejected) -> None:
        by_reason = self.counts.setdefault(port, {})
        by_reason[error.reason] = by_reason.get(error.reason, 0) + 1
        now = time.monotonic()
        if now - self._logged.get(error.reason, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            self._logged[error.reason] = now
            log.warning("%s: dropped a message on %s (%s)", self.name, port, error)


def envelope(att: bytes, kinds: tuple[type, ...]) -> wire.Header:
    """The envelope header in `att` if it is one of `kinds`; Rejected otherwise."""
    if not att:
        raise Rejected("attachment", "a sample without an envelope header")
    try:
        head = wire.unpack(att)
    except MessageError as e:
        raise Rejected("envelope", str(e)) from e
    if not isinstance(head, kinds):
        raise Rejected("type", f"{type(head).__name__} where it is not expected")
    return head


def stop_time(head: wire.StopHeader, end_ns: int) -> int | None:
    """The stop time of a stop control (None: leave now); Rejected unless it is -1 (now)
    or a time within the run [0, end_ns]."""
    if head.t_ns == -1:
        return None
    if not 0 <= head.t_ns <= end_ns:
        raise Rejected("time", f"stop time {head.t_ns} ns outside the run [0, {end_ns}]")
    return head.t_ns


class MessageCheck:
    """Checks the messages arriving on the input ports of `spec` in a run ending at end_ns;
    `pixels`: the scenario's depth image size (a DepthFrame's bound)."""

    def __init__(self, spec: NodeSpec, end_ns: int, pixels: int):
        self.types = spec.inputs
        self.limits = {port: max_bytes(cls, pixels) for port, cls in spec.inputs.items()}
        self.end_ns = end_ns

    def __call__(self, port: str, data: bytes, t_ns: int) -> Message:
        """The message `data` on `port`, emitted at the step t_ns; Rejected if bad."""
        if port not in self.types:
            raise Rejected("type", f"no input port {port!r}")
        if not 0 <= t_ns <= self.end_ns:
            raise Rejected("time", f"step time {t_ns} ns outside the run [0, {self.end_ns}]")
        if len(data) > self.limits[port]:
            raise Rejected("size", f"{len(data)} bytes, at most {self.limits[port]}")
        try:
            msg = decode(data)
        except MessageError as e:
            raise Rejected("message", str(e)) from e
        if type(msg) is not self.types[port]:
            raise Rejected("type", f"{type(msg).__name__}, expected "
                                   f"{self.types[port].__name__}")
        _check_values(msg)
        if not 0 <= msg.t * NS_PER_S <= t_ns + 1_000:  # 1 us: the float's rounding
            raise Rejected("time", f"t = {msg.t} s outside [0, its step {t_ns} ns]")
        return msg


def check_crc(data: bytes, expected: int) -> None:
    """Rejected (`checksum`) unless `data` has the CRC-32 its sender stamped."""
    if crc(data) != expected:
        raise Rejected("checksum", f"CRC-32 {crc(data):08x}, the sender stamped {expected:08x}")


def reject_corrupted(data: bytes, expected: int, bits: int, seed: int, edge: str,
                     seq: int) -> None:
    """What a receiver does with a message its link corrupted (a corrupt fault,
    cpsnav.faults): it checks the flipped bytes, and the check rejects them. RuntimeError if
    it does not: CRC-32 detects every burst of up to 32 bits, so that would be a bug."""
    try:
        check_crc(flip_bits(data, bits, seed, edge, seq), expected)
    except Rejected:
        return
    raise RuntimeError(f"{edge} seq {seq}: a corrupted message passed the CRC-32 check")


def corrupted_delivery(msg: Message, bits: int, seed: int, edge: str, seq: int) -> None:
    """The in-process bus's corrupted delivery: `msg` encoded and stamped as a sender does,
    then rejected as a receiver does (`reject_corrupted`)."""
    data = encode(msg)
    reject_corrupted(data, crc(data), bits, seed, edge, seq)


@functools.cache
def _float_fields(cls: type) -> tuple[tuple[str, ...], Callable[[Message], tuple]]:
    """The names of the float fields of message type `cls`, and a getter of their values."""
    names = tuple(f.name for f in fields(cls) if f.type in (float, "float"))
    get = operator.attrgetter(*names) if names else (lambda _msg: ())
    return names, (get if len(names) != 1 else lambda msg: (get(msg),))


def _check_values(msg: Message) -> None:
    """Rejected unless every field is finite (the exceptions: _MAY_BE_INFINITE) and an image
    has pixels. (A decoded message's float fields hold floats: struct gives them.)"""
    if isinstance(msg, DepthFrame):
        if msg.depth_mm.size == 0:
            raise Rejected("shape", f"an empty image {msg.depth_mm.shape}")
        return
    names, values = _float_fields(type(msg))
    values = values(msg)
    if all(map(math.isfinite, values)):  # the usual case, in one pass
        return
    unbounded = _MAY_BE_INFINITE.get(type(msg), ())
    for name, value in zip(names, values, strict=True):
        if not (math.isfinite(value) or (name in unbounded and not math.isnan(value))):
            raise Rejected("non_finite", f"{type(msg).__name__}.{name} = {value}")


def malformed_dropped(reports: dict[str, dict]) -> dict[str, dict[str, dict[str, int]]]:
    """The messages each receiver dropped, {receiver: {key: {reason: n}}}, from its report;
    receivers that dropped none left out."""
    return {n: r["malformed_dropped"] for n, r in sorted(reports.items())
            if r.get("malformed_dropped")}


def reported_node_drops(reports: dict[str, dict]) -> dict[str, dict[str, int]]:
    """The summary's `node_drops` from the agents' reports (a report without them: none)."""
    counts = {n: r.get("node_drops") for n, r in reports.items()}
    return node_drops({n: c for n, c in counts.items() if isinstance(c, dict)})


def report_figures(reports: dict[str, dict], receivers: dict[str, dict] | None = None
                   ) -> dict[str, Any]:
    """What a Zenoh run's summary takes from its agents' reports: each node's step time and
    process usage, the messages each receiver dropped (`receivers`: more of them, e.g. the
    hub's, as {name: {"malformed_dropped": counts}}) and the nodes' own drops."""
    return {"step_time_s": {n: r.get("step_s") for n, r in sorted(reports.items())},
            "process_usage": {n: r.get("usage") for n, r in sorted(reports.items())},
            "malformed_dropped": malformed_dropped({**reports, **(receivers or {})}),
            "node_drops": reported_node_drops(reports)}
