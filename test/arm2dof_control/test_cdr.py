"""cdr.py: byte-exact against rosbags and rclpy, round trips through rosbags and mcap_ros2."""

from __future__ import annotations

import dataclasses
import math
import random
import re
import struct
import zlib
from typing import Any

import numpy as np
import pytest

from arm2dof_control import cdr, msgdefs

ROS2 = pytest.importorskip("rosbags.typesys")
TYPESTORE = ROS2.get_typestore(ROS2.Stores.ROS2_JAZZY)

# Strings that move alignment around: empty, odd lengths, multi-byte UTF-8.
_WORDS = ("", "a", "ab", "abc", "shoulder", "elbow", "élan", "μ-joint", "x" * 13)


def _floats(rng: random.Random) -> tuple[float, ...]:
    n = rng.choice((0, 1, 2, 3, 7))
    pool = (0.0, -0.0, 1.5, -2.25e-300, 1e308, math.pi, float("inf"), -float("inf"))
    return tuple(
        rng.choice(pool) if rng.random() < 0.3 else rng.uniform(-1e3, 1e3) for _ in range(n)
    )


def _time(rng: random.Random) -> cdr.Time:
    return cdr.Time(rng.randint(-(2**31), 2**31 - 1), rng.randint(0, 999_999_999))


def _header(rng: random.Random) -> cdr.Header:
    return cdr.Header(_time(rng), rng.choice(_WORDS))


def random_message(type_name: str, rng: random.Random) -> Any:
    """A message of ``type_name`` with random contents (every field exercised)."""
    w = lambda: rng.choice(_WORDS)  # noqa: E731
    if type_name == "builtin_interfaces/msg/Time":
        return _time(rng)
    if type_name == "std_msgs/msg/Header":
        return _header(rng)
    if type_name == "rosgraph_msgs/msg/Clock":
        return cdr.Clock(_time(rng))
    if type_name == "sensor_msgs/msg/JointState":
        n = rng.choice((0, 1, 2, 3))
        return cdr.JointState(
            _header(rng), tuple(w() for _ in range(n)), _floats(rng), _floats(rng), _floats(rng)
        )
    dim = lambda: cdr.MultiArrayDimension(w(), rng.randint(0, 2**32 - 1), rng.randint(0, 99))  # noqa: E731
    if type_name == "std_msgs/msg/MultiArrayDimension":
        return dim()
    layout = lambda: cdr.MultiArrayLayout(  # noqa: E731
        tuple(dim() for _ in range(rng.choice((0, 1, 2)))), rng.randint(0, 9)
    )
    if type_name == "std_msgs/msg/MultiArrayLayout":
        return layout()
    if type_name == "std_msgs/msg/Float64MultiArray":
        return cdr.Float64MultiArray(layout(), _floats(rng))
    kv = lambda: cdr.KeyValue(w(), w())  # noqa: E731
    if type_name == "diagnostic_msgs/msg/KeyValue":
        return kv()
    status = lambda: cdr.DiagnosticStatus(  # noqa: E731
        rng.randint(0, 3), w(), w(), w(), tuple(kv() for _ in range(rng.choice((0, 1, 3))))
    )
    if type_name == "diagnostic_msgs/msg/DiagnosticStatus":
        return status()
    if type_name == "diagnostic_msgs/msg/DiagnosticArray":
        return cdr.DiagnosticArray(
            _header(rng), tuple(status() for _ in range(rng.choice((0, 1, 2))))
        )
    raise AssertionError(type_name)


def to_rosbags(msg: Any) -> Any:
    """The rosbags typestore object with the same contents as a cdr.py dataclass."""
    cls = TYPESTORE.types[type(msg).__msgtype__]
    kwargs = {}
    for f in dataclasses.fields(msg):
        v = getattr(msg, f.name)
        if dataclasses.is_dataclass(v):
            v = to_rosbags(v)
        elif isinstance(v, tuple):
            if v and dataclasses.is_dataclass(v[0]):
                v = [to_rosbags(x) for x in v]
            elif f.name in ("position", "velocity", "effort", "data"):
                v = np.array(v, dtype=np.float64)
            else:
                v = list(v)
        kwargs[f.name] = v
    return cls(**kwargs)


