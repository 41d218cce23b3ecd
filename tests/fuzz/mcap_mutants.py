"""Structured mutants of MCAP recordings: a bundled recording is read with the mcap reader,
its messages changed (JSON fields, stamps, channels, schemas, encodings, CDR payloads),
written again with the mcap writer (none/zstd/lz4, chunked or not, with or without CRCs),
and the bytes then damaged a little (record lengths, chunk contents, CRCs, truncation, flips).

A mutant is plain data (`McapMutant`), so hypothesis shrinks it to the fewest operations."""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from harness import EXAMPLES
from hostile import Raw, hostile_values, index

SEEDS = ("duplo_tower", "lid_box")  # short recordings: one kinesthetic (cdr joints), one with hands
MAGIC = b"\x89MCAP0\r\n"
CHUNK_OPCODE = 0x06
RAW_MARK = "@@raw@@"


@dataclass(frozen=True)
class Message:
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    log_time: int
    publish_time: int
    data: bytes
    channel: int = 0  # a second channel of the same topic has 1


@dataclass(frozen=True)
class McapMutant:
    seed: str
    keep: int | None  # the first `keep` messages only (None: all)
    ops: tuple[tuple, ...]
    writer: tuple[str, int, bool, bool]  # compression, chunk size, chunked, CRCs
    damage: tuple[tuple, ...]


@lru_cache(maxsize=None)
def seed_messages(name: str) -> tuple[Message, ...]:
    with (EXAMPLES / name / "demo.mcap").open("rb") as stream:
        return tuple(_message(schema, channel, message) for schema, channel, message in make_reader(stream).iter_messages())


def _message(schema, channel, message) -> Message:
    return Message(channel.topic, channel.message_encoding, schema.name if schema else "", schema.encoding if schema else "",
                   schema.data if schema else b"", message.log_time, message.publish_time, message.data)


def seed_topics(name: str) -> list[str]:
    return sorted({m.topic for m in seed_messages(name)})


# ------------------------------------------------------------------ strategies

STAMPS = ("zero", "2^63", "2^64-1", "equal-previous", "before-previous", "far-future")
ENCODINGS = ("json", "cdr", "protobuf", "", "JSON", "ros1")
SCHEMA_CHANGES = ("no-schema", "swap-encoding", "garbage", "wrong-type", "empty")
CDR_DAMAGE = ("truncate", "flip", "huge-length", "empty")


def json_ops(topics: list[str]) -> st.SearchStrategy[tuple]:
    topic = st.sampled_from(topics)
    return st.one_of(
        st.tuples(st.just("json-set"), topic, index(), index(), hostile_values()),
        st.tuples(st.just("json-delete"), topic, index(), index()),
        st.tuples(st.just("stamp-ns"), topic, index(), st.sampled_from([2**63, 2**64, -1, 1.5, "1", None, 0])),
        st.tuples(st.just("not-an-object"), topic, index(), st.sampled_from(["[]", "1", '"s"', "null", "{", "\xff", ""])),
    )


def stream_ops(topics: list[str]) -> st.SearchStrategy[tuple]:
    topic = st.sampled_from(topics)
    return st.one_of(
        st.tuples(st.just("log-time"), topic, index(), st.sampled_from(STAMPS)),
        st.tuples(st.just("reverse-times"), topic),
        st.tuples(st.just("drop-topic"), topic),
        st.tuples(st.just("duplicate-topic"), topic),
        st.tuples(st.just("encoding"), topic, st.sampled_from(ENCODINGS)),
        st.tuples(st.just("schema"), topic, st.sampled_from(SCHEMA_CHANGES)),
        st.tuples(st.just("cdr"), topic, index(), st.sampled_from(CDR_DAMAGE), index()),
    )


def writer_options() -> st.SearchStrategy[tuple]:
    return st.tuples(st.sampled_from(["zstd", "lz4", "none"]), st.sampled_from([1 << 20, 4096, 256]), st.booleans(), st.booleans())


def byte_damage() -> st.SearchStrategy[tuple]:
    return st.one_of(
        st.tuples(st.just("truncate"), index()),
        st.tuples(st.just("flip"), index(), st.integers(1, 255)),
        st.tuples(st.just("record-length"), index(), st.sampled_from([0, 1, 2**32, 2**63, 2**64 - 1])),
        st.tuples(st.just("chunk-byte"), index(), index()),
        st.tuples(st.just("chunk-crc"), index()),
    )


