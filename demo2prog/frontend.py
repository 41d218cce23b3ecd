"""Frontend: decode an MCAP recording (docs/recording-format.md) into a `Recording`.

JSON channels and ROS 2 CDR channels are read by topic; topics can be remapped. Any
problem with the file is a `DemoError` naming the file and the topic and time where it
was found, never a traceback. Times in diagnostics are seconds since the first message.
"""

from __future__ import annotations

import json
import struct
from collections import defaultdict
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader

from demo2prog.diagnostics import DemoError, Location
from demo2prog.ir.geometry import Pose
from demo2prog.ir.recording import CameraStream, GripperEvent, HandTrack, JointTrack, Label, ObjectTrack, Recording

MCAP_MAGIC = b"\x89MCAP0\r\n"
LANDMARKS = 21
# sensor_msgs/Image encodings: colour ones become (H, W, 3) RGB, depth ones (H, W) metres.
COLOR_ENCODINGS = {"rgb8": (3, [0, 1, 2]), "bgr8": (3, [2, 1, 0]), "rgba8": (4, [0, 1, 2]), "bgra8": (4, [2, 1, 0]), "mono8": (1, [0, 0, 0])}
DEPTH_ENCODINGS = {"16UC1": (np.uint16, 0.001), "mono16": (np.uint16, 0.001), "32FC1": (np.float32, 1.0)}


@dataclass(frozen=True)
class TopicMap:
    """Which topic carries which channel of the contract (`--topic hands=/my/hands`)."""

    info: str = "/demo/info"
    hands: str = "/demo/hands"
    objects: str = "/demo/objects"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    joint_states: str = "/joint_states"
    gripper: str = "/demo/gripper"
    labels: str = "/demo/labels"
    color: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    camera_info: str = "/camera/color/camera_info"

    @classmethod
    def from_options(cls, options: list[str] | tuple[str, ...]) -> "TopicMap":
        names = {f.name for f in fields(cls)}
        changes = {}
        for option in options:
            key, sep, topic = option.partition("=")
            if not sep or key not in names or not topic.startswith("/"):
                raise DemoError(
                    "--topic", f"'{option}' should be CHANNEL=/topic with CHANNEL one of {', '.join(sorted(names))}"
                )
            changes[key] = topic
        return replace(cls(), **changes)


class _Bad(Exception):
    """A malformed message; the reader adds file, topic and time."""


@dataclass
class _Transform:
    t_ns: int
    parent: str
    child: str
    pose: Pose


@dataclass
class _Collected:
    info: dict[str, Any] = field(default_factory=dict)
    hands: dict[str, list[tuple[int, float, np.ndarray, str]]] = field(default_factory=lambda: defaultdict(list))
    hand_frames: set[str] = field(default_factory=set)
    objects: dict[str, list[tuple[int, str, str, Pose]]] = field(default_factory=lambda: defaultdict(list))
    transforms: list[_Transform] = field(default_factory=list)
    joints: list[tuple[int, list[str], list[float]]] = field(default_factory=list)
    gripper: list[GripperEvent] = field(default_factory=list)
    labels: list[Label] = field(default_factory=list)
    color: list[tuple[int, str, np.ndarray]] = field(default_factory=list)  # (t_ns, frame_id, RGB)
    depth: list[tuple[int, str, np.ndarray]] = field(default_factory=list)  # (t_ns, frame_id, metres)
    camera_info: dict[str, Any] | None = None
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    first_ns: int | None = None
    last_ns: int | None = None


