"""run.mcap: JSON-encoded channels with jsonschemas that Foxglove Studio opens.

Foxglove reads the `json` message encoding with `jsonschema` schemas and recognises its own
schema names: /plant/pose is a foxglove.PoseInFrame, the depth frames a foxglove.RawImage
(16UC1, little-endian millimetres, base64 as Foxglove's JSON schema says), /scene a
foxglove.SceneUpdate (cubes for boxes and walls, cylinders). Every other message is a flat
JSON object named cpsnav.<Type> with the dataclass fields; a non-finite float (an infinite
clearance) is written as null, since JSON has no infinity. JSON is encoded with orjson.
Log time and publish time are simulated time in ns. The file is written by
cpsnav.record.mcap_writer (the mcap library's layout at a fraction of its per-message cost);
`flush()` closes the chunk in progress and writes it out, so a killed writer loses only what
came after.
"""

import base64
import functools
import json
import math
from dataclasses import fields
from typing import Any, BinaryIO

import numpy as np
import orjson

from channel.records import FateRecord
from cpsnav.config import Box, Cylinder, Wall, WorldConfig
from cpsnav.messages import TYPES, Pose, Reference
from cpsnav.record.mcap_writer import ChunkedWriter
from cpsnav.versions import version

WORLD_FRAME = "world"
CAMERA_FRAME = "kinect"
FATE_SCHEMA = "cpsnav.FateRecord"
FAULT_SCHEMA = "cpsnav.FaultEvent"

# --- jsonschemas ---------------------------------------------------------------------------

_NUMBER = {"type": "number"}


def _object(title: str | None = None, **props: Any) -> dict:
    out: dict[str, Any] = {"type": "object", "properties": props}
    if title:
        out["title"] = title
    return out


_TIME = _object("time", sec={"type": "integer", "minimum": 0},
                nsec={"type": "integer", "minimum": 0, "maximum": 999_999_999})
_VECTOR3 = _object("foxglove.Vector3", x=_NUMBER, y=_NUMBER, z=_NUMBER)
_POSE = _object("foxglove.Pose", position=_VECTOR3,
                orientation=_object("foxglove.Quaternion", x=_NUMBER, y=_NUMBER, z=_NUMBER,
                                    w=_NUMBER))
_COLOR = _object("foxglove.Color", r=_NUMBER, g=_NUMBER, b=_NUMBER, a=_NUMBER)
_STRING = {"type": "string"}


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


FOXGLOVE_SCHEMAS: dict[str, dict] = {
    "foxglove.PoseInFrame": _object("foxglove.PoseInFrame", timestamp=_TIME, frame_id=_STRING,
                                    pose=_POSE),
    "foxglove.RawImage": _object(
        "foxglove.RawImage", timestamp=_TIME, frame_id=_STRING,
        width={"type": "integer", "minimum": 0}, height={"type": "integer", "minimum": 0},
        encoding=_STRING, step={"type": "integer", "minimum": 0},
        data={"type": "string", "contentEncoding": "base64"},
    ),
    "foxglove.SceneUpdate": _object(
        "foxglove.SceneUpdate",
        deletions=_array(_object("foxglove.SceneEntityDeletion", timestamp=_TIME,
                                 type={"type": "integer"}, id=_STRING)),
        entities=_array(_object(
            "foxglove.SceneEntity", timestamp=_TIME, frame_id=_STRING, id=_STRING,
            lifetime=_object("duration", sec={"type": "integer"}, nsec={"type": "integer"}),
            frame_locked={"type": "boolean"},
            metadata=_array(_object("foxglove.KeyValuePair", key=_STRING, value=_STRING)),
            cubes=_array(_object("foxglove.CubePrimitive", pose=_POSE, size=_VECTOR3,
                                 color=_COLOR)),
            cylinders=_array(_object("foxglove.CylinderPrimitive", pose=_POSE, size=_VECTOR3,
                                     bottom_scale=_NUMBER, top_scale=_NUMBER, color=_COLOR)),
        )),
    ),
}

_JSON_TYPES = {"float": _NUMBER, "bool": {"type": "boolean"}, "int": {"type": "integer"}}


def _field_type(f) -> str:
    return f.type if isinstance(f.type, str) else f.type.__name__


@functools.cache
def _scalar_fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls) if _field_type(f) in _JSON_TYPES)


def message_schema(cls: type) -> dict:
    """The jsonschema of a cpsnav message type (every field but arrays)."""
    types = {f.name: _field_type(f) for f in fields(cls)}
    props = {name: _JSON_TYPES[types[name]] for name in _scalar_fields(cls)}
    return _object(f"cpsnav.{cls.__name__}", **props)


SCHEMAS: dict[str, dict] = {
    **FOXGLOVE_SCHEMAS,
    **{f"cpsnav.{cls.__name__}": message_schema(cls) for cls in TYPES.values()},
    FATE_SCHEMA: _object(FATE_SCHEMA, link=_STRING, seq={"type": "integer"}, t_send=_NUMBER,
                         fate=_STRING, state=_STRING, t_deliver=_NUMBER),
    FAULT_SCHEMA: _object(FAULT_SCHEMA, t=_NUMBER, index={"type": "integer"}, kind=_STRING,
                          target=_STRING, phase=_STRING),
}

def schema_data(name: str) -> bytes:
    """The compact JSON of the jsonschema `name`: what run.mcap and the live view declare."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


# --- message conversions -------------------------------------------------------------------


def to_json(obj: Any) -> bytes:
    """The compact JSON bytes of `obj` (a dict, list or dataclass; numpy scalars as numbers;
    non-finite floats as null)."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


def message_data(msg: Any) -> bytes:
    """The JSON of a flat cpsnav message (every type but DepthFrame): its fields in order."""
    return to_json(msg)


def stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _yaw_pose(x: float, y: float, z: float, yaw: float) -> dict:
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}


def pose_in_frame(t_ns: int, msg: Pose) -> dict:
    return {"timestamp": stamp(t_ns), "frame_id": WORLD_FRAME,
            "pose": _yaw_pose(msg.x, msg.y, 0.0, msg.theta)}


def reference_pose(t_ns: int, msg: Reference) -> dict:
    """The reference (24) (x_d, y_d, theta_d) as a foxglove.PoseInFrame (ours: for the 3D view)."""
    return {"timestamp": stamp(t_ns), "frame_id": WORLD_FRAME,
            "pose": _yaw_pose(msg.x_d, msg.y_d, 0.0, msg.theta_d)}


def fate_data(record: FateRecord, text: str) -> bytes:
    """The JSON of a fate record: its canonical JSON `text` (re-encoded only if not finite)."""
    if math.isfinite(record.t_send) and (record.t_deliver is None
                                         or math.isfinite(record.t_deliver)):
        return text.encode()
    return to_json(record)


@functools.cache
def _nearest(n_in: int, n_out: int) -> np.ndarray:
    """The source index of each of `n_out` samples resized from `n_in` by nearest-neighbour,
    as OpenCV's INTER_NEAREST picks it: floor(i * (1 / (n_out / n_in))), at most n_in - 1."""
    return np.minimum(np.floor(np.arange(n_out) * (1.0 / (n_out / n_in))), n_in - 1).astype(
        np.intp)


def scaled_depth(depth_mm: np.ndarray, scale: float) -> np.ndarray:
    """The depth image resized by `scale` with nearest-neighbour (no invented depths), as
    cv2.resize with INTER_NEAREST gives it, without waiting on OpenCV's worker threads."""
    depth = np.ascontiguousarray(depth_mm, dtype="<u2")
    if scale == 1.0:
        return depth
    h, w = depth.shape
    rows, cols = _nearest(h, max(1, round(h * scale))), _nearest(w, max(1, round(w * scale)))
    return depth.take(rows, axis=0).take(cols, axis=1)


def raw_image(t_ns: int, depth: np.ndarray) -> bytes:
    """The JSON of a foxglove.RawImage (16UC1) of a uint16 millimetre image. Built around the
    base64 text directly: a JSON encoder would scan the whole image string for escapes."""
    depth = np.ascontiguousarray(depth, dtype="<u2")
    h, w = depth.shape
    head = {"timestamp": stamp(t_ns), "frame_id": CAMERA_FRAME, "width": w, "height": h,
            "encoding": "16UC1", "step": 2 * w}
    return b"".join((to_json(head)[:-1], b',"data":"', base64.b64encode(depth), b'"}'))


_GREY = {"r": 0.55, "g": 0.55, "b": 0.6, "a": 0.9}


def scene_update(world: WorldConfig) -> dict:
    """The obstacles as one foxglove.SceneEntity: boxes and walls as cubes, cylinders."""
    cubes, cylinders = [], []
    for ob in world.obstacles:
        if isinstance(ob, Cylinder):
            d = 2 * ob.radius
            cylinders.append({"pose": _yaw_pose(*ob.center, ob.height / 2, 0.0),
                              "size": {"x": d, "y": d, "z": ob.height},
                              "bottom_scale": 1.0, "top_scale": 1.0, "color": _GREY})
        elif isinstance(ob, Box):
            cubes.append({"pose": _yaw_pose(*ob.center, ob.height / 2, math.radians(ob.yaw_deg)),
                          "size": {"x": ob.size[0], "y": ob.size[1], "z": ob.height},
                          "color": _GREY})
        elif isinstance(ob, Wall):
            (x0, y0), (x1, y1) = ob.start, ob.end
            cubes.append({"pose": _yaw_pose((x0 + x1) / 2, (y0 + y1) / 2, ob.height / 2,
                                            math.atan2(y1 - y0, x1 - x0)),
                          "size": {"x": math.hypot(x1 - x0, y1 - y0), "y": ob.thickness,
                                   "z": ob.height},
                          "color": _GREY})
    entity = {"timestamp": stamp(0), "frame_id": WORLD_FRAME, "id": "obstacles",
              "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
              "cubes": cubes, "cylinders": cylinders}
    return {"deletions": [], "entities": [entity]}


# --- writer --------------------------------------------------------------------------------

class McapOut:
    """One run.mcap: channels registered on first use, JSON messages, metadata, flushes."""

    def __init__(self, stream: BinaryIO):
        self._stream = stream
        self._writer = ChunkedWriter(stream, library=f"cpsnav/{version('cpsnav')}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def channel(self, topic: str, schema: str) -> int:
        """The id of the channel of `topic` (registered with `schema` on first use)."""
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema)
            if sid is None:
                sid = self._writer.register_schema(schema, "jsonschema", schema_data(schema))
                self._schemas[schema] = sid
            cid = self._writer.register_channel(topic, "json", sid)
            self._channels[topic] = cid
        return cid

    def write(self, channel: int, t_ns: int, data: bytes, sequence: int = 0) -> None:
        """A message of JSON bytes `data` on `channel` at sim time `t_ns`."""
        self._writer.add_message(channel, t_ns, data, sequence & 0xFFFFFFFF)

    def write_fate(self, channel: int, t_ns: int, record: FateRecord, text: str,
                   sequence: int) -> None:
        """A fate record from its canonical JSON `text` (re-encoded only if not finite)."""
        self.write(channel, t_ns, fate_data(record, text), sequence)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS."""
        self._writer.flush()

    def close(self) -> None:
        """Write the summary section and footer, then close the file."""
        self._writer.finish()
        self._stream.close()