@st.composite
def mcap_mutants(draw, seeds: tuple[str, ...] = SEEDS, whole: bool = False, max_ops: int = 3) -> McapMutant:
    """A mutant of one of `seeds`; `whole` keeps every message and damages no bytes (for a full compile)."""
    seed = draw(st.sampled_from(seeds))
    topics = seed_topics(seed)
    keep = None if whole else draw(st.none() | st.integers(1, len(seed_messages(seed))))
    ops = draw(st.lists(json_ops(topics) | stream_ops(topics), min_size=1, max_size=max_ops))
    damage = () if whole else tuple(draw(st.lists(byte_damage(), max_size=2)))
    return McapMutant(seed, keep, tuple(ops), draw(writer_options()), damage)


# --------------------------------------------------------------- rendering


def render(mutant: McapMutant) -> bytes:
    messages = list(seed_messages(mutant.seed))[: mutant.keep]
    for op in mutant.ops:
        messages = _apply(messages, op)
    data = _write(messages, *mutant.writer)
    for damage in mutant.damage:
        data = _damage(data, damage)
    return data


def _apply(messages: list[Message], op: tuple) -> list[Message]:
    kind, topic = op[0], op[1]
    positions = [i for i, m in enumerate(messages) if m.topic == topic]
    if not positions:
        return messages
    handler = _WHOLE_TOPIC.get(kind)
    if handler is not None:
        return handler(messages, positions, *op[2:])
    at = positions[op[2] % len(positions)]
    messages[at] = _ONE_MESSAGE[kind](messages, at, *op[3:])
    return messages


def _json_body(message: Message) -> Any:
    try:
        return json.loads(message.data)
    except ValueError:
        return None


