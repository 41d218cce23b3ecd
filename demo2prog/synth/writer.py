"""Write demonstrations as MCAP files that follow the recording contract (docs/recording-format.md)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import serialize_dynamic

from demo2prog import ros_msgs
from demo2prog.diagnostics import current_umask
from demo2prog.ir.geometry import Pose
from demo2prog.synth.generator import Demonstration

RECORDING_FORMAT = "demo2prog/recording@1"
LIBRARY = "demo2prog-synth"

# JSON Schemas published with each channel, so generic MCAP tools can show the data.
_POINT = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
SCHEMAS: dict[str, dict[str, Any]] = {
    "demo2prog/Info": {
        "type": "object",
        "properties": {"format": {"type": "string"}, "world_frame": {"type": "string"}, "task": {"type": "string"}},
    },
    "demo2prog/Hands": {
        "type": "object",
        "properties": {
            "stamp_ns": {"type": "integer"},
            "frame_id": {"type": "string"},
            "hands": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "side": {"enum": ["left", "right"]},
                        "score": {"type": "number"},
                        "landmarks": {"type": "array", "items": _POINT, "minItems": 21, "maxItems": 21},
                    },
                    "required": ["side", "landmarks"],
                },
            },
        },
        "required": ["hands"],
    },
    "demo2prog/Objects": {
        "type": "object",
        "properties": {
            "stamp_ns": {"type": "integer"},
            "frame_id": {"type": "string"},
            "objects": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "id": {"type": "string"},
                        "class": {"type": "string"},
                        "position": _POINT,
                        "orientation": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
                    },
                    "required": ["id", "position", "orientation"],
                },
            },
        },
        "required": ["objects"],
    },
    "demo2prog/Label": {
        "type": "object",
        "properties": {
            "start_ns": {"type": "integer"},
            "end_ns": {"type": "integer"},
            "label": {"type": "string"},
            "hand": {"type": "string"},
            "level": {"enum": ["action", "primitive"]},
        },
        "required": ["start_ns", "end_ns", "label"],
    },
}


class RecordingWriter:
    """A thin layer over mcap's Writer: JSON channels and ROS 2 CDR channels by topic."""

    def __init__(self, stream: BinaryIO, profile: str = ""):
        self._writer = Writer(stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=profile, library=LIBRARY)
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}

    def json_channel(self, topic: str, schema_name: str, schema: dict[str, Any] | None = None) -> None:
        schema_text = json.dumps(schema if schema is not None else SCHEMAS[schema_name], sort_keys=True).encode()
        schema_id = self._writer.register_schema(schema_name, "jsonschema", schema_text)
        self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)

    def ros2_channel(self, topic: str, datatype: str) -> None:
        definition = ros_msgs.DEFINITIONS[datatype]
        schema_id = self._writer.register_schema(datatype, "ros2msg", definition.encode())
        self._encoders[topic] = serialize_dynamic(datatype, definition)[datatype]
        self._channels[topic] = self._writer.register_channel(topic, "cdr", schema_id)

    def write(self, topic: str, log_time: int, message: Any) -> None:
        if topic in self._encoders:
            data = self._encoders[topic](message)
        else:
            data = json.dumps(message, separators=(",", ":")).encode()
        self._writer.add_message(self._channels[topic], log_time=log_time, data=data, publish_time=log_time)

    def finish(self) -> None:
        self._writer.finish()


def _pose_json(pose: Pose) -> dict[str, list[float]]:
    rounded = pose.rounded(5)
    return {"position": list(rounded.position), "orientation": list(rounded.orientation)}


def _tf(t_ns: int, parent: str, child: str, pose: Pose) -> dict[str, Any]:
    rounded = pose.rounded(6)
    x, y, z = rounded.position
    qx, qy, qz, qw = rounded.orientation
    return {
        "header": {"stamp": ros_msgs.stamp(t_ns), "frame_id": parent},
        "child_frame_id": child,
        "transform": {"translation": {"x": x, "y": y, "z": z}, "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}},
    }


def write_demonstration(demo: Demonstration, path: str | os.PathLike, object_channel: str = "objects") -> None:
    """Write `demo` to `path` atomically; object poses go to /demo/objects or to /tf."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            _write(demo, stream, object_channel)
        os.chmod(temporary, 0o666 & ~current_umask())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _write(demo: Demonstration, stream: BinaryIO, object_channel: str) -> None:
    writer = RecordingWriter(stream)
    writer.json_channel("/demo/info", "demo2prog/Info")
    writer.json_channel("/demo/hands", "demo2prog/Hands")
    writer.ros2_channel("/tf_static", "tf2_msgs/msg/TFMessage")
    if object_channel == "tf":
        writer.ros2_channel("/tf", "tf2_msgs/msg/TFMessage")
    else:
        writer.json_channel("/demo/objects", "demo2prog/Objects")
    writer.json_channel("/demo/labels", "demo2prog/Label")

    start = int(demo.hands[0].t_ns[0])
    messages: list[tuple[int, int, str, Any]] = []  # (time, order, topic, message)
    info = {"format": RECORDING_FORMAT, "world_frame": "world", "task": demo.scenario.task}
    messages.append((start, 0, "/demo/info", info))
    camera = Pose((0.45, 0.0, 1.1), (1.0, 0.0, 0.0, 0.0))  # overhead, looking down
    messages.append((start, 1, "/tf_static", {"transforms": [_tf(start, "world", "camera_color_optical_frame", camera)]}))
    messages += [(t, 3, "/demo/hands", m) for t, m in _hand_messages(demo)]
    messages += _object_messages(demo, object_channel)
    for label in demo.labels:
        body = {"start_ns": label.start_ns, "end_ns": label.end_ns, "label": label.label, "hand": label.hand, "level": label.level}
        messages.append((label.end_ns, 4, "/demo/labels", body))
    messages.sort(key=lambda m: (m[0], m[1]))
    for t_ns, _, topic, message in messages:
        writer.write(topic, t_ns, message)
    writer.finish()


def _hand_messages(demo: Demonstration) -> list[tuple[int, dict[str, Any]]]:
    out = []
    frames = len(demo.hands[0].t_ns)
    rounded = [h.landmarks.round(4) for h in demo.hands]
    for k in range(frames):
        t_ns = int(demo.hands[0].t_ns[k])
        seen = [
            {"side": h.side, "score": round(float(h.score[k]), 3), "landmarks": rounded[i][k].tolist()}
            for i, h in enumerate(demo.hands)
            if h.visible[k]
        ]
        out.append((t_ns, {"stamp_ns": t_ns, "frame_id": "world", "hands": seen}))
    return out


def _object_messages(demo: Demonstration, object_channel: str) -> list[tuple[int, int, str, Any]]:
    classes = {o.id: o.owl_class for o in demo.scenario.objects}
    by_time: dict[int, list] = {}
    for event in demo.object_events:
        by_time.setdefault(event.t_ns, []).append(event)
    out = []
    for t_ns, events in sorted(by_time.items()):
        if object_channel == "tf":
            body = {"transforms": [_tf(t_ns, "world", e.object_id, e.pose) for e in events]}
            out.append((t_ns, 2, "/tf", body))
        else:
            objects = [{"id": e.object_id, "class": classes[e.object_id], **_pose_json(e.pose)} for e in events]
            out.append((t_ns, 2, "/demo/objects", {"stamp_ns": t_ns, "frame_id": "world", "objects": objects}))
    return out
