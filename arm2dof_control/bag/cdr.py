"""Exact CDR (de)serialisation of the message types arm2dof writes, without ROS.

Every type has one description, its .msg text in :data:`msgdefs.EMBEDDED_MSG`, which rosbags
parses once into :data:`msgdefs.TYPESTORE`; the message classes, the encoder, the decoder and
the size below are the typestore's. The hand-written CDR code of the project is here and
nowhere else: :func:`spans` walks the typestore's field layout (the byte offsets the
analysis parses at), and :func:`read_joint_state` reads the usual JointState sample's
stamp, positions and velocities in place (the controller's per-sample fast path).

Wire format: XCDR1 / PLAIN_CDR little endian, the 4-byte encapsulation header
``00 01 00 00``, then the fields in .msg order; every primitive is aligned to its own size
(8 for float64) relative to the first byte after the header; strings are a uint32 length
including the NUL, the UTF-8 bytes and the NUL; sequences a uint32 count then the elements
(an empty sequence adds no alignment). Alignment gaps are zero and no trailing padding is
written, so the bytes are the ones a DDS publisher sends (``rclpy.serialization.
serialize_message`` appends up to 8 bytes of padding, and leaves alignment gaps
uninitialised).

Representation: the typestore's dataclasses, with the .msg field names, the ROS type name as
the class attribute ``__msgtype__`` and the .msg constants (``DiagnosticStatus.WARN``) as
class attributes. Sequences of numbers are numpy arrays of the field's type (decoded ones
are read-only views of the message bytes; serialising needs arrays), other sequences lists.
The classes of the types used in code are also module attributes (``cdr.JointState``).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from rosbags.interfaces import Nodetype
from rosbags.serde import SerdeError
from rosbags.serde.utils import SIZEMAP
from rosbags.typesys import Stores

from arm2dof_control.bag.msgdefs import EMBEDDED_MSG, TYPESTORE
from arm2dof_control.errors import Arm2dofError

#: XCDR1 little-endian encapsulation header (representation id CDR_LE, options 0).
ENCAPSULATION = b"\x00\x01\x00\x00"

#: Trailing bytes :func:`deserialize` tolerates after the last field unless ``strict``.
MAX_TRAILING_PADDING = 8


class CdrError(Arm2dofError, ValueError):
    """Bytes are not a valid CDR encoding of the requested type, or the type is unknown."""


#: ROS type name ("pkg/msg/Type") -> message class, for every type this module knows.
MESSAGE_TYPES: dict[str, Any] = {name: TYPESTORE.types[name] for name in EMBEDDED_MSG}

Time: Any = MESSAGE_TYPES["builtin_interfaces/msg/Time"]
Header: Any = MESSAGE_TYPES["std_msgs/msg/Header"]
MultiArrayDimension: Any = MESSAGE_TYPES["std_msgs/msg/MultiArrayDimension"]
MultiArrayLayout: Any = MESSAGE_TYPES["std_msgs/msg/MultiArrayLayout"]
Float64MultiArray: Any = MESSAGE_TYPES["std_msgs/msg/Float64MultiArray"]
JointState: Any = MESSAGE_TYPES["sensor_msgs/msg/JointState"]
KeyValue: Any = MESSAGE_TYPES["diagnostic_msgs/msg/KeyValue"]
DiagnosticStatus: Any = MESSAGE_TYPES["diagnostic_msgs/msg/DiagnosticStatus"]
DiagnosticArray: Any = MESSAGE_TYPES["diagnostic_msgs/msg/DiagnosticArray"]
Clock: Any = MESSAGE_TYPES["rosgraph_msgs/msg/Clock"]


def time_from_ns(t_ns: int) -> Any:
    """Time for integer nanoseconds ``t_ns`` (floor division, nanosec in [0, 1e9))."""
    sec, nanosec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(t: Any) -> int:
    """Integer nanoseconds ``sec * 1e9 + nanosec`` of a Time."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type`` (other forms unchanged)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return type_name


def is_known(type_name: str) -> bool:
    """True if this module can (de)serialise ``type_name``."""
    return normalize_type_name(type_name) in MESSAGE_TYPES


def type_name_of(msg: object) -> str:
    """ROS type name of a message instance of this module."""
    name = getattr(type(msg), "__msgtype__", None)
    if name not in MESSAGE_TYPES or MESSAGE_TYPES[name] is not type(msg):
        raise CdrError(f"not a cdr.py message: {type(msg).__name__}")
    return str(name)


def serialize(msg: object) -> bytes:
    """CDR bytes (header + payload, zero gaps, no trailing padding) of a message."""
    type_name = type_name_of(msg)
    try:
        return bytes(TYPESTORE.serialize_cdr(msg, type_name, little_endian=True))
    except (SerdeError, struct.error, TypeError, ValueError, AttributeError) as exc:
        raise CdrError(f"cannot serialise {type(msg).__name__}: {exc}") from exc