def read_recording(path: str, topics: TopicMap | None = None, object_classes: dict[str, str] | None = None) -> Recording:
    """Read `path`. `object_classes` (from the cell) names the /tf frames that are objects."""
    topics = topics or TopicMap()
    file = Path(path)
    if not file.exists():
        raise DemoError(path, "no such file")
    if not file.is_file():
        raise DemoError(path, "not a regular file")
    with file.open("rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise DemoError(path, "not an MCAP file (it does not start with the MCAP magic bytes)")
        stream.seek(0)
        collected = _Reader(path, topics).read(stream)
    return _assemble(path, topics, collected, object_classes or {})


def read_camera_stream(path: str, topics: TopicMap | None = None) -> tuple[CameraStream, int]:
    """Only the images of `path` (a calibration recording needs no hands or objects), and
    the time of the recording's first message (ns), from which diagnostics count."""
    topics = topics or TopicMap()
    file = Path(path)
    if not file.is_file():
        raise DemoError(path, "no such file")
    with file.open("rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise DemoError(path, "not an MCAP file (it does not start with the MCAP magic bytes)")
        stream.seek(0)
        collected = _Reader(path, topics).read(stream)
    if collected.first_ns is None:
        raise DemoError(path, "the recording contains no messages")
    cameras = _cameras(path, topics, collected)
    if not cameras:
        present = ", ".join(sorted(collected.counts)) or "none"
        raise DemoError(path, f"required channel missing: {topics.color} (colour images); topics present: {present}")
    return cameras[0], collected.first_ns


class _Reader:
    def __init__(self, path: str, topics: TopicMap):
        self.path = path
        self.topics = topics
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.decoders: dict[int, Callable[[bytes], Any]] = {}
        self.collected = _Collected()
        self.handlers: dict[str, Callable[[Any, int], None]] = {
            topics.info: self._info,
            topics.hands: self._hands,
            topics.objects: self._objects,
            topics.tf: self._tf,
            topics.tf_static: self._tf,
            topics.joint_states: self._joints,
            topics.gripper: self._gripper,
            topics.labels: self._label,
            topics.color: self._color,
            topics.depth: self._depth,
            topics.camera_info: self._camera_info,
        }

    def read(self, stream) -> _Collected:
        last: tuple[str, int] | None = None
        try:
            for record in StreamReader(stream, validate_crcs=True, record_size_limit=1 << 30).records:
                if isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, Message):
                    self._message(record)
                    last = (self.channels[record.channel_id].topic, record.log_time)
        except (EndOfFile, struct.error):
            raise DemoError(self.path, "truncated MCAP file: it ends in the middle of a record" + self._after(last)) from None
        except CRCValidationError:
            raise DemoError(self.path, "corrupt MCAP file: a chunk fails its CRC check" + self._after(last)) from None
        except InvalidMagic:
            raise DemoError(self.path, "truncated or corrupt MCAP file: the closing magic bytes are missing" + self._after(last)) from None
        except (McapError, ValueError, KeyError, EOFError) as error:
            # zstd/lz4 failures on a cut chunk, unknown channel ids in a damaged file, ...
            raise DemoError(self.path, f"corrupt MCAP file ({type(error).__name__}: {error})" + self._after(last)) from None
        return self.collected

    def _after(self, last: tuple[str, int] | None) -> str:
        if last is None:
            return ", before any message"
        return f", after the message on {last[0]} at t={self._seconds(last[1]):.3f}s"

    def _seconds(self, t_ns: int) -> float:
        first = self.collected.first_ns
        return 0.0 if first is None else (t_ns - first) / 1e9

    def _message(self, message: Message) -> None:
        channel = self.channels.get(message.channel_id)
        if channel is None:
            raise DemoError(self.path, f"corrupt MCAP file: a message refers to an unknown channel id {message.channel_id}")
        collected = self.collected
        if collected.first_ns is None or message.log_time < collected.first_ns:
            collected.first_ns = message.log_time
        collected.last_ns = max(collected.last_ns or message.log_time, message.log_time)
        collected.counts[channel.topic] += 1
        handler = self.handlers.get(channel.topic)
        if handler is None:
            return
        try:
            body = self._decode(channel, message)
            handler(body, message.log_time)
        except _Bad as problem:
            where = Location(topic=channel.topic, time_s=self._seconds(message.log_time))
            raise DemoError(self.path, str(problem), where) from None

    def _decode(self, channel: Channel, message: Message) -> Any:
        if channel.message_encoding == "json":
            try:
                body = json.loads(message.data)
            except (UnicodeDecodeError, json.JSONDecodeError) as error:
                raise _Bad(f"message is not valid JSON ({error})") from None
            if not isinstance(body, dict):
                raise _Bad("a JSON message must be an object")
            return body
        if channel.message_encoding == "cdr":
            return self._cdr_decoder(channel)(message.data)
        raise _Bad(f"unsupported message encoding '{channel.message_encoding}' (expected json or cdr)")

    def _cdr_decoder(self, channel: Channel) -> Callable[[bytes], Any]:
        decoder = self.decoders.get(channel.id)
        if decoder is None:
            from mcap_ros2.decoder import DecoderFactory

            schema = self.schemas.get(channel.schema_id)
            if schema is None or schema.encoding != "ros2msg":
                raise _Bad("a cdr channel needs a ros2msg schema")
            try:
                found = DecoderFactory().decoder_for("cdr", schema)
            except Exception as error:  # the ros2msg parser raises assorted types
                raise _Bad(f"cannot parse the ros2msg schema '{schema.name}' ({error})") from None
            if found is None:
                raise _Bad(f"no decoder for schema '{schema.name}'")

            def decode(data: bytes, found=found) -> Any:
                try:
                    return found(data)
                except Exception as error:  # malformed CDR payloads raise struct/index errors
                    raise _Bad(f"cannot decode the CDR message ({type(error).__name__})") from None

            decoder = self.decoders[channel.id] = decode
        return decoder

    # -- channel handlers: check and collect

    def _stamp(self, body: dict[str, Any], log_time: int) -> int:
        stamp = body.get("stamp_ns", log_time)
        if not isinstance(stamp, int) or isinstance(stamp, bool) or stamp < 0:
            raise _Bad("'stamp_ns' must be a non-negative integer (nanoseconds)")
        return stamp

    def _info(self, body: dict[str, Any], log_time: int) -> None:
        fmt = body.get("format", "demo2prog/recording@1")
        if not isinstance(fmt, str) or not fmt.startswith("demo2prog/recording@"):
            raise _Bad(f"unknown recording format {fmt!r}")
        if fmt != "demo2prog/recording@1":
            raise _Bad(f"recording format {fmt} is newer than this demo2prog understands (recording@1)")
        self.collected.info = body

    def _hands(self, body: dict[str, Any], log_time: int) -> None:
        t_ns = self._stamp(body, log_time)
        hands = body.get("hands")
        if not isinstance(hands, list):
            raise _Bad("'hands' must be a list")
        frame = body.get("frame_id", "")
        if not isinstance(frame, str):
            raise _Bad("'frame_id' must be a string")
        self.collected.hand_frames.add(frame)
        sides: set[str] = set()
        for hand in hands:
            if not isinstance(hand, dict):
                raise _Bad("each entry of 'hands' must be an object")
            side = hand.get("side")
            if side not in ("left", "right"):
                raise _Bad(f"hand 'side' must be 'left' or 'right', got {side!r}")
            if side in sides:
                raise _Bad(f"two '{side}' hands in one frame")
            sides.add(side)
            score = hand.get("score", 1.0)
            if not isinstance(score, (int, float)) or isinstance(score, bool) or not 0.0 <= score <= 1.0:
                raise _Bad(f"hand 'score' must be a number in [0, 1], got {score!r}")
            points = _numbers(hand.get("landmarks"), (LANDMARKS, 3), "landmarks")
            self.collected.hands[side].append((t_ns, float(score), points, frame))

    def _objects(self, body: dict[str, Any], log_time: int) -> None:
        t_ns = self._stamp(body, log_time)
        objects = body.get("objects")
        frame = body.get("frame_id", "")
        if not isinstance(objects, list) or not isinstance(frame, str):
            raise _Bad("'objects' must be a list and 'frame_id' a string")
        for obj in objects:
            if not isinstance(obj, dict) or not isinstance(obj.get("id"), str) or not obj["id"]:
                raise _Bad("each object needs a non-empty string 'id'")
            owl_class = obj.get("class", "")
            if not isinstance(owl_class, str):
                raise _Bad(f"object '{obj['id']}': 'class' must be a string")
            position = _numbers(obj.get("position"), (3,), f"object '{obj['id']}' position")
            orientation = _numbers(obj.get("orientation", [0, 0, 0, 1]), (4,), f"object '{obj['id']}' orientation")
            norm = float(np.linalg.norm(orientation))
            if not 0.9 < norm < 1.1:
                raise _Bad(f"object '{obj['id']}': orientation must be a unit quaternion [x, y, z, w]")
            self.collected.objects[obj["id"]].append((t_ns, owl_class, frame, Pose.from_arrays(position, orientation)))

    def _tf(self, body: Any, log_time: int) -> None:
        for transform in _field(body, "transforms"):
            header = _field(transform, "header")
            stamp = _field(header, "stamp")
            t_ns = int(_field(stamp, "sec")) * 1_000_000_000 + int(_field(stamp, "nanosec"))
            tr = _field(transform, "transform")
            translation, rotation = _field(tr, "translation"), _field(tr, "rotation")
            position = np.array([_field(translation, k) for k in "xyz"], dtype=float)
            quaternion = np.array([_field(rotation, k) for k in "xyzw"], dtype=float)
            if not np.all(np.isfinite(position)) or not 0.9 < np.linalg.norm(quaternion) < 1.1:
                raise _Bad(f"transform to '{_field(transform, 'child_frame_id')}' is not a finite rigid transform")
            pose = Pose.from_arrays(position, quaternion)
            parent, child = str(_field(header, "frame_id")), str(_field(transform, "child_frame_id"))
            self.collected.transforms.append(_Transform(t_ns or log_time, parent.lstrip("/"), child.lstrip("/"), pose))

    def _joints(self, body: Any, log_time: int) -> None:
        names = list(_field(body, "name"))
        position = [float(v) for v in _field(body, "position")]
        if len(names) != len(position) or not all(isinstance(n, str) for n in names):
            raise _Bad("'name' and 'position' must be lists of the same length")
        header = _field(body, "header") if _has(body, "header") else None
        t_ns = log_time
        if header is not None:
            stamp = _field(header, "stamp")
            t_ns = int(_field(stamp, "sec")) * 1_000_000_000 + int(_field(stamp, "nanosec")) or log_time
        self.collected.joints.append((t_ns, names, position))

    def _gripper(self, body: dict[str, Any], log_time: int) -> None:
        state = body.get("state")
        if state not in ("open", "closed"):
            raise _Bad(f"gripper 'state' must be 'open' or 'closed', got {state!r}")
        width = body.get("width", 0.0)
        if not isinstance(width, (int, float)) or isinstance(width, bool):
            raise _Bad("gripper 'width' must be a number (metres)")
        arm = str(body.get("arm", "right"))
        self.collected.gripper.append(GripperEvent(self._stamp(body, log_time), arm, state, float(width)))

    def _label(self, body: dict[str, Any], log_time: int) -> None:
        start, end, label = body.get("start_ns"), body.get("end_ns"), body.get("label")
        if not isinstance(start, int) or not isinstance(end, int) or end < start or not isinstance(label, str):
            raise _Bad("a label needs integer 'start_ns' <= 'end_ns' and a string 'label'")
        level = body.get("level", "action")
        if level not in ("action", "primitive"):
            raise _Bad(f"label 'level' must be 'action' or 'primitive', got {level!r}")
        self.collected.labels.append(Label(start, end, label, str(body.get("hand", "right")), level))

    def _color(self, body: Any, log_time: int) -> None:
        t_ns, frame, encoding, pixels = _image(body, log_time)
        if encoding not in COLOR_ENCODINGS:
            raise _Bad(f"colour image encoding '{encoding}' is not supported (use {', '.join(COLOR_ENCODINGS)})")
        channels, order = COLOR_ENCODINGS[encoding]
        rgb = np.ascontiguousarray(_pixels(pixels, np.uint8, channels)[..., order])
        self.collected.color.append((t_ns, frame, rgb))

    def _depth(self, body: Any, log_time: int) -> None:
        t_ns, frame, encoding, pixels = _image(body, log_time)
        if encoding not in DEPTH_ENCODINGS:
            raise _Bad(f"depth image encoding '{encoding}' is not supported (use 16UC1 in mm or 32FC1 in m)")
        dtype, scale = DEPTH_ENCODINGS[encoding]
        raw = _pixels(pixels, dtype, 1)[..., 0]
        metres = raw.astype(np.float32) * np.float32(scale)
        metres[~np.isfinite(metres) | (metres <= 0)] = np.nan  # 0 / NaN / inf: no reading
        self.collected.depth.append((t_ns, frame, metres))

    def _camera_info(self, body: Any, log_time: int) -> None:
        header = _field(body, "header")
        k = _numbers(list(_field(body, "k")), (9,), "k").reshape(3, 3)
        if not (k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] == 1.0):
            raise _Bad("camera info 'k' is not a camera matrix (fx, fy > 0, k[8] = 1)")
        d = list(_field(body, "d"))
        info = {
            "frame_id": str(_field(header, "frame_id")).lstrip("/"),
            "width": int(_field(body, "width")),
            "height": int(_field(body, "height")),
            "k": k,
            "model": str(_field(body, "distortion_model")) or "plumb_bob",
            "d": _numbers(d, (len(d),), "d") if d else np.zeros(0),
        }
        known = self.collected.camera_info
        if known is None:
            self.collected.camera_info = info
        elif (known["width"], known["height"], known["model"]) != (info["width"], info["height"], info["model"]) or not (
            np.allclose(known["k"], info["k"]) and known["d"].shape == info["d"].shape and np.allclose(known["d"], info["d"])
        ):
            raise _Bad("camera info changes during the recording (one camera model per recording)")


