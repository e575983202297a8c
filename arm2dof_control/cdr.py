"""Exact CDR (de)serialisation of the message types arm2dof writes, without ROS.

Wire format: XCDR1 / PLAIN_CDR little endian, the 4-byte encapsulation header
``00 01 00 00``, then the fields in .msg order; every primitive is aligned to its own size
(8 for float64) relative to the first byte after the header; strings are a uint32 length
including the NUL, the UTF-8 bytes and the NUL; sequences a uint32 count then the elements
(an empty sequence adds no alignment). No trailing padding is written, so the bytes are the
ones a DDS publisher sends and ``rosbags`` accepts (``rclpy.serialization.serialize_message``
appends up to 8 bytes of padding, and leaves alignment gaps uninitialised).

Representation: one slotted dataclass per ROS type, with the .msg field names; the ROS type
name is the class attribute ``__msgtype__``. Decoded sequences are tuples; serialisation
accepts any sequence (lists, tuples, numpy arrays). Types: builtin_interfaces/msg/Time,
std_msgs/msg/Header, MultiArrayDimension, MultiArrayLayout, Float64MultiArray,
sensor_msgs/msg/JointState, diagnostic_msgs/msg/KeyValue, DiagnosticStatus, DiagnosticArray,
rosgraph_msgs/msg/Clock.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

#: XCDR1 little-endian encapsulation header (representation id CDR_LE, options 0).
ENCAPSULATION = b"\x00\x01\x00\x00"

#: Trailing bytes :func:`deserialize` tolerates after the last field unless ``strict``.
MAX_TRAILING_PADDING = 8


class CdrError(ValueError):
    """Bytes are not a valid CDR encoding of the requested type, or the type is unknown."""


@dataclass(slots=True)
class Time:
    """builtin_interfaces/msg/Time: seconds and nanoseconds (int32 sec, uint32 nanosec)."""

    __msgtype__: ClassVar[str] = "builtin_interfaces/msg/Time"
    sec: int = 0
    nanosec: int = 0

    @classmethod
    def from_ns(cls, t_ns: int) -> Time:
        """Time for integer nanoseconds ``t_ns`` (floor division, nanosec in [0, 1e9))."""
        sec, nanosec = divmod(int(t_ns), 1_000_000_000)
        return cls(sec, nanosec)

    def to_ns(self) -> int:
        """Integer nanoseconds ``sec * 1e9 + nanosec``."""
        return self.sec * 1_000_000_000 + self.nanosec


@dataclass(slots=True)
class Header:
    """std_msgs/msg/Header: stamp and frame id."""

    __msgtype__: ClassVar[str] = "std_msgs/msg/Header"
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass(slots=True)
class MultiArrayDimension:
    """std_msgs/msg/MultiArrayDimension: label, size, stride."""

    __msgtype__: ClassVar[str] = "std_msgs/msg/MultiArrayDimension"
    label: str = ""
    size: int = 0
    stride: int = 0


@dataclass(slots=True)
class MultiArrayLayout:
    """std_msgs/msg/MultiArrayLayout: dimensions and data offset."""

    __msgtype__: ClassVar[str] = "std_msgs/msg/MultiArrayLayout"
    dim: Sequence[MultiArrayDimension] = ()
    data_offset: int = 0


@dataclass(slots=True)
class Float64MultiArray:
    """std_msgs/msg/Float64MultiArray: layout and float64 data."""

    __msgtype__: ClassVar[str] = "std_msgs/msg/Float64MultiArray"
    layout: MultiArrayLayout = field(default_factory=MultiArrayLayout)
    data: Sequence[float] = ()


@dataclass(slots=True)
class JointState:
    """sensor_msgs/msg/JointState: header, names, positions, velocities, efforts."""

    __msgtype__: ClassVar[str] = "sensor_msgs/msg/JointState"
    header: Header = field(default_factory=Header)
    name: Sequence[str] = ()
    position: Sequence[float] = ()
    velocity: Sequence[float] = ()
    effort: Sequence[float] = ()


@dataclass(slots=True)
class KeyValue:
    """diagnostic_msgs/msg/KeyValue: key and value strings."""

    __msgtype__: ClassVar[str] = "diagnostic_msgs/msg/KeyValue"
    key: str = ""
    value: str = ""


@dataclass(slots=True)
class DiagnosticStatus:
    """diagnostic_msgs/msg/DiagnosticStatus: level (byte), name, message, hardware id, values."""

    __msgtype__: ClassVar[str] = "diagnostic_msgs/msg/DiagnosticStatus"
    OK: ClassVar[int] = 0
    WARN: ClassVar[int] = 1
    ERROR: ClassVar[int] = 2
    STALE: ClassVar[int] = 3
    level: int = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: Sequence[KeyValue] = ()


@dataclass(slots=True)
class DiagnosticArray:
    """diagnostic_msgs/msg/DiagnosticArray: header and statuses."""

    __msgtype__: ClassVar[str] = "diagnostic_msgs/msg/DiagnosticArray"
    header: Header = field(default_factory=Header)
    status: Sequence[DiagnosticStatus] = ()


@dataclass(slots=True)
class Clock:
    """rosgraph_msgs/msg/Clock: the clock time."""

    __msgtype__: ClassVar[str] = "rosgraph_msgs/msg/Clock"
    clock: Time = field(default_factory=Time)


_CLASSES: tuple[type, ...] = (
    Time,
    Header,
    MultiArrayDimension,
    MultiArrayLayout,
    Float64MultiArray,
    JointState,
    KeyValue,
    DiagnosticStatus,
    DiagnosticArray,
    Clock,
)

#: ROS type name ("pkg/msg/Type") -> dataclass, for every type this module knows.
MESSAGE_TYPES: dict[str, type] = {c.__msgtype__: c for c in _CLASSES}  # type: ignore[attr-defined]


def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type`` (other forms unchanged)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return type_name


def is_known(type_name: str) -> bool:
    """True if this module can (de)serialise ``type_name``."""
    return normalize_type_name(type_name) in MESSAGE_TYPES


# --------------------------------------------------------------------------- encoding
# An encoder appends one value to ``buf`` (the payload after the encapsulation header, so
# alignment is ``len(buf) % n``); ``pad`` is the byte string used for alignment gaps.
_Enc = Callable[[bytearray, Any, bytes], None]
_Dec = Callable[[bytes, int], tuple[Any, int]]

_U32 = struct.Struct("<I")
_I32 = struct.Struct("<i")
_F64 = struct.Struct("<d")


def _align(buf: bytearray, n: int, pad: bytes) -> None:
    gap = -len(buf) % n
    if gap:
        buf += pad[:gap]


def _e_uint8(buf: bytearray, v: Any, pad: bytes) -> None:
    buf.append(v)


def _e_int32(buf: bytearray, v: Any, pad: bytes) -> None:
    _align(buf, 4, pad)
    buf += _I32.pack(v)


def _e_uint32(buf: bytearray, v: Any, pad: bytes) -> None:
    _align(buf, 4, pad)
    buf += _U32.pack(v)


def _e_float64(buf: bytearray, v: Any, pad: bytes) -> None:
    _align(buf, 8, pad)
    buf += _F64.pack(v)


def _e_string(buf: bytearray, v: Any, pad: bytes) -> None:
    raw = v.encode("utf-8")
    if b"\x00" in raw:
        raise CdrError("CDR strings cannot contain NUL characters")
    _align(buf, 4, pad)
    buf += _U32.pack(len(raw) + 1)
    buf += raw
    buf.append(0)


def _e_float64_seq(buf: bytearray, v: Any, pad: bytes) -> None:
    n = len(v)
    _align(buf, 4, pad)
    buf += _U32.pack(n)
    if n:
        _align(buf, 8, pad)
        buf += struct.pack(f"<{n}d", *v)


def _e_string_seq(buf: bytearray, v: Any, pad: bytes) -> None:
    _align(buf, 4, pad)
    buf += _U32.pack(len(v))
    for s in v:
        _e_string(buf, s, pad)


def _e_struct_seq(enc: _Enc) -> _Enc:
    def e(buf: bytearray, v: Any, pad: bytes) -> None:
        _align(buf, 4, pad)
        buf += _U32.pack(len(v))
        for item in v:
            enc(buf, item, pad)

    return e


def _e_struct(fields: tuple[tuple[str, _Enc], ...]) -> _Enc:
    def e(buf: bytearray, v: Any, pad: bytes) -> None:
        for name, enc in fields:
            enc(buf, getattr(v, name), pad)

    return e


# --------------------------------------------------------------------------- decoding
def _d_uint8(data: bytes, pos: int) -> tuple[Any, int]:
    if pos >= len(data):
        raise CdrError("truncated CDR data")
    return data[pos], pos + 1


def _d_int32(data: bytes, pos: int) -> tuple[Any, int]:
    pos += -(pos - 4) % 4
    return _I32.unpack_from(data, pos)[0], pos + 4


def _d_uint32(data: bytes, pos: int) -> tuple[Any, int]:
    pos += -(pos - 4) % 4
    return _U32.unpack_from(data, pos)[0], pos + 4


def _d_float64(data: bytes, pos: int) -> tuple[Any, int]:
    pos += -(pos - 4) % 8
    return _F64.unpack_from(data, pos)[0], pos + 8


def _d_string(data: bytes, pos: int) -> tuple[Any, int]:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    start = pos + 4
    end = start + n
    if n == 0 or end > len(data) or data[end - 1] != 0:
        raise CdrError("invalid CDR string (length or missing NUL)")
    return data[start : end - 1].decode("utf-8"), end


def _d_float64_seq(data: bytes, pos: int) -> tuple[Any, int]:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if not n:
        return (), pos
    pos += -(pos - 4) % 8
    end = pos + 8 * n
    if end > len(data):
        raise CdrError("truncated CDR float64 sequence")
    return struct.unpack_from(f"<{n}d", data, pos), end


def _d_string_seq(data: bytes, pos: int) -> tuple[Any, int]:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if n > len(data) - pos:
        raise CdrError("CDR sequence count exceeds the data")
    out = []
    for _ in range(n):
        s, pos = _d_string(data, pos)
        out.append(s)
    return tuple(out), pos


def _d_struct_seq(dec: _Dec) -> _Dec:
    def d(data: bytes, pos: int) -> tuple[Any, int]:
        pos += -(pos - 4) % 4
        (n,) = _U32.unpack_from(data, pos)
        pos += 4
        if n > len(data) - pos:
            raise CdrError("CDR sequence count exceeds the data")
        out = []
        for _ in range(n):
            item, pos = dec(data, pos)
            out.append(item)
        return tuple(out), pos

    return d


def _d_struct(cls: type, fields: tuple[tuple[str, _Dec], ...]) -> _Dec:
    def d(data: bytes, pos: int) -> tuple[Any, int]:
        values = []
        for _name, dec in fields:
            v, pos = dec(data, pos)
            values.append(v)
        return cls(*values), pos

    return d


# --------------------------------------------------------------------------- type table
_PRIM: dict[str, tuple[_Enc, _Dec]] = {
    "uint8": (_e_uint8, _d_uint8),
    "int32": (_e_int32, _d_int32),
    "uint32": (_e_uint32, _d_uint32),
    "float64": (_e_float64, _d_float64),
    "string": (_e_string, _d_string),
    "float64[]": (_e_float64_seq, _d_float64_seq),
    "string[]": (_e_string_seq, _d_string_seq),
}

#: Field layout of each type in .msg order: (field name, primitive kind or nested type name;
#: a trailing "[]" marks an unbounded sequence).
_LAYOUT: dict[str, tuple[tuple[str, str], ...]] = {
    "builtin_interfaces/msg/Time": (("sec", "int32"), ("nanosec", "uint32")),
    "std_msgs/msg/Header": (("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")),
    "std_msgs/msg/MultiArrayDimension": (
        ("label", "string"),
        ("size", "uint32"),
        ("stride", "uint32"),
    ),
    "std_msgs/msg/MultiArrayLayout": (
        ("dim", "std_msgs/msg/MultiArrayDimension[]"),
        ("data_offset", "uint32"),
    ),
    "std_msgs/msg/Float64MultiArray": (
        ("layout", "std_msgs/msg/MultiArrayLayout"),
        ("data", "float64[]"),
    ),
    "sensor_msgs/msg/JointState": (
        ("header", "std_msgs/msg/Header"),
        ("name", "string[]"),
        ("position", "float64[]"),
        ("velocity", "float64[]"),
        ("effort", "float64[]"),
    ),
    "diagnostic_msgs/msg/KeyValue": (("key", "string"), ("value", "string")),
    "diagnostic_msgs/msg/DiagnosticStatus": (
        ("level", "uint8"),
        ("name", "string"),
        ("message", "string"),
        ("hardware_id", "string"),
        ("values", "diagnostic_msgs/msg/KeyValue[]"),
    ),
    "diagnostic_msgs/msg/DiagnosticArray": (
        ("header", "std_msgs/msg/Header"),
        ("status", "diagnostic_msgs/msg/DiagnosticStatus[]"),
    ),
    "rosgraph_msgs/msg/Clock": (("clock", "builtin_interfaces/msg/Time"),),
}

_ENCODERS: dict[str, _Enc] = {}
_DECODERS: dict[str, _Dec] = {}


def _build(type_name: str) -> tuple[_Enc, _Dec]:
    if type_name in _ENCODERS:
        return _ENCODERS[type_name], _DECODERS[type_name]
    efields: list[tuple[str, _Enc]] = []
    dfields: list[tuple[str, _Dec]] = []
    for name, kind in _LAYOUT[type_name]:
        if kind in _PRIM:
            enc, dec = _PRIM[kind]
        elif kind.endswith("[]"):
            ienc, idec = _build(kind[:-2])
            enc, dec = _e_struct_seq(ienc), _d_struct_seq(idec)
        else:
            enc, dec = _build(kind)
        efields.append((name, enc))
        dfields.append((name, dec))
    _ENCODERS[type_name] = _e_struct(tuple(efields))
    _DECODERS[type_name] = _d_struct(MESSAGE_TYPES[type_name], tuple(dfields))
    return _ENCODERS[type_name], _DECODERS[type_name]


for _t in _LAYOUT:
    _build(_t)


# --------------------------------------------------------------------------- size walk
# A walker returns the end offset of one value starting at ``pos`` without building it
# (raises IndexError/struct.error on truncated data); :func:`exact_size` uses these.
_Walk = Callable[[bytes, int], int]


def _w_fixed(size: int) -> _Walk:
    def w(data: bytes, pos: int) -> int:
        pos += -(pos - 4) % size + size
        if pos > len(data):
            raise CdrError("truncated CDR data")
        return pos

    return w


def _w_string(data: bytes, pos: int) -> int:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    end = pos + 4 + n
    if n == 0 or end > len(data) or data[end - 1] != 0:
        raise CdrError("invalid CDR string (length or missing NUL)")
    return end


def _w_float64_seq(data: bytes, pos: int) -> int:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if n:
        pos += -(pos - 4) % 8 + 8 * n
        if pos > len(data):
            raise CdrError("truncated CDR float64 sequence")
    return pos


def _w_seq(walk: _Walk) -> _Walk:
    def w(data: bytes, pos: int) -> int:
        pos += -(pos - 4) % 4
        (n,) = _U32.unpack_from(data, pos)
        pos += 4
        if n > len(data) - pos:
            raise CdrError("CDR sequence count exceeds the data")
        for _ in range(n):
            pos = walk(data, pos)
        return pos

    return w


def _w_struct(walks: tuple[_Walk, ...]) -> _Walk:
    def w(data: bytes, pos: int) -> int:
        for walk in walks:
            pos = walk(data, pos)
        return pos

    return w


_PRIM_WALK: dict[str, _Walk] = {
    "uint8": _w_fixed(1),
    "int32": _w_fixed(4),
    "uint32": _w_fixed(4),
    "float64": _w_fixed(8),
    "string": _w_string,
    "float64[]": _w_float64_seq,
    "string[]": _w_seq(_w_string),
}
_WALKERS: dict[str, _Walk] = {}


def _build_walk(type_name: str) -> _Walk:
    if type_name not in _WALKERS:
        walks = []
        for _name, kind in _LAYOUT[type_name]:
            if kind in _PRIM_WALK:
                walks.append(_PRIM_WALK[kind])
            elif kind.endswith("[]"):
                walks.append(_w_seq(_build_walk(kind[:-2])))
            else:
                walks.append(_build_walk(kind))
        _WALKERS[type_name] = _w_struct(tuple(walks))
    return _WALKERS[type_name]


for _t in _LAYOUT:
    _build_walk(_t)

_ZERO_PAD = b"\x00" * 8


def type_name_of(msg: object) -> str:
    """ROS type name of a message dataclass instance of this module."""
    name = getattr(type(msg), "__msgtype__", None)
    if name not in MESSAGE_TYPES or MESSAGE_TYPES[name] is not type(msg):
        raise CdrError(f"not a cdr.py message: {type(msg).__name__}")
    return str(name)


def serialize(msg: object, *, pad_byte: int = 0) -> bytes:
    """CDR bytes (header + payload, no trailing padding) of a message dataclass.

    ``pad_byte`` fills the alignment gaps (0 on the wire; another value only serves to
    locate the gaps, e.g. when comparing with bytes whose gaps are uninitialised).
    """
    enc = _ENCODERS[type_name_of(msg)]
    buf = bytearray()
    pad = _ZERO_PAD if pad_byte == 0 else bytes([pad_byte]) * 8
    try:
        enc(buf, msg, pad)
    except (struct.error, TypeError, ValueError, AttributeError, OverflowError) as exc:
        if isinstance(exc, CdrError):
            raise
        raise CdrError(f"cannot serialise {type(msg).__name__}: {exc}") from exc
    return ENCAPSULATION + bytes(buf)


def deserialize_prefix(type_name: str, data: bytes | bytearray | memoryview) -> tuple[Any, int]:
    """Decode ``type_name`` from the start of ``data``; returns (message, end offset).

    The end offset counts the encapsulation header, so ``data[:end]`` is the exact encoding
    and anything after it is padding or garbage.
    """
    dec = _DECODERS.get(normalize_type_name(type_name))
    if dec is None:
        raise CdrError(f"unknown message type {type_name!r}")
    if len(data) < 4:
        raise CdrError("CDR data shorter than the encapsulation header")
    if not isinstance(data, bytes):
        data = bytes(data)
    if data[:2] != b"\x00\x01":
        raise CdrError(f"unsupported CDR encapsulation {data[:4].hex()} (need little endian)")
    try:
        return dec(data, 4)
    except struct.error as exc:
        raise CdrError(f"truncated CDR data for {type_name}: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise CdrError(f"invalid UTF-8 in CDR string of {type_name}: {exc}") from exc


def deserialize(
    type_name: str, data: bytes | bytearray | memoryview, *, strict: bool = False
) -> Any:
    """Decode CDR ``data`` of ``type_name`` into its dataclass.

    Trailing bytes after the last field are rejected when ``strict``, else up to
    :data:`MAX_TRAILING_PADDING` of them are accepted as padding.
    """
    msg, end = deserialize_prefix(type_name, data)
    extra = len(data) - end
    if extra > (0 if strict else MAX_TRAILING_PADDING):
        raise CdrError(f"CDR size mismatch for {type_name}: {extra} bytes after the message")
    return msg


def exact_size(type_name: str, data: bytes | bytearray | memoryview) -> int:
    """Length of the exact encoding at the start of ``data`` (so ``data[:n]`` strips any
    trailing padding); checks lengths, alignment room and string NULs, not UTF-8."""
    walk = _WALKERS.get(normalize_type_name(type_name))
    if walk is None:
        raise CdrError(f"unknown message type {type_name!r}")
    if not isinstance(data, bytes):
        data = bytes(data)
    if len(data) < 4 or data[:2] != b"\x00\x01":
        raise CdrError("CDR data without a little-endian encapsulation header")
    try:
        return walk(data, 4)
    except struct.error as exc:
        raise CdrError(f"truncated CDR data for {type_name}: {exc}") from exc


# --------------------------------------------------------------------------- value spans
#: One encoded value: (field path, kind, start, end) with byte offsets into the whole
#: message (encapsulation header included). Kinds: the primitive kinds ``uint8``, ``int32``,
#: ``uint32``, ``float64``, ``string`` (length word, bytes and NUL), ``count`` (the uint32
#: element count of the sequence at ``path``) and ``float64[]`` (the packed values of the
#: sequence at ``path``; ``start == end`` when empty). Sequence elements are ``path[i]``.
Span = tuple[str, str, int, int]
_SpanWalk = Callable[[bytes, int, str, list[Span]], int]


def _s_fixed(kind: str, size: int) -> _SpanWalk:
    def s(data: bytes, pos: int, path: str, out: list[Span]) -> int:
        pos += -(pos - 4) % size
        if pos + size > len(data):
            raise CdrError("truncated CDR data")
        out.append((path, kind, pos, pos + size))
        return pos + size

    return s


def _s_count(data: bytes, pos: int, path: str, out: list[Span]) -> tuple[int, int]:
    pos += -(pos - 4) % 4
    (n,) = _U32.unpack_from(data, pos)
    out.append((path, "count", pos, pos + 4))
    return n, pos + 4


def _s_string(data: bytes, pos: int, path: str, out: list[Span]) -> int:
    start = pos + -(pos - 4) % 4
    end = _w_string(data, pos)
    out.append((path, "string", start, end))
    return end


def _s_float64_seq(data: bytes, pos: int, path: str, out: list[Span]) -> int:
    n, pos = _s_count(data, pos, path, out)
    if n:
        pos += -(pos - 4) % 8
        if pos + 8 * n > len(data):
            raise CdrError("truncated CDR float64 sequence")
    out.append((path, "float64[]", pos, pos + 8 * n))
    return pos + 8 * n


def _s_seq(item: _SpanWalk) -> _SpanWalk:
    def s(data: bytes, pos: int, path: str, out: list[Span]) -> int:
        n, pos = _s_count(data, pos, path, out)
        if n > len(data) - pos:
            raise CdrError("CDR sequence count exceeds the data")
        for i in range(n):
            pos = item(data, pos, f"{path}[{i}]", out)
        return pos

    return s


def _s_struct(fields: tuple[tuple[str, _SpanWalk], ...]) -> _SpanWalk:
    def s(data: bytes, pos: int, path: str, out: list[Span]) -> int:
        for name, walk in fields:
            pos = walk(data, pos, f"{path}.{name}" if path else name, out)
        return pos

    return s


_PRIM_SPAN: dict[str, _SpanWalk] = {
    "uint8": _s_fixed("uint8", 1),
    "int32": _s_fixed("int32", 4),
    "uint32": _s_fixed("uint32", 4),
    "float64": _s_fixed("float64", 8),
    "string": _s_string,
    "float64[]": _s_float64_seq,
    "string[]": _s_seq(_s_string),
}
_SPANNERS: dict[str, _SpanWalk] = {}


def _build_span(type_name: str) -> _SpanWalk:
    if type_name not in _SPANNERS:
        fields = []
        for name, kind in _LAYOUT[type_name]:
            if kind in _PRIM_SPAN:
                walk = _PRIM_SPAN[kind]
            elif kind.endswith("[]"):
                walk = _s_seq(_build_span(kind[:-2]))
            else:
                walk = _build_span(kind)
            fields.append((name, walk))
        _SPANNERS[type_name] = _s_struct(tuple(fields))
    return _SPANNERS[type_name]


for _t in _LAYOUT:
    _build_span(_t)


def spans(type_name: str, data: bytes | bytearray | memoryview) -> tuple[list[Span], int]:
    """Where each value of the message at the start of ``data`` is encoded, in .msg order,
    and the end of its exact encoding (as :func:`exact_size`).

    Bytes in no span are alignment gaps (or trailing padding), which decoding ignores.
    Checks lengths and string NULs like :func:`exact_size`, not UTF-8: decode with
    :func:`deserialize` to validate.
    """
    walk = _SPANNERS.get(normalize_type_name(type_name))
    if walk is None:
        raise CdrError(f"unknown message type {type_name!r}")
    if not isinstance(data, bytes):
        data = bytes(data)
    if len(data) < 4 or data[:2] != b"\x00\x01":
        raise CdrError("CDR data without a little-endian encapsulation header")
    out: list[Span] = []
    try:
        end = walk(data, 4, "", out)
    except struct.error as exc:
        raise CdrError(f"truncated CDR data for {type_name}: {exc}") from exc
    return out, end