def _payload(type_name: str, data: bytes | bytearray | memoryview) -> tuple[str, bytes]:
    """Canonical type name and ``data`` as bytes, checked for a known type and header."""
    name = normalize_type_name(type_name)
    if name not in MESSAGE_TYPES:
        raise CdrError(f"unknown message type {type_name!r}")
    if len(data) < 4:
        raise CdrError("CDR data shorter than the encapsulation header")
    if not isinstance(data, bytes):
        data = bytes(data)
    if data[:2] != b"\x00\x01":
        raise CdrError(f"unsupported CDR encapsulation {data[:4].hex()} (need little endian)")
    return name, data


def deserialize_prefix(type_name: str, data: bytes | bytearray | memoryview) -> tuple[Any, int]:
    """Decode ``type_name`` from the start of ``data``; returns (message, end offset).

    The end offset counts the encapsulation header, so ``data[:end]`` is the exact encoding
    and anything after it is padding or garbage.
    """
    name, data = _payload(type_name, data)
    msgdef = TYPESTORE.get_msgdef(name)
    try:
        msg, end = msgdef.deserialize_cdr_le(memoryview(data)[4:], 0, msgdef.cls, TYPESTORE)
    except (SerdeError, struct.error, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        raise CdrError(f"invalid CDR data for {type_name}: {exc}") from exc
    return msg, end + 4


def deserialize(
    type_name: str, data: bytes | bytearray | memoryview, *, strict: bool = False
) -> Any:
    """Decode CDR ``data`` of ``type_name`` into its message class.

    Trailing bytes after the last field are rejected when ``strict``, else up to
    :data:`MAX_TRAILING_PADDING` of them are accepted as padding.
    """
    msg, end = deserialize_prefix(type_name, data)
    extra = len(data) - end
    if extra > (0 if strict else MAX_TRAILING_PADDING):
        raise CdrError(f"CDR size mismatch for {type_name}: {extra} bytes after the message")
    return msg


def schema_decoder(type_name: str, definition: str) -> Callable[[bytes], Any]:
    """A decoder of ``type_name`` from the ros2msg ``definition`` a bag's schema holds, for a
    type this module does not carry (the recorded ``JointTrajectory`` input): rosbags parses
    the definition; the decoder raises :class:`CdrError` for bytes that are not its CDR
    (little endian). A definition that does not parse raises :class:`CdrError`."""
    from rosbags.typesys import get_types_from_msg, get_typestore
    from rosbags.typesys.base import TypesysError

    name = normalize_type_name(type_name)
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(get_types_from_msg(definition, name))
    except (TypesysError, ValueError, KeyError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CdrError(f"schema of {type_name} does not parse: {first}") from exc
    if name not in store.types:
        raise CdrError(f"schema of {type_name} does not define it")
    msgdef = store.get_msgdef(name)

    def decode(data: bytes) -> Any:
        if len(data) < 4 or data[:2] != b"\x00\x01":
            raise CdrError(f"{type_name}: not little-endian CDR ({bytes(data[:4]).hex()})")
        try:  # (trailing padding after the last field is ignored, as a publisher adds it)
            return msgdef.deserialize_cdr_le(memoryview(data)[4:], 0, msgdef.cls, store)[0]
        except (SerdeError, struct.error, ValueError, IndexError) as exc:
            raise CdrError(f"invalid CDR data for {type_name}: {exc}") from exc

    return decode


def exact_size(type_name: str, data: bytes | bytearray | memoryview) -> int:
    """Length of the exact encoding at the start of ``data`` (so ``data[:n]`` strips any
    trailing padding); the data must decode (see :func:`deserialize_prefix`)."""
    return deserialize_prefix(type_name, data)[1]


# --------------------------------------------------------------------------- value spans
# The one hand-written walk of the layout, kept for speed: the analysis parses raw messages
# in blocks at the byte offsets it gives (rosbags has no such walk). On a 1-hour bag that
# runs at 8.0x bare mcap iteration; decoding every message with the typestore instead
# gives 1.6x (bench/bench_analysis.py, docs/architecture.md).

#: One encoded value: (field path, kind, start, end) with byte offsets into the whole
#: message (encapsulation header included). Kinds: a .msg primitive name (``byte``,
#: ``int32``, ``uint32``, ``float64``, ...) for one value, ``string`` (length word, bytes
#: and NUL), ``count`` (the uint32 element count of the sequence at ``path``) and
#: ``<primitive>[]`` (the packed values of the sequence of numbers at ``path``;
#: ``start == end`` when empty). Sequence elements are ``path[i]``.
Span = tuple[str, str, int, int]


def _span_string(data: bytes, pos: int, path: str, out: list[Span]) -> int:
    pos += -(pos - 4) % 4
    (n,) = struct.unpack_from("<I", data, pos)
    end = pos + 4 + n
    if n == 0 or end > len(data) or data[end - 1] != 0:
        raise CdrError("invalid CDR string (length or missing NUL)")
    out.append((path, "string", pos, end))
    return end


def _span_struct(type_name: str, data: bytes, pos: int, path: str, out: list[Span]) -> int:
    fields: list[tuple[str, Any]] = TYPESTORE.fielddefs[type_name][1]
    for fname, (node, arg) in fields:
        fpath = f"{path}.{fname}" if path else fname
        if node == Nodetype.NAME:
            pos = _span_struct(arg, data, pos, fpath, out)
        elif node == Nodetype.BASE and arg[0] == "string":
            pos = _span_string(data, pos, fpath, out)
        elif node == Nodetype.BASE:
            size = SIZEMAP[arg[0]]
            pos += -(pos - 4) % size
            if pos + size > len(data):
                raise CdrError("truncated CDR data")
            out.append((fpath, arg[0], pos, pos + size))
            pos += size
        elif node == Nodetype.SEQUENCE:
            (sub, subarg), _bound = arg
            pos += -(pos - 4) % 4
            (n,) = struct.unpack_from("<I", data, pos)
            out.append((fpath, "count", pos, pos + 4))
            pos += 4
            if sub == Nodetype.BASE and subarg[0] != "string":
                size = SIZEMAP[subarg[0]]
                if n:
                    pos += -(pos - 4) % size
                if pos + size * n > len(data):
                    raise CdrError("truncated CDR sequence")
                out.append((fpath, f"{subarg[0]}[]", pos, pos + size * n))
                pos += size * n
                continue
            if n > len(data) - pos:
                raise CdrError("CDR sequence count exceeds the data")
            for i in range(n):
                ipath = f"{fpath}[{i}]"
                if sub == Nodetype.NAME:
                    pos = _span_struct(subarg, data, pos, ipath, out)
                else:
                    pos = _span_string(data, pos, ipath, out)
        else:
            raise CdrError(f"cannot walk field {fpath} of {type_name} (fixed-size array)")
    return pos


def spans(type_name: str, data: bytes | bytearray | memoryview) -> tuple[list[Span], int]:
    """Where each value of the message at the start of ``data`` is encoded, in .msg order,
    and the end of its exact encoding (as :func:`exact_size`).

    Bytes in no span are alignment gaps (or trailing padding), which decoding ignores.
    Checks lengths and string NULs, not UTF-8: decode with :func:`deserialize` to validate.
    """
    name, data = _payload(type_name, data)
    out: list[Span] = []
    try:
        end = _span_struct(name, data, 4, "", out)
    except struct.error as exc:
        raise CdrError(f"truncated CDR data for {type_name}: {exc}") from exc
    return out, end


#: A joint pair, as :func:`read_joint_state` returns it.
Pair = tuple[float, float]
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_TWO_DOUBLES = struct.Struct("<2d")


def read_joint_state(data: bytes, names: tuple[bytes, bytes]) -> tuple[int, Pair, Pair] | None:
    """``(stamp_ns, q, q')`` of the usual JointState sample, else None (then decode it in
    full with :func:`deserialize_prefix`).

    The controller's raw-CDR fast path (``controller_node`` reads every input sample with
    it). The usual sample: little-endian CDR (the layout above) of a JointState whose names
    are exactly ``names`` (UTF-8 with the NUL, in order) with two positions and two
    velocities; only those fields are read. ``test/ros/test_controller_node.py`` checks it
    against the full decoder on random samples.
    """
    if len(data) < 16 or data[1] != 1:
        return None
    try:
        sec, nsec = _STAMP.unpack_from(data, 4)
        p = 16 + _U32.unpack_from(data, 12)[0]  # after header.frame_id
        p += -(p - 4) % 4
        if _U32.unpack_from(data, p)[0] != 2:
            return None
        p += 4
        for want in names:
            n = _U32.unpack_from(data, p)[0]
            if data[p + 4 : p + 4 + n] != want:
                return None
            p += 4 + n
            p += -(p - 4) % 4
        if _U32.unpack_from(data, p)[0] != 2:
            return None
        p += 4
        p += -(p - 4) % 8
        q = _TWO_DOUBLES.unpack_from(data, p)
        p += 16
        if _U32.unpack_from(data, p)[0] != 2:
            return None
        p += 4
        p += -(p - 4) % 8
        qd = _TWO_DOUBLES.unpack_from(data, p)
    except struct.error:
        return None
    return sec * 1_000_000_000 + nsec, q, qd
