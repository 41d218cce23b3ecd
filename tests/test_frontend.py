"""The MCAP frontend: JSON and ROS 2 CDR channels, remapping, and one-line diagnostics."""

from __future__ import annotations

import io

import numpy as np
import pytest

from demo2prog import ros_msgs
from demo2prog.diagnostics import DemoError
from demo2prog.frontend import TopicMap, read_recording
from demo2prog.synth.writer import RecordingWriter

from conftest import DEMO

START = 1_000_000_000


def _hand(t_ns: int, side: str = "right", score: float = 0.9, shape=(21, 3)) -> dict:
    return {"side": side, "score": score, "landmarks": np.full(shape, 0.1).tolist()}


def _write(path, hands=True, objects=True, extra=None, hands_topic="/demo/hands"):
    """A small recording written with the same writer as synth, message by message."""
    stream = io.BytesIO()
    writer = RecordingWriter(stream)
    if hands:
        writer.json_channel(hands_topic, "demo2prog/Hands")
    if objects:
        writer.json_channel("/demo/objects", "demo2prog/Objects")
    for topic, schema in (extra or {}).items():
        writer.json_channel(topic, schema) if schema.startswith("demo2prog/") else writer.ros2_channel(topic, schema)
    messages = []
    if objects:
        messages.append(("/demo/objects", START, {"stamp_ns": START, "objects": [{"id": "tb1", "class": "TerminalBlock", "position": [0.5, 0, 0.02], "orientation": [0, 0, 0, 1]}]}))
    if hands:
        for k in range(5):
            t = START + k * 33_000_000
            messages.append((hands_topic, t, {"stamp_ns": t, "frame_id": "world", "hands": [_hand(t)]}))
    return writer, messages, stream, path


def _finish(writer, messages, stream, path):
    for topic, t, body in messages:
        writer.write(topic, t, body)
    writer.finish()
    path.write_bytes(stream.getvalue())
    return str(path)


def test_reads_the_bundled_example(recording):
    assert recording.source == "demo.mcap"
    assert {h.side for h in recording.hands} == {"left", "right"}
    right = recording.hand("right")
    assert right.landmarks.shape[1:] == (21, 3)
    assert np.all(np.diff(right.t_ns) > 0)
    assert len(recording.objects) == 23
    assert recording.world_frame == "world"
    assert abs((recording.end_ns - recording.start_ns) / 1e9 - 94.67) < 0.1


def test_topic_remapping(tmp_path):
    path = _finish(*_write(tmp_path / "remap.mcap", hands_topic="/vision/hands"))
    with pytest.raises(DemoError, match="required channel missing: /demo/hands"):
        read_recording(path)
    recording = read_recording(path, TopicMap.from_options(["hands=/vision/hands"]))
    assert len(recording.hand("right").t_ns) == 5


def test_bad_topic_option():
    with pytest.raises(DemoError, match="CHANNEL=/topic"):
        TopicMap.from_options(["nonsense"])


def test_joint_states_in_cdr(tmp_path):
    writer, messages, stream, path = _write(tmp_path / "joints.mcap", hands=False, objects=False, extra={"/joint_states": "sensor_msgs/msg/JointState"})
    for k in range(3):
        t = START + k * 10_000_000
        body = {"header": {"stamp": ros_msgs.stamp(t), "frame_id": ""}, "name": ["j1", "j2"], "position": [0.1 * k, -0.2], "velocity": [], "effort": []}
        messages.append(("/joint_states", t, body))
    recording = read_recording(_finish(writer, messages, stream, path))
    assert recording.joints.names == ["j1", "j2"]
    assert np.allclose(recording.joints.position[:, 0], [0.0, 0.1, 0.2])
    assert list(recording.joints.t_ns) == [START, START + 10_000_000, START + 20_000_000]


def test_landmarks_in_a_camera_frame_are_moved_to_the_world(tmp_path):
    writer, messages, stream, path = _write(tmp_path / "camera.mcap", extra={"/tf_static": "tf2_msgs/msg/TFMessage"})
    transform = {
        "header": {"stamp": ros_msgs.stamp(START), "frame_id": "world"},
        "child_frame_id": "camera",
        "transform": {"translation": {"x": 1.0, "y": 2.0, "z": 3.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
    }
    messages.insert(0, ("/tf_static", START, {"transforms": [transform]}))
    for topic, _, body in messages:
        if topic == "/demo/hands":
            body["frame_id"] = "camera"
    recording = read_recording(_finish(writer, messages, stream, path))
    assert np.allclose(recording.hand("right").landmarks[0, 0], [1.1, 2.1, 3.1])


def test_missing_file():
    with pytest.raises(DemoError) as error:
        read_recording("no/such.mcap")
    assert str(error.value) == "no/such.mcap: no such file"


def test_not_an_mcap(tmp_path):
    path = tmp_path / "notes.mcap"
    path.write_text("hello")
    with pytest.raises(DemoError, match="not an MCAP file"):
        read_recording(str(path))


@pytest.mark.parametrize("keep", [0.5, 0.9, 0.999])
def test_truncated_mcap(tmp_path, keep):
    data = DEMO.read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(DemoError) as error:
        read_recording(str(path))
    text = str(error.value)
    assert text.startswith(f"{path}: ") and ("truncated" in text or "corrupt" in text)
    assert "\n" not in text


def test_required_channel_missing(tmp_path):
    path = _finish(*_write(tmp_path / "nohands.mcap", hands=False))
    with pytest.raises(DemoError, match=r"required channel missing: /demo/hands .* topics present: /demo/objects"):
        read_recording(path)
    path = _finish(*_write(tmp_path / "noobjects.mcap", objects=False))
    with pytest.raises(DemoError, match="required channel missing: /demo/objects"):
        read_recording(path)


def test_malformed_message_names_topic_and_time(tmp_path):
    writer, messages, stream, path = _write(tmp_path / "bad.mcap")
    t = START + 10 * 33_000_000
    messages.append(("/demo/hands", t, {"stamp_ns": t, "hands": [_hand(t, shape=(20, 3))]}))
    with pytest.raises(DemoError) as error:
        read_recording(_finish(writer, messages, stream, path))
    assert str(error.value) == f"{path}:/demo/hands t=0.330s: 'landmarks' must be 21x3 numbers, got shape 20x3"


def test_stamp_ns_wins_over_log_time(tmp_path):
    writer, messages, stream, path = _write(tmp_path / "stamp.mcap")
    messages = [(topic, t + 5_000_000 if topic == "/demo/hands" else t, body) for topic, t, body in messages]
    recording = read_recording(_finish(writer, messages, stream, path))
    assert recording.hand("right").t_ns[0] == START
