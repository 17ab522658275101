"""The wire format of buffers between processes (docs/processes.md): a versioned header and the
runtime's values (runtime/values.py) encoded by type, arrays as raw bytes with their dtype and
shape. Exact: a decoded value equals the encoded one bit for bit (NaN payloads, -0.0, the numpy
scalar types and array memory order included), so a run split over processes computes what the
single process computes. Nothing received is executed: the decoder only builds numbers, strings,
arrays, tuples, records and segmentations, checks every length against what is left, and raises
:class:`WireError` (never anything else) on malformed, truncated or foreign bytes.

Layout, little-endian::

    message = header value
    header  = "EASP" u16:version u8:kind u8:0 u64:sequence u64:instant i64:time_us u16:n utf8[n]:element
    value   = u8:tag payload   (the tags below)
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .values import Record, Segments

MAGIC = b"EASP"
VERSION = 1

#: message kinds
INIT, READY, STEP, RESULT, ERROR, FINISH, STATS = 1, 2, 3, 4, 5, 6, 7
KINDS = {INIT: "init", READY: "ready", STEP: "step", RESULT: "result", ERROR: "error", FINISH: "finish",
         STATS: "stats"}

_HEADER = struct.Struct("<4sHBBQQqH")

#: value tags
_NONE, _FALSE, _TRUE, _INT, _FLOAT, _STR, _ARRAY, _NPSCALAR, _TUPLE, _RECORD, _MAP, _SEGMENTS, _BYTES = range(13)

#: the array and scalar dtypes the format carries (little-endian), by their code on the wire
_DTYPES = ("|b1", "|i1", "|u1", "<i2", "<u2", "<i4", "<u4", "<i8", "<u8", "<f4", "<f8")
_DTYPE_CODE = {np.dtype(d): i for i, d in enumerate(_DTYPES)}
_MAX_DEPTH = 32
_MAX_NDIM = 8
_I64 = struct.Struct("<q")
_F64 = struct.Struct("<d")
_U32 = struct.Struct("<I")


class WireError(ValueError):
    """Bytes that are not a message of this format (foreign, malformed, truncated, another
    version), or a value the format does not carry (an opaque object: it stays in its process)."""


@dataclass(frozen=True)
class Message:
    kind: int
    sequence: int
    element: str
    instant: int = 0
    time_us: int = 0
    body: Any = None


def encode(message: Message) -> bytes:
    name = message.element.encode("utf-8")
    if len(name) > 0xFFFF:
        raise WireError("element name too long")
    out = bytearray(_HEADER.pack(MAGIC, VERSION, message.kind, 0, message.sequence, message.instant,
                                 message.time_us, len(name)))
    out += name
    _put(out, message.body, 0)
    return bytes(out)


def decode(data: bytes | bytearray | memoryview) -> Message:
    """The message in ``data``; :class:`WireError` if it is not one (any bytes at all)."""
    buf = memoryview(bytes(data))
    if len(buf) < _HEADER.size:
        raise WireError(f"{len(buf)} bytes: shorter than a header ({_HEADER.size})")
    magic, version, kind, _, seq, instant, time_us, n = _HEADER.unpack_from(buf, 0)
    if magic != MAGIC:
        raise WireError("not an easpec message (bad magic)")
    if version != VERSION:
        raise WireError(f"wire format version {version}, this process speaks {VERSION}")
    if kind not in KINDS:
        raise WireError(f"unknown message kind {kind}")
    pos = _HEADER.size
    if pos + n > len(buf):
        raise WireError("truncated element name")
    try:
        element = bytes(buf[pos:pos + n]).decode("utf-8")
        pos += n
        body, pos = _get(buf, pos, 0)
    except WireError:
        raise
    except (struct.error, UnicodeDecodeError, ValueError, TypeError, OverflowError, MemoryError) as exc:
        raise WireError(f"malformed value: {exc}") from None
    if pos != len(buf):
        raise WireError(f"{len(buf) - pos} bytes after the value")
    return Message(kind, seq, element, instant, time_us, body)


def encodable(value: Any) -> bool:
    """Whether ``value`` can cross a process boundary (opaque values cannot)."""
    try:
        _put(bytearray(), value, 0)
    except WireError:
        return False
    return True


# ---- values ----
def _put(out: bytearray, v: Any, depth: int) -> None:
    if depth > _MAX_DEPTH:
        raise WireError("value nested too deeply")
    if v is None:
        out.append(_NONE)
    elif v is True or v is False:
        out.append(_TRUE if v else _FALSE)
    elif type(v) is int:
        if not -2**63 <= v < 2**63:
            raise WireError(f"integer {v} does not fit 64 bits")
        out.append(_INT)
        out += _I64.pack(v)
    elif type(v) is float:
        out.append(_FLOAT)
        out += _F64.pack(v)
    elif type(v) is str:
        b = v.encode("utf-8")
        out.append(_STR)
        out += _U32.pack(len(b)) + b
    elif isinstance(v, np.ndarray):
        _put_array(out, v)
    elif isinstance(v, np.generic):
        dt = _wire_dtype(v.dtype)
        out.append(_NPSCALAR)
        out.append(_DTYPE_CODE[dt])
        out += np.asarray(v, dtype=dt).tobytes()
    elif isinstance(v, tuple):
        out.append(_TUPLE)
        out += _U32.pack(len(v))
        for item in v:
            _put(out, item, depth + 1)
    elif isinstance(v, Record) or isinstance(v, dict):
        out.append(_RECORD if isinstance(v, Record) else _MAP)
        out += _U32.pack(len(v))
        for k, item in v.items():
            if type(k) is not str:
                raise WireError(f"field name {k!r} is not a string")
            b = k.encode("utf-8")
            out += _U32.pack(len(b)) + b
            _put(out, item, depth + 1)
    elif isinstance(v, Segments):
        out.append(_SEGMENTS)
        for a in (v.labels, v.stats, v.centroids):
            _put_array(out, a)
    elif isinstance(v, bytes):
        out.append(_BYTES)
        out += _U32.pack(len(v)) + v
    else:
        raise WireError(f"a {type(v).__module__}.{type(v).__qualname__} does not cross processes "
                        "(opaque values stay in the process that owns them)")


def _wire_dtype(dt: np.dtype) -> np.dtype:
    le = dt.newbyteorder("<") if dt.byteorder == ">" else dt
    if le not in _DTYPE_CODE:
        raise WireError(f"arrays of {dt} are not carried")
    return le


def _put_array(out: bytearray, a: np.ndarray) -> None:
    dt = _wire_dtype(a.dtype)
    if a.ndim > _MAX_NDIM:
        raise WireError(f"an array of {a.ndim} dimensions")
    # the memory order is kept (a Fortran-ordered array stays one) so that what is computed
    # from the decoded value takes the same paths in numpy and BLAS
    fortran = _f_only(a)
    out.append(_ARRAY)
    out += bytes((_DTYPE_CODE[dt], a.ndim, 1 if fortran else 0))
    for s in a.shape:
        out += _U32.pack(s)
    out += np.asarray(a, dtype=dt).tobytes(order="F" if fortran else "C")


def _take(buf: memoryview, pos: int, n: int) -> tuple[memoryview, int]:
    if n < 0 or pos + n > len(buf):
        raise WireError(f"truncated: {n} bytes wanted at {pos}, {len(buf) - pos} left")
    return buf[pos:pos + n], pos + n


def _u32(buf: memoryview, pos: int) -> tuple[int, int]:
    b, pos = _take(buf, pos, 4)
    return _U32.unpack(b)[0], pos


def _text(buf: memoryview, pos: int) -> tuple[str, int]:
    n, pos = _u32(buf, pos)
    b, pos = _take(buf, pos, n)
    return bytes(b).decode("utf-8"), pos


def _dtype(buf: memoryview, pos: int) -> tuple[np.dtype, int]:
    b, pos = _take(buf, pos, 1)
    if b[0] >= len(_DTYPES):
        raise WireError(f"unknown dtype code {b[0]}")
    return np.dtype(_DTYPES[b[0]]), pos


def _get_array(buf: memoryview, pos: int) -> tuple[np.ndarray, int]:
    dt, pos = _dtype(buf, pos)
    b, pos = _take(buf, pos, 2)
    ndim, order = b[0], b[1]
    if ndim > _MAX_NDIM or order > 1:
        raise WireError(f"bad array header (ndim {ndim}, order {order})")
    shape = []
    for _ in range(ndim):
        s, pos = _u32(buf, pos)
        shape.append(s)
    count = math.prod(shape)
    raw, pos = _take(buf, pos, count * dt.itemsize)  # checked against what is left before copying
    a = np.frombuffer(raw, dtype=dt, count=count).copy()  # a copy: aligned, owning its memory
    a = a.reshape(shape, order="F" if order else "C")
    if dt == np.bool_ and a.view(np.uint8).max(initial=0) > 1:
        raise WireError("a boolean array holds values other than 0 and 1")
    a.setflags(write=False)
    return a, pos


def _get(buf: memoryview, pos: int, depth: int) -> tuple[Any, int]:
    if depth > _MAX_DEPTH:
        raise WireError("value nested too deeply")
    b, pos = _take(buf, pos, 1)
    tag = b[0]
    if tag == _NONE:
        return None, pos
    if tag == _FALSE or tag == _TRUE:
        return tag == _TRUE, pos
    if tag == _INT:
        b, pos = _take(buf, pos, 8)
        return _I64.unpack(b)[0], pos
    if tag == _FLOAT:
        b, pos = _take(buf, pos, 8)
        return _F64.unpack(b)[0], pos
    if tag == _STR:
        return _text(buf, pos)
    if tag == _ARRAY:
        return _get_array(buf, pos)
    if tag == _NPSCALAR:
        dt, pos = _dtype(buf, pos)
        b, pos = _take(buf, pos, dt.itemsize)
        if dt == np.bool_ and b[0] > 1:
            raise WireError("a boolean holds a value other than 0 and 1")
        return np.frombuffer(b, dtype=dt, count=1)[0], pos
    if tag == _TUPLE:
        n, pos = _u32(buf, pos)
        if n > len(buf) - pos:  # every item takes at least one byte
            raise WireError(f"truncated: a tuple of {n} items")
        items = []
        for _ in range(n):
            item, pos = _get(buf, pos, depth + 1)
            items.append(item)
        return tuple(items), pos
    if tag == _RECORD or tag == _MAP:
        n, pos = _u32(buf, pos)
        if n > len(buf) - pos:
            raise WireError(f"truncated: a record of {n} fields")
        fields: dict[str, Any] = {}
        for _ in range(n):
            k, pos = _text(buf, pos)
            if k in fields:
                raise WireError(f"field {k!r} twice")
            fields[k], pos = _get(buf, pos, depth + 1)
        return (Record(fields) if tag == _RECORD else fields), pos
    if tag == _SEGMENTS:
        labels, pos = _get_tagged_array(buf, pos)
        stats, pos = _get_tagged_array(buf, pos)
        centroids, pos = _get_tagged_array(buf, pos)
        return Segments(labels, stats, centroids), pos
    if tag == _BYTES:
        n, pos = _u32(buf, pos)
        b, pos = _take(buf, pos, n)
        return bytes(b), pos
    raise WireError(f"unknown value tag {tag}")


def _get_tagged_array(buf: memoryview, pos: int) -> tuple[np.ndarray, int]:
    b, pos = _take(buf, pos, 1)
    if b[0] != _ARRAY:
        raise WireError("a segmentation holds something other than arrays")
    return _get_array(buf, pos)


def same(a: Any, b: Any) -> bool:
    """Bit-for-bit equality of two values as the format carries them (type, dtype, shape,
    memory order and bytes; NaN equals the same NaN): what a round trip must preserve."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes() and _f_only(a) == _f_only(b)
    if isinstance(a, np.generic):
        return a.dtype == b.dtype and a.tobytes() == b.tobytes()
    if isinstance(a, float):
        return _F64.pack(a) == _F64.pack(b)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, Mapping):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, Segments):
        return all(same(x, y) for x, y in ((a.labels, b.labels), (a.stats, b.stats), (a.centroids, b.centroids)))
    return bool(a == b)


def _f_only(a: np.ndarray) -> bool:
    return a.ndim > 1 and a.flags.f_contiguous and not a.flags.c_contiguous