def from_object(type_name: str, obj: Any) -> Any:
    """A cdr.py dataclass from any object with the ROS field names (rosbags, mcap_ros2)."""
    cls = cdr.MESSAGE_TYPES[type_name]
    layout = dict(cdr._LAYOUT[type_name])
    values = []
    for f in dataclasses.fields(cls):
        v = getattr(obj, f.name)
        kind = layout[f.name]
        if kind in cdr.MESSAGE_TYPES:
            v = from_object(kind, v)
        elif kind.endswith("[]") and kind[:-2] in cdr.MESSAGE_TYPES:
            v = tuple(from_object(kind[:-2], x) for x in v)
        elif kind == "float64[]":
            v = tuple(float(x) for x in v)
        elif kind == "string[]":
            v = tuple(v)
        elif isinstance(v, bytes):
            v = int.from_bytes(v, "little")
        elif not isinstance(v, str):
            v = int(v)
        values.append(v)
    return cls(*values)


def same(a: Any, b: Any) -> bool:
    """Equality that treats NaN as equal to NaN and keeps -0.0 vs 0.0 distinct via bytes."""
    return cdr.serialize(a) == cdr.serialize(b) and type(a) is type(b)


TYPES = sorted(cdr.MESSAGE_TYPES)


@pytest.mark.parametrize("type_name", TYPES)
def test_bytes_equal_rosbags_serializer_and_round_trip(type_name: str) -> None:
    rng = random.Random(zlib.crc32(type_name.encode()))
    for _ in range(60):
        msg = random_message(type_name, rng)
        ours = cdr.serialize(msg)
        theirs = bytes(TYPESTORE.serialize_cdr(to_rosbags(msg), type_name))
        assert ours == theirs
        assert ours[:4] == cdr.ENCAPSULATION
        assert cdr.exact_size(type_name, ours + b"\x00" * 7) == len(ours)
        back = cdr.deserialize(type_name, ours, strict=True)
        assert back == msg or same(back, msg)
        decoded = TYPESTORE.deserialize_cdr(ours, type_name)
        assert same(from_object(type_name, decoded), msg)


@pytest.mark.parametrize("type_name", TYPES)
def test_mcap_ros2_decodes_our_bytes(type_name: str) -> None:
    dynamic = pytest.importorskip("mcap_ros2._dynamic")
    decoders = dynamic.generate_dynamic(type_name, msgdefs.full_text(type_name, source="embedded"))
    decode = decoders[type_name]
    rng = random.Random(7)
    for _ in range(30):
        msg = random_message(type_name, rng)
        assert same(from_object(type_name, decode(cdr.serialize(msg))), msg)


def test_no_trailing_padding_and_alignment_is_relative_to_payload() -> None:
    js = cdr.JointState(cdr.Header(cdr.Time(1, 2), ""), (), (1.0,), (), ())
    data = cdr.serialize(js)
    # payload: stamp 0-8, frame_id 8-13, gap 13-16, name count 16-20, position count
    # 20-24, double 24-32 (8-aligned from the payload start), velocity 32-36, effort 36-40.
    assert len(data) == 4 + 40
    assert cdr.deserialize("sensor_msgs/msg/JointState", data).position == (1.0,)
    assert np.frombuffer(data[4 + 24 : 4 + 32], "<f8")[0] == 1.0
    # A string ending off a 4-byte boundary is not padded at the end of the message.
    kv = cdr.serialize(cdr.KeyValue("a", "b"))
    assert len(kv) == 4 + (4 + 2) + 2 + (4 + 2)


