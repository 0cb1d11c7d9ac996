"""Wire types of the process graph and their binary codec.

Every message is a frozen dataclass with sim time `t` (seconds) first. The codec is a type
tag byte, the fixed fields packed little-endian (struct), then at most one array (uint16
depth in millimetres, the Kinect's native format). Encoding is deterministic: the same
message gives the same bytes in every process, which the content hash relies on.
`decode` raises MessageError on anything malformed; receivers drop and count such input.
"""

import operator
import struct
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from cpsnav.errors import MessageError


@dataclass(frozen=True)
class Pose:
    """Robot pose, plant -> sensor (the physical link on the robot)."""

    TAG: ClassVar[int] = 1
    t: float
    x: float
    y: float
    theta: float


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One depth image, sensor -> guidance: uint16 millimetres, 0 = invalid."""

    TAG: ClassVar[int] = 2
    t: float
    depth_mm: np.ndarray

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, DepthFrame)
            and self.t == other.t
            and np.array_equal(self.depth_mm, other.depth_mm)
        )


@dataclass(frozen=True)
class Desired:
    """Guidance output (v_d, w_d) and what gave it, guidance -> controller."""

    TAG: ClassVar[int] = 3
    t: float
    v_d: float
    w_d: float
    x_c: float
    facing: bool


@dataclass(frozen=True)
class Command:
    """Velocity command (35), controller -> plant (actuator)."""

    TAG: ClassVar[int] = 4
    t: float
    v: float
    w: float


@dataclass(frozen=True)
class Odometry:
    """Robot pose and applied speeds, plant -> controller."""

    TAG: ClassVar[int] = 5
    t: float
    x: float
    y: float
    theta: float
    v: float
    w: float


@dataclass(frozen=True)
class Truth:
    """Ground truth for the monitor at every plant step: pose, the speeds applied over the
    step that ended at t, the actuator's command from t on, when it arrived (t_cmd; < 0: no
    command yet) and its own stamp (t_cmd_sent: the Command's t), contact state."""

    TAG: ClassVar[int] = 6
    t: float
    x: float
    y: float
    theta: float
    v: float
    w: float
    t_cmd: float
    t_cmd_sent: float
    v_cmd: float
    w_cmd: float
    collided: bool
    clearance: float


@dataclass(frozen=True)
class Reference:
    """What the controller used and sent at its step t, controller -> monitor: the reference
    (24), the desired speeds, the errors (25) it computed (from its odometry) and the
    command (v, w) it sent, stamped t."""

    TAG: ClassVar[int] = 7
    t: float
    x_d: float
    y_d: float
    theta_d: float
    v_d: float
    w_d: float
    x_e: float
    y_e: float
    theta_e: float
    v: float
    w: float


@dataclass(frozen=True)
class Collision:
    """A contact of the footprint with an obstacle, plant -> recorder."""

    TAG: ClassVar[int] = 8
    t: float
    x: float
    y: float
    obstacle: int


@dataclass(frozen=True)
class MonitorSample:
    """The monitor at one plant step t (cpsnav.nodes.monitor): the surfaces (28), z1 (37)
    and its rate against (42)'s -w_d z1, Theorem 1's min eig Q and Theorem 2's assumption;
    when the step lies in a hold (`judged`), dt_s since the held command's instant, both
    sides of (56)-(57) (`paper`), of (54)-(55) (`reaching`) and the `signed` check (ours;
    nan inside the boundary layer), each check's margin and verdict. Values that do not
    apply are nan (null in run.mcap)."""

    TAG: ClassVar[int] = 9
    t: float
    s1: float
    s2: float
    z1: float
    z1_rate: float
    z1_rate_42: float
    min_eig_q: float
    theorem2: bool
    judged: bool
    loss: bool
    void: bool
    hold_start_s: float
    dt_s: float
    e1: float
    rhs56: float
    lhs57: float
    rhs57: float
    ds1: float
    rhs54: float
    ds2: float
    rhs55: float
    signed1: float
    signed2: float
    margin_paper: float
    margin_reaching: float
    margin_signed: float
    fail_paper: bool
    fail_reaching: bool
    fail_signed: bool


@dataclass(frozen=True)
class LossHold:
    """One loss hold, judged (cpsnav.nodes.monitor): the held command (its instant t_cmd_s,
    its arrival start_s, held until start_s + length_s), the applied speeds' range, the
    watchdog, per check the dt of its first failure, its smallest margin and where,
    peak |s1|, |s2|, z1 at the start and the end, the recovery time. t is when it was
    complete: recovered, or the run's end. nan: none (null in run.mcap and summary.json)."""

    TAG: ClassVar[int] = 10
    t: float
    t_cmd_s: float
    start_s: float
    length_s: float
    v_held: float
    w_held: float
    v_min: float
    v_max: float
    w_min: float
    w_max: float
    watchdog_fired: bool
    watchdog_s: float
    samples: int
    void_samples: int
    paper_first_fail_s: float
    paper_min_margin: float
    paper_min_margin_at_s: float
    reaching_first_fail_s: float
    reaching_min_margin: float
    reaching_min_margin_at_s: float
    signed_first_fail_s: float
    signed_min_margin: float
    signed_min_margin_at_s: float
    peak_abs_s1: float
    peak_abs_s2: float
    z1_start: float
    z1_end: float
    recovery_s: float


Message = Pose | DepthFrame | Desired | Command | Odometry | Truth | Reference | Collision | (
    MonitorSample | LossHold
)
TYPES: dict[int, type] = {
    cls.TAG: cls
    for cls in (Pose, DepthFrame, Desired, Command, Odometry, Truth, Reference, Collision,
                MonitorSample, LossHold)
}


def _struct_for(cls: type) -> struct.Struct:
    codes = {"float": "d", "bool": "?", "int": "q"}
    fmt = "".join(codes[f.type if isinstance(f.type, str) else f.type.__name__]
                  for f in fields(cls) if f.name != "depth_mm")
    return struct.Struct("<B" + fmt)


_STRUCTS = {tag: _struct_for(cls) for tag, cls in TYPES.items()}
_SHAPE = struct.Struct("<HH")


def _packer(cls: type):
    """The encoder of a message type without an array: tag and fields, one struct."""
    pack, tag = _STRUCTS[cls.TAG].pack, cls.TAG
    values = operator.attrgetter(*(f.name for f in fields(cls)))  # each has 2+ fields
    return lambda msg: (pack(tag, *values(msg)),)


_PACKERS = {cls: _packer(cls) for cls in TYPES.values() if cls is not DepthFrame}


def max_bytes(cls: type, pixels: int) -> int:
    """The largest encoding of a `cls` message; a DepthFrame's of `pixels` pixels."""
    size = _STRUCTS[cls.TAG].size
    return size + _SHAPE.size + 2 * pixels if cls is DepthFrame else size


def encoded_parts(msg: Message) -> tuple[bytes] | tuple[bytes, np.ndarray]:
    """`encode(msg)` as consecutive buffers, without copying a DepthFrame's array: the
    header, then the array (little-endian uint16, C order) that the caller must not modify."""
    pack = _PACKERS.get(type(msg))
    if pack is not None:
        return pack(msg)
    depth = np.ascontiguousarray(msg.depth_mm, dtype="<u2")  # a DepthFrame
    if depth.ndim != 2:
        raise ValueError(f"depth_mm must be 2-D, got shape {depth.shape}")
    return _STRUCTS[msg.TAG].pack(msg.TAG, msg.t) + _SHAPE.pack(*depth.shape), depth


def encode(msg: Message) -> bytes:
    """Bytes of `msg`: tag, fixed fields, then the depth array for a DepthFrame."""
    parts = encoded_parts(msg)
    return parts[0] if len(parts) == 1 else b"".join(parts)


def decode(data: bytes | bytearray | memoryview) -> Message:
    """The message in `data`; MessageError if it is not one. A DepthFrame's array is a
    read-only view of `data` when that is bytes or a slice of bytes (nothing can change
    them), else of a copy."""
    if not isinstance(data.obj if isinstance(data, memoryview) else data, bytes):
        data = bytes(data)
    if not data:
        raise MessageError("empty payload")
    cls = TYPES.get(data[0])
    if cls is None:
        raise MessageError(f"unknown message tag {data[0]}")
    packer = _STRUCTS[cls.TAG]
    if cls is DepthFrame:
        head = packer.size + _SHAPE.size
        if len(data) < head:
            raise MessageError(f"DepthFrame: {len(data)} bytes, header needs {head}")
        _, t = packer.unpack_from(data)
        h, w = _SHAPE.unpack_from(data, packer.size)
        if len(data) != head + 2 * h * w:
            raise MessageError(f"DepthFrame: {len(data)} bytes for a {h} x {w} image")
        depth = np.frombuffer(data, dtype="<u2", offset=head).reshape(h, w)
        return DepthFrame(t, depth)
    if len(data) != packer.size:
        raise MessageError(f"{cls.__name__}: {len(data)} bytes, expected {packer.size}")
    return cls(*packer.unpack(data)[1:])