def _with_body(message: Message, body: Any) -> Message:
    raws: list[str] = []

    def placeholder(value: Any) -> Any:
        if isinstance(value, Raw):
            raws.append(value.text)
            return RAW_MARK
        raise TypeError(type(value))

    text = json.dumps(body, default=placeholder)
    for raw in raws:
        text = text.replace(json.dumps(RAW_MARK), raw, 1)
    return replace(message, data=text.encode("utf-8", "surrogatepass"))


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a node of a JSON tree (the root excluded), breadth first, at most 400."""
    found: list[tuple] = []
    frontier = [(prefix, value)]
    while frontier and len(found) < 400:
        path, node = frontier.pop(0)
        children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, child in children:
            found.append(path + (key,))
            frontier.append((path + (key,), child))
    return found


def _json_set(messages: list[Message], at: int, path_index: int, value: Any) -> Message:
    body = _json_body(messages[at])
    paths = _paths(body)
    if not paths:
        return messages[at]
    path = paths[path_index % len(paths)]
    parent = _walk(body, path[:-1])
    parent[path[-1]] = value
    return _with_body(messages[at], body)


def _json_delete(messages: list[Message], at: int, path_index: int) -> Message:
    body = _json_body(messages[at])
    paths = _paths(body)
    if not paths:
        return messages[at]
    path = paths[path_index % len(paths)]
    del _walk(body, path[:-1])[path[-1]]
    return _with_body(messages[at], body)


def _walk(body: Any, path: tuple) -> Any:
    for key in path:
        body = body[key]
    return body


def _stamp_ns(messages: list[Message], at: int, value: Any) -> Message:
    body = _json_body(messages[at])
    if not isinstance(body, dict):
        return messages[at]
    body["stamp_ns"] = value
    return _with_body(messages[at], body)


def _not_an_object(messages: list[Message], at: int, text: str) -> Message:
    return replace(messages[at], data=text.encode("utf-8", "surrogateescape") if text != "\xff" else b"\xff")


def _log_time(messages: list[Message], at: int, how: str) -> Message:
    previous = messages[at - 1].log_time if at else messages[at].log_time
    times = {"zero": 0, "2^63": 2**63, "2^64-1": 2**64 - 1, "equal-previous": previous,
             "before-previous": max(previous - 10**9, 0), "far-future": messages[at].log_time + 10**17}
    return replace(messages[at], log_time=times[how], publish_time=times[how])


def _cdr(messages: list[Message], at: int, how: str, position: int) -> Message:
    data = messages[at].data
    if not data:
        return messages[at]
    where = position % len(data)
    changed = {
        "truncate": data[:where],
        "flip": data[:where] + bytes([data[where] ^ 0xFF]) + data[where + 1:],
        "huge-length": data[:where] + b"\xff\xff\xff\x7f" + data[where + 4:],
        "empty": b"",
    }[how]
    return replace(messages[at], data=changed)


def _reverse_times(messages: list[Message], positions: list[int]) -> list[Message]:
    times = [messages[i].log_time for i in positions][::-1]
    for i, t in zip(positions, times):
        messages[i] = replace(messages[i], log_time=t, publish_time=t)
    return messages


def _drop_topic(messages: list[Message], positions: list[int]) -> list[Message]:
    gone = set(positions)
    return [m for i, m in enumerate(messages) if i not in gone]


def _duplicate_topic(messages: list[Message], positions: list[int]) -> list[Message]:
    copies = [replace(messages[i], channel=1) for i in positions]
    return sorted(messages + copies, key=lambda m: m.log_time)


def _encoding(messages: list[Message], positions: list[int], encoding: str) -> list[Message]:
    for i in positions:
        messages[i] = replace(messages[i], encoding=encoding)
    return messages


SCHEMA_TEXT = {"garbage": b"\x00\xff not a schema {{{", "wrong-type": b"string data\n", "empty": b""}


def _schema(messages: list[Message], positions: list[int], how: str) -> list[Message]:
    for i in positions:
        m = messages[i]
        if how == "no-schema":
            messages[i] = replace(m, schema_name="", schema_encoding="", schema_data=b"")
        elif how == "swap-encoding":
            messages[i] = replace(m, schema_encoding="ros2msg" if m.schema_encoding == "jsonschema" else "jsonschema")
        else:
            messages[i] = replace(m, schema_data=SCHEMA_TEXT[how])
    return messages


_ONE_MESSAGE = {"json-set": _json_set, "json-delete": _json_delete, "stamp-ns": _stamp_ns, "not-an-object": _not_an_object,
                "log-time": _log_time, "cdr": _cdr}
_WHOLE_TOPIC = {"reverse-times": _reverse_times, "drop-topic": _drop_topic, "duplicate-topic": _duplicate_topic,
                "encoding": _encoding, "schema": _schema}


def _write(messages: list[Message], compression: str, chunk_size: int, chunked: bool, crcs: bool) -> bytes:
    stream = io.BytesIO()
    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    writer = Writer(stream, chunk_size=chunk_size, compression=kinds[compression], use_chunking=chunked, enable_crcs=crcs)
    writer.start(library="demo2prog-fuzz")
    schemas: dict[tuple, int] = {}
    channels: dict[tuple, int] = {}
    for m in messages:
        channel_id = _channel(writer, m, schemas, channels)
        writer.add_message(channel_id, log_time=m.log_time, data=m.data, publish_time=m.publish_time)
    writer.finish()
    return stream.getvalue()


def _channel(writer: Writer, m: Message, schemas: dict[tuple, int], channels: dict[tuple, int]) -> int:
    schema_key = (m.schema_name, m.schema_encoding, m.schema_data)
    if m.schema_name and schema_key not in schemas:
        schemas[schema_key] = writer.register_schema(m.schema_name, m.schema_encoding, m.schema_data)
    channel_key = (m.topic, m.channel, m.encoding, schema_key)
    if channel_key not in channels:
        channels[channel_key] = writer.register_channel(m.topic, m.encoding, schemas.get(schema_key, 0) if m.schema_name else 0)
    return channels[channel_key]


# ------------------------------------------------------------ byte damage


def records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of each top-level record after the leading magic."""
    found, at = [], len(MAGIC)
    while at + 9 <= len(data) and len(found) < 100_000:
        opcode, length = data[at], struct.unpack_from("<Q", data, at + 1)[0]
        found.append((at, opcode, length))
        at += 9 + length
    return found


def _damage(data: bytes, damage: tuple) -> bytes:
    kind, *args = damage
    if not data:
        return data
    if kind == "truncate":
        return data[: args[0] % len(data)]
    if kind == "flip":
        at = args[0] % len(data)
        return data[:at] + bytes([data[at] ^ args[1]]) + data[at + 1:]
    return _record_damage(data, kind, args)


def _record_damage(data: bytes, kind: str, args: list) -> bytes:
    found = records(data)
    chunks = [r for r in found if r[1] == CHUNK_OPCODE]
    if kind == "record-length" and found:
        offset = found[args[0] % len(found)][0]
        return data[: offset + 1] + struct.pack("<Q", args[1]) + data[offset + 9:]
    if not chunks:
        return data
    offset, _, length = chunks[args[0] % len(chunks)]
    if kind == "chunk-byte":
        at = offset + 9 + 36 + args[1] % max(length - 36, 1)  # past the chunk's fixed fields
    else:  # chunk-crc: the uncompressed CRC after the two times and the size
        at = offset + 9 + 24
    at = min(at, len(data) - 1)
    return data[:at] + bytes([data[at] ^ 0x5A]) + data[at + 1:]


def write_mutant(mutant: McapMutant, path: Path) -> bytes:
    data = render(mutant)
    path.write_bytes(data)
    return data