def test_trailing_padding_tolerated_unless_strict_and_exact_size_strips_it() -> None:
    data = cdr.serialize(cdr.Float64MultiArray(data=(1.0, 2.0)))
    padded = data + b"\x00" * 8
    assert cdr.deserialize("std_msgs/msg/Float64MultiArray", padded).data == (1.0, 2.0)
    assert cdr.exact_size("std_msgs/msg/Float64MultiArray", padded) == len(data)
    with pytest.raises(cdr.CdrError, match="size mismatch"):
        cdr.deserialize("std_msgs/msg/Float64MultiArray", padded, strict=True)
    with pytest.raises(cdr.CdrError, match="size mismatch"):
        cdr.deserialize("std_msgs/msg/Float64MultiArray", padded + b"\x00")


@pytest.mark.parametrize("type_name", TYPES)
def test_every_truncation_is_rejected(type_name: str) -> None:
    rng = random.Random(3)
    msg = random_message(type_name, rng)
    data = cdr.serialize(msg)
    for cut in range(len(data)):
        with pytest.raises(cdr.CdrError):
            cdr.deserialize(type_name, data[:cut])
        with pytest.raises(cdr.CdrError):
            cdr.exact_size(type_name, data[:cut])


def test_errors() -> None:
    with pytest.raises(cdr.CdrError, match="unknown message type"):
        cdr.deserialize("std_msgs/msg/String", b"\x00\x01\x00\x00\x01\x00\x00\x00\x00")
    with pytest.raises(cdr.CdrError, match="little endian"):
        cdr.deserialize("builtin_interfaces/msg/Time", b"\x00\x00\x00\x00" + bytes(8))
    with pytest.raises(cdr.CdrError, match="NUL"):
        cdr.serialize(cdr.KeyValue("a\x00b", ""))
    with pytest.raises(cdr.CdrError):
        cdr.serialize(cdr.DiagnosticStatus(level=256))
    with pytest.raises(cdr.CdrError):
        cdr.serialize(cdr.Time(2**31, 0))
    with pytest.raises(cdr.CdrError, match=r"not a cdr\.py message"):
        cdr.serialize(object())
    # A sequence count larger than the data is an error, not a huge allocation.
    bad = cdr.ENCAPSULATION + bytes(8) + b"\x01\x00\x00\x00\x00\x00\x00\x00" + b"\xff" * 4
    with pytest.raises(cdr.CdrError):
        cdr.deserialize("sensor_msgs/msg/JointState", bad)


def test_type_names_and_time_helpers() -> None:
    assert cdr.normalize_type_name("sensor_msgs/JointState") == "sensor_msgs/msg/JointState"
    assert cdr.is_known("std_msgs/Float64MultiArray")
    assert not cdr.is_known("std_msgs/msg/String")
    assert cdr.type_name_of(cdr.Clock()) == "rosgraph_msgs/msg/Clock"
    for t in (0, 1, 999_999_999, 1_000_000_000, -1, -1_700_000_000, 1_734_000_000_123_456_789):
        tm = cdr.Time.from_ns(t)
        assert 0 <= tm.nanosec < 1_000_000_000
        assert tm.to_ns() == t
    assert cdr.Time.from_ns(-1_700_000_000) == cdr.Time(-2, 300_000_000)


def _rclpy_message(msg: Any) -> Any:
    """The rclpy message with the same contents as a cdr.py dataclass."""
    import importlib

    pkg, _, name = type(msg).__msgtype__.split("/")
    out = getattr(importlib.import_module(f"{pkg}.msg"), name)()
    for f in dataclasses.fields(msg):
        v = getattr(msg, f.name)
        if dataclasses.is_dataclass(v):
            v = _rclpy_message(v)
        elif isinstance(v, tuple):
            v = [_rclpy_message(x) if dataclasses.is_dataclass(x) else x for x in v]
        if f.name == "level":  # a .msg `byte`: rclpy wants a length-1 bytes object
            v = bytes([v])
        setattr(out, f.name, v)
    return out