def _image(body: Any, log_time: int) -> tuple[int, str, str, tuple]:
    """Check a sensor_msgs/Image: (stamp, frame, encoding, (data, height, width, step, big endian))."""
    header = _field(body, "header")
    stamp = _field(header, "stamp")
    t_ns = int(_field(stamp, "sec")) * 1_000_000_000 + int(_field(stamp, "nanosec")) or log_time
    height, width, step = int(_field(body, "height")), int(_field(body, "width")), int(_field(body, "step"))
    data = _field(body, "data")
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise _Bad("image 'data' must be a byte array (a CDR sensor_msgs/msg/Image)")
    if height <= 0 or width <= 0:
        raise _Bad(f"image size {width}x{height} is empty")
    if len(data) != height * step:
        raise _Bad(f"image data has {len(data)} bytes, expected height {height} x step {step} = {height * step}")
    frame = str(_field(header, "frame_id")).lstrip("/")
    return t_ns, frame, str(_field(body, "encoding")), (data, height, width, step, bool(_field(body, "is_bigendian")))


def _pixels(image: tuple, dtype: Any, channels: int) -> np.ndarray:
    """The (H, W, channels) pixel array of an image, rows padded to `step` bytes allowed."""
    data, height, width, step, big_endian = image
    dtype = np.dtype(dtype).newbyteorder(">" if big_endian else "<")
    row = width * channels * dtype.itemsize
    if step < row:
        raise _Bad(f"image step {step} is shorter than a row of {width} pixels ({row} bytes)")
    rows = np.frombuffer(data, dtype=np.uint8).reshape(height, step)[:, :row]
    return rows.copy().view(dtype).reshape(height, width, channels)