@pytest.mark.parametrize("type_name", TYPES)
def test_equals_rclpy_bytes_minus_trailing_padding(type_name: str) -> None:
    serialization = pytest.importorskip("rclpy.serialization")
    pkg = type_name.split("/", maxsplit=1)[0]
    pytest.importorskip(f"{pkg}.msg")
    rng = random.Random(11)
    for _ in range(40):
        msg = random_message(type_name, rng)
        ours = cdr.serialize(msg)
        gaps = cdr.serialize(msg, pad_byte=0xA5)
        theirs = bytes(serialization.serialize_message(_rclpy_message(msg)))
        # rclpy sizes its buffer by an upper bound (trailing bytes, observed up to 12) and
        # leaves alignment gaps uninitialised: compare the exact prefix at every byte that
        # is not an alignment gap.
        assert len(theirs) >= len(ours)
        for i, (a, b) in enumerate(zip(ours, theirs[: len(ours)], strict=True)):
            if ours[i] == gaps[i]:
                assert a == b, (type_name, i)
        assert cdr.exact_size(type_name, theirs) == len(ours)
        assert same(cdr.deserialize_prefix(type_name, theirs)[0], msg)


def _at(msg: Any, path: str) -> Any:
    """The field of ``msg`` at a span path like ``layout.dim[0].label``."""
    obj = msg
    for part in re.findall(r"[a-z_]+|\[\d+\]", path):
        obj = obj[int(part[1:-1])] if part.startswith("[") else getattr(obj, part)
    return obj


_LEAF = {"uint8": "<B", "int32": "<i", "uint32": "<I", "float64": "<d"}


@pytest.mark.parametrize("type_name", TYPES)
def test_spans_locate_every_value_and_leave_only_padding(type_name: str) -> None:
    rng = random.Random(zlib.crc32(b"spans" + type_name.encode()))
    for _ in range(60):
        msg = random_message(type_name, rng)
        data = cdr.serialize(msg)
        spans, end = cdr.spans(type_name, data + b"\x00" * 5)
        assert end == len(data) == cdr.exact_size(type_name, data)
        # In order, disjoint, inside the payload.
        edges = [x for _p, _k, a, b in spans for x in (a, b)]
        assert edges == sorted(edges) and (not edges or (edges[0] >= 4 and edges[-1] <= end))
        # Bytes in no span are exactly the alignment gaps: the only bytes pad_byte changes.
        covered = np.zeros(len(data), dtype=np.bool_)
        covered[:4] = True
        for _p, _k, a, b in spans:
            covered[a:b] = True
        marked = np.frombuffer(cdr.serialize(msg, pad_byte=0xAB), np.uint8)
        plain = np.frombuffer(data, np.uint8)
        assert np.all(marked[~covered] == 0xAB) and np.all(plain[~covered] == 0)
        assert np.array_equal(marked[covered], plain[covered])
        # Each span decodes to the value deserialize gives for its path.
        for path, kind, a, b in spans:
            value = _at(msg, path)
            if kind in _LEAF:
                assert data[a:b] == struct.pack(_LEAF[kind], value)
            elif kind == "string":
                (n,) = struct.unpack_from("<I", data, a)
                assert b == a + 4 + n and data[a + 4 : b - 1].decode() == value
            elif kind == "count":
                assert struct.unpack_from("<I", data, a)[0] == len(value)
            else:
                assert kind == "float64[]" and (b - a) == 8 * len(value)
                assert np.frombuffer(data[a:b], "<f8").tobytes() == struct.pack(
                    f"<{len(value)}d", *value
                )


def test_spans_errors() -> None:
    with pytest.raises(cdr.CdrError, match="unknown message type"):
        cdr.spans("std_msgs/msg/String", b"\x00\x01\x00\x00")
    with pytest.raises(cdr.CdrError, match="encapsulation"):
        cdr.spans("builtin_interfaces/msg/Time", b"\x00\x00\x00\x00" + bytes(8))
    data = cdr.serialize(cdr.JointState(position=(1.0, 2.0)))
    for cut in range(len(data)):
        with pytest.raises(cdr.CdrError):
            cdr.spans("sensor_msgs/msg/JointState", data[:cut])