def _numbers(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _Bad(f"'{what}' must be numbers") from None
    if array.shape != shape:
        expected = "x".join(str(n) for n in shape)
        raise _Bad(f"'{what}' must be {expected} numbers, got shape {'x'.join(map(str, array.shape)) or 'scalar'}")
    if not np.all(np.isfinite(array)):
        raise _Bad(f"'{what}' contains a non-finite number")
    return array


def _has(body: Any, key: str) -> bool:
    return key in body if isinstance(body, dict) else hasattr(body, key)


def _field(body: Any, key: str) -> Any:
    """A field of a decoded CDR message (an object) or of a JSON message (a dict)."""
    try:
        return body[key] if isinstance(body, dict) else getattr(body, key)
    except (KeyError, AttributeError, TypeError):
        raise _Bad(f"missing field '{key}'") from None


# ---------------------------------------------------------------------- assembly


def _assemble(path: str, topics: TopicMap, collected: _Collected, object_classes: dict[str, str]) -> Recording:
    if collected.first_ns is None:
        raise DemoError(path, "the recording contains no messages")
    world = str(collected.info.get("world_frame", "world"))
    start = collected.first_ns

    def where(topic: str, t_ns: int | None = None) -> Location:
        return Location(topic=topic, time_s=None if t_ns is None else (t_ns - start) / 1e9)

    static = _static_frames(collected.transforms, world)
    hands = []
    for side in ("left", "right"):
        rows = collected.hands.get(side)
        if not rows:
            continue
        rows.sort(key=lambda r: r[0])
        t_ns = np.array([r[0] for r in rows], dtype=np.int64)
        landmarks = np.stack([r[2] for r in rows])
        for frame in {r[3] for r in rows} - {world, ""}:
            if frame not in static:
                first = next(r[0] for r in rows if r[3] == frame)
                raise DemoError(path, f"hand landmarks are in frame '{frame}' with no static transform to '{world}'", where(topics.hands, first))
            mask = np.array([r[3] == frame for r in rows])
            landmarks[mask] = _apply(static[frame], landmarks[mask])
        hands.append(HandTrack(side, t_ns, landmarks, np.array([r[1] for r in rows])))

    objects = _object_tracks(path, collected, static, world, where, topics)
    objects += _tf_objects(collected, object_classes, world, {o.id for o in objects})
    objects.sort(key=lambda o: o.id)

    joints = None
    if collected.joints:
        names = collected.joints[0][1]
        rows = [r for r in collected.joints if r[1] == names]
        if len(rows) != len(collected.joints):
            bad = next(r for r in collected.joints if r[1] != names)
            raise DemoError(path, "joint names change during the recording", where(topics.joint_states, bad[0]))
        joints = JointTrack(names, np.array([r[0] for r in rows]), np.array([r[2] for r in rows]))

    if not hands and joints is None:
        present = ", ".join(sorted(collected.counts)) or "none"
        raise DemoError(
            path,
            f"required channel missing: {topics.hands} (hand demonstration) or {topics.joint_states} "
            f"(kinesthetic teaching); topics present: {present}",
        )
    cameras = _cameras(path, topics, collected, static)
    if hands and not objects and not cameras:
        raise DemoError(
            path,
            f"required channel missing: {topics.objects} (or object frames on {topics.tf} that the cell names); "
            "a hand demonstration needs object poses",
        )
    handled = {getattr(topics, f.name) for f in fields(TopicMap)}
    notes = [f"ignored channel {topic} ({count} messages)" for topic, count in sorted(collected.counts.items()) if topic not in handled]
    if collected.depth and not cameras:
        notes.append(f"ignored {len(collected.depth)} depth images on {topics.depth}: there are no colour images on {topics.color}")
    return Recording(
        source=Path(path).name,
        world_frame=world,
        task=str(collected.info.get("task", "")),
        start_ns=start,
        end_ns=collected.last_ns,
        hands=hands,
        objects=objects,
        joints=joints,
        gripper=sorted(collected.gripper, key=lambda g: g.t_ns),
        labels=sorted(collected.labels, key=lambda l: (l.start_ns, l.level, l.label)),
        notes=notes,
        cameras=cameras,
    )


def _cameras(path: str, topics: TopicMap, collected: _Collected, static: dict[str, Pose] | None = None) -> list[CameraStream]:
    """The camera stream of the recording, if it has colour images: the frames in time
    order, the camera model from CameraInfo, depth frames that match the colour frames,
    and the camera's pose in the world frame if the transforms give one."""
    if not collected.color:
        return []
    start = collected.first_ns or 0
    color = sorted(collected.color, key=lambda c: c[0])
    height, width = color[0][2].shape[:2]
    info = collected.camera_info
    frame = (info["frame_id"] if info and info["frame_id"] else "") or color[0][1]
    for t_ns, _, rgb in color:
        if rgb.shape[:2] != (height, width):
            where = Location(topic=topics.color, time_s=(t_ns - start) / 1e9)
            raise DemoError(path, f"colour image size changes from {width}x{height} to {rgb.shape[1]}x{rgb.shape[0]}", where)
    if info is not None and (info["width"], info["height"]) != (width, height):
        raise DemoError(
            path,
            f"camera info is for {info['width']}x{info['height']} images, the colour images are {width}x{height}",
            Location(topic=topics.camera_info),
        )
    depth = sorted(collected.depth, key=lambda d: d[0])
    for t_ns, _, metres in depth:
        if metres.shape != (height, width):
            where = Location(topic=topics.depth, time_s=(t_ns - start) / 1e9)
            raise DemoError(
                path,
                f"depth image is {metres.shape[1]}x{metres.shape[0]}, the colour images {width}x{height} "
                "(depth must be registered to the colour camera)",
                where,
            )
    return [
        CameraStream(
            topic=topics.color,
            frame_id=frame,
            width=int(width),
            height=int(height),
            intrinsics=None if info is None else info["k"],
            distortion_model="plumb_bob" if info is None else info["model"],
            distortion=np.zeros(5) if info is None else info["d"],
            color_t_ns=np.array([c[0] for c in color], dtype=np.int64),
            depth_topic=topics.depth if depth else "",
            depth_t_ns=np.array([d[0] for d in depth], dtype=np.int64),
            color=[c[2] for c in color],
            depth=[d[2] for d in depth],
            world_pose=(static or {}).get(frame),
        )
    ]


def _static_frames(transforms: list[_Transform], world: str) -> dict[str, Pose]:
    """Poses in the world frame of frames with one transform chain to it (first value wins)."""
    parents: dict[str, _Transform] = {}
    for transform in transforms:
        parents.setdefault(transform.child, transform)
    resolved: dict[str, Pose] = {world: Pose()}

    def resolve(frame: str, depth: int = 0) -> Pose | None:
        if frame in resolved:
            return resolved[frame]
        link = parents.get(frame)
        if link is None or depth > 32:
            return None
        parent = resolve(link.parent, depth + 1)
        if parent is None:
            return None
        resolved[frame] = parent.compose(link.pose)
        return resolved[frame]

    for frame in list(parents):
        resolve(frame)
    return resolved


def _apply(pose: Pose, points: np.ndarray) -> np.ndarray:
    m = pose.matrix()
    return points @ m[:3, :3].T + m[:3, 3]


def _object_tracks(path, collected: _Collected, static: dict[str, Pose], world: str, where, topics: TopicMap) -> list[ObjectTrack]:
    tracks = []
    for object_id, rows in collected.objects.items():
        rows.sort(key=lambda r: r[0])
        classes = {r[1] for r in rows if r[1]}
        if len(classes) > 1:
            raise DemoError(path, f"object '{object_id}' changes class ({', '.join(sorted(classes))})", where(topics.objects, rows[0][0]))
        poses = []
        for t_ns, _, frame, pose in rows:
            if frame not in ("", world):
                if frame not in static:
                    raise DemoError(path, f"object '{object_id}' is in frame '{frame}' with no transform to '{world}'", where(topics.objects, t_ns))
                pose = static[frame].compose(pose)
            poses.append(pose)
        tracks.append(_track(object_id, classes.pop() if classes else "", [r[0] for r in rows], poses, topics.objects))
    return tracks


def _tf_objects(collected: _Collected, object_classes: dict[str, str], world: str, seen: set[str]) -> list[ObjectTrack]:
    rows: dict[str, list[_Transform]] = defaultdict(list)
    for transform in collected.transforms:
        if transform.child in object_classes and transform.child not in seen and transform.parent == world:
            rows[transform.child].append(transform)
    tracks = []
    for object_id, items in rows.items():
        items.sort(key=lambda t: t.t_ns)
        tracks.append(_track(object_id, object_classes[object_id], [t.t_ns for t in items], [t.pose for t in items], "/tf"))
    return tracks


def _track(object_id: str, owl_class: str, t_ns: list[int], poses: list[Pose], source: str) -> ObjectTrack:
    return ObjectTrack(
        id=object_id,
        owl_class=owl_class,
        t_ns=np.array(t_ns, dtype=np.int64),
        position=np.array([p.position for p in poses]),
        orientation=np.array([p.orientation for p in poses]),
        source=source,
    )
