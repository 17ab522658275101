"""The wire format of buffers between processes (docs/processes.md): a versioned header and the
runtime's values (runtime/values.py) encoded by type, arrays as raw bytes with their dtype and
shape. Exact: a decoded value equals the encoded one bit for bit (NaN payloads, -0.0, the numpy
scalar types and array memory order included), so a run split over processes computes what the
single process computes. Nothing received is executed: the decoder only builds numbers, strings,
arrays, tuples, records and segmentations, checks every length against what is left, and raises
:class:`WireError` (never anything else) on malformed, truncated or foreign bytes.

Layout, little-endian::

    message  = header value
    header   = "EASP" u16:version u8:kind u8:0 u64:sequence u64:instant i64:time_us u16:n utf8[n]:element
    value    = u8:tag payload   (the tags below)
    fragment = "EASF" u16:version u32:index u32:count bytes   (a message too large for one transport message)
"""
from __future__ import annotations

import hashlib
import hmac
import math
import struct
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import numpy as np

from .values import Record, Segments

MAGIC = b"EASP"
VERSION = 5
FRAGMENT_MAGIC = b"EASF"
#: the most bytes one transport message carries: Zenoh's low-latency transport has no
#: fragmentation of its own (a message must fit one batch of the link, its own headers included),
#: and a TCP link negotiates 49 152-byte batches (a 49 500-byte fragment was dropped on loopback,
#: the process holding the cameras lost at 0 s): well below it, for every link
FRAGMENT_BYTES = 32_000
#: the largest message reassembled from fragments (as Zenoh's own defragmentation buffer)
MAX_MESSAGE_BYTES = 1 << 30

#: message kinds
INIT, READY, STEP, RESULT, ERROR, FINISH, STATS, STEPS, RESULTS = 1, 2, 3, 4, 5, 6, 7, 8, 9
KINDS = {INIT: "init", READY: "ready", STEP: "step", RESULT: "result", ERROR: "error", FINISH: "finish",
         STATS: "stats", STEPS: "steps", RESULTS: "results"}

_HEADER = struct.Struct("<4sHBBQQqH")
_FRAGMENT = struct.Struct("<4sHII")

#: value tags
_NONE, _FALSE, _TRUE, _INT, _FLOAT, _STR, _ARRAY, _NPSCALAR, _TUPLE, _RECORD, _MAP, _SEGMENTS, _BYTES = range(13)

#: the array and scalar dtypes the format carries (little-endian), by their code on the wire
_DTYPES = ("|b1", "|i1", "|u1", "<i2", "<u2", "<i4", "<u4", "<i8", "<u8", "<f4", "<f8")
_DT = tuple(np.dtype(d) for d in _DTYPES)
_DTYPE_CODE = {d: i for i, d in enumerate(_DT)}
_MAX_DEPTH = 32
_MAX_NDIM = 8
_I64 = struct.Struct("<q")
_F64 = struct.Struct("<d")
_U32 = struct.Struct("<I")
_TAGGED_F64 = struct.Struct("<Bd")
_TAGGED_I64 = struct.Struct("<Bq")
_TAGGED_U32 = struct.Struct("<BI")
_ARRAY_HEAD = struct.Struct("<4B")
_SHAPES = tuple(struct.Struct(f"<{n}I") for n in range(_MAX_NDIM + 1))
#: the array dtypes carried as they are, by dtype (hashing a dtype is cheaper than converting it)
_CODE_OF = {d: i for i, d in enumerate(_DT)}
_BOOL = 0  # the code of |b1
#: encoded field names (u32 length + UTF-8), and decoded ones by their bytes: records repeat them
_KEYS: dict[str, bytes] = {}
_NAMES: dict[bytes, str] = {}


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


class LinkedInput(NamedTuple):
    """In a ``steps`` message: an input the process takes from the outputs it computed for step
    ``step`` of ``producer`` (its buffer ``output``), or none if not ``fresh`` (older than the
    input's age limit by then)."""

    input: str
    producer: str
    step: int
    output: str
    fresh: bool


class StepRequest(NamedTuple):
    """One item of a ``steps`` message's body: a step of ``element`` (its number ``step``)
    computing ``function`` from inputs ``x`` at ``now_us``, with the element's ``period`` (s),
    whether to keep the values it names, what is known of its inputs' times
    (:class:`~easpec.runtime.agent.InputTime` fields), and its :class:`LinkedInput` s."""

    element: str
    step: int
    function: str
    x: Any
    period: float
    named: bool
    now_us: int
    times: tuple
    links: tuple


class StepReply(NamedTuple):
    """One item of a ``results`` message's body: what a step of ``element`` wrote, the fallbacks
    it took (spec line -> count), the values it named (None: not asked), its compute time."""

    element: str
    outputs: dict
    memory: dict
    fallbacks: dict
    named: dict | None
    compute_us: int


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
    buf = bytes(data)
    size = len(buf)
    if size < _HEADER.size:
        raise WireError(f"{size} bytes: shorter than a header ({_HEADER.size})")
    magic, version, kind, _, seq, instant, time_us, n = _HEADER.unpack_from(buf, 0)
    if magic != MAGIC:
        raise WireError("not an easpec message (bad magic)")
    if version != VERSION:
        raise WireError(f"wire format version {version}, this process speaks {VERSION}")
    if kind not in KINDS:
        raise WireError(f"unknown message kind {kind}")
    pos = _HEADER.size
    if pos + n > size:
        raise WireError("truncated element name")
    try:
        element = buf[pos:pos + n].decode("utf-8")
        body, pos = _get(buf, pos + n, 0)
    except WireError:
        raise
    except (struct.error, UnicodeDecodeError, ValueError, TypeError, OverflowError, MemoryError,
            IndexError) as exc:
        raise WireError(f"malformed value: {exc}") from None
    if pos != size:
        raise WireError(f"{size - pos} bytes after the value")
    return Message(kind, seq, element, instant, time_us, body)


#: the length of a message's seal (HMAC-SHA256)
SEAL_BYTES = 32


class Seal:
    """Messages between the world and one process of a run, sealed with a key only the two
    hold (HMAC-SHA256 over the whole message, appended): a peer that does not hold it — another
    run, a foreign subscriber on the key space, anything on the link — can neither forge nor
    alter one; the sequence numbers inside, checked by both ends, refuse replays. It does not
    hide what a message says: a link across machines that must be private needs Zenoh's TLS."""

    __slots__ = ("_key",)

    def __init__(self, key: bytes) -> None:
        if len(key) < 16:
            raise ValueError("a seal's key has at least 16 bytes")
        self._key = bytes(key)

    def seal(self, data: bytes) -> bytes:
        return data + hmac.new(self._key, data, hashlib.sha256).digest()

    def open(self, data: bytes) -> bytes:
        """The message, if ``data`` is one sealed with this key; else :class:`WireError`."""
        body, tag = data[:-SEAL_BYTES], data[-SEAL_BYTES:]
        if len(data) <= SEAL_BYTES or not hmac.compare_digest(tag, hmac.new(self._key, body, hashlib.sha256).digest()):
            raise WireError("not sealed with this run's key (a foreign or altered message)")
        return body


def process_key(secret: bytes, process: str) -> bytes:
    """The key of one process of a run, from the run's secret: each process holds its own only
    (a process cannot speak for another)."""
    return hmac.new(secret, b"easpec process " + process.encode("utf-8"), hashlib.sha256).digest()


def fragments(data: bytes, limit: int = FRAGMENT_BYTES) -> list[bytes]:
    """``data`` as it goes on the transport: itself when it fits ``limit`` bytes, else pieces of
    it each behind a fragment header (index, count), to be published back to back by one
    publisher (Zenoh's reliable transport keeps their order) and joined by :class:`Reassembly`."""
    if len(data) <= limit:
        return [data]
    count = -(-len(data) // limit)
    return [_FRAGMENT.pack(FRAGMENT_MAGIC, VERSION, i, count) + data[i * limit:(i + 1) * limit]
            for i in range(count)]


class Reassembly:
    """The receiving end of :func:`fragments` on one subscription. :meth:`feed` gives back the
    bytes of a whole message — the last fragment's, joined, or bytes that are no fragment (a
    foreign publication in between is handed on and does not break the message being joined) —
    or None while a message is still incomplete. A fragment out of sequence, of another version
    or beyond :data:`MAX_MESSAGE_BYTES` drops the message being joined: :class:`WireError`."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._count = 0
        self._size = 0

    def feed(self, data: bytes) -> bytes | None:
        if data[:4] != FRAGMENT_MAGIC:
            return data
        if len(data) < _FRAGMENT.size:
            raise WireError(f"{len(data)} bytes: shorter than a fragment header")
        _, version, index, count = _FRAGMENT.unpack_from(data, 0)
        if version != VERSION:
            raise WireError(f"a fragment of wire format version {version}, this process speaks {VERSION}")
        parts, expected = self._parts, len(self._parts)
        if count < 2 or index >= count or (index != expected and index != 0) or (expected and index and count != self._count):
            self._drop()
            raise WireError(f"fragment {index} of {count} out of sequence (expected {expected})")
        broken = expected if index == 0 and expected else 0  # a new message before the last was whole
        if broken:
            self._drop()
            parts = self._parts
        self._size += len(data) - _FRAGMENT.size
        if self._size > MAX_MESSAGE_BYTES:
            self._drop()
            raise WireError(f"a fragmented message of more than {MAX_MESSAGE_BYTES} bytes")
        parts.append(data[_FRAGMENT.size:])
        self._count = count
        if broken:
            raise WireError(f"a fragmented message left after {broken} fragments")
        if index + 1 < count:
            return None
        self._drop()
        return b"".join(parts)

    def _drop(self) -> None:
        self._parts, self._count, self._size = [], 0, 0


#: the opaque types (``module:Class``) whose values the format carries: the others stay in their process
CARRIED_OPAQUE = frozenset({f"{Segments.__module__}:{Segments.__qualname__}"})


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
    t = type(v)
    if t is np.ndarray:
        _put_array(out, v)
    elif v is None:
        out.append(_NONE)
    elif t is float:
        out += _TAGGED_F64.pack(_FLOAT, v)
    elif t is Record or t is dict:
        _put_fields(out, _RECORD if t is Record else _MAP, vars(v) if t is Record else v, depth)
    elif t is bool:
        out.append(_TRUE if v else _FALSE)
    elif t is int:
        if not -2**63 <= v < 2**63:
            raise WireError(f"integer {v} does not fit 64 bits")
        out += _TAGGED_I64.pack(_INT, v)
    elif t is str:
        b = v.encode("utf-8")
        out += _TAGGED_U32.pack(_STR, len(b))
        out += b
    elif t is tuple:
        out += _TAGGED_U32.pack(_TUPLE, len(v))
        for item in v:
            _put(out, item, depth + 1)
    elif isinstance(v, (Record, dict)):  # a record computed on demand, a dict subclass
        _put_fields(out, _RECORD if isinstance(v, Record) else _MAP, v, depth)
    else:
        _put_other(out, v, t, depth)


def _put_fields(out: bytearray, tag: int, v: Mapping, depth: int) -> None:
    out += _TAGGED_U32.pack(tag, len(v))
    keys = _KEYS
    for k, item in v.items():
        b = keys.get(k) if type(k) is str else None
        if b is None:
            if type(k) is not str:
                raise WireError(f"field name {k!r} is not a string")
            b = _U32.pack(len(k.encode("utf-8"))) + k.encode("utf-8")
            if len(keys) < 4096:
                keys[k] = b
        out += b
        _put(out, item, depth + 1)


def _put_other(out: bytearray, v: Any, t: type, depth: int) -> None:
    """The rarer values: subclasses of the above, numpy scalars, segmentations, bytes."""
    if isinstance(v, tuple):
        out += _TAGGED_U32.pack(_TUPLE, len(v))
        for item in v:
            _put(out, item, depth + 1)
    elif isinstance(v, np.ndarray):
        _put_array(out, v)
    elif isinstance(v, np.generic):
        dt = _wire_dtype(v.dtype)
        out.append(_NPSCALAR)
        out.append(_DTYPE_CODE[dt])
        out += np.asarray(v, dtype=dt).tobytes()
    elif isinstance(v, Segments):
        out.append(_SEGMENTS)
        for a in (v.labels, v.stats, v.centroids):
            _put_array(out, a)
    elif t is bytes:
        out += _TAGGED_U32.pack(_BYTES, len(v))
        out += v
    else:
        raise WireError(f"a {t.__module__}.{t.__qualname__} does not cross processes "
                        "(opaque values stay in the process that owns them)")


def _wire_dtype(dt: np.dtype) -> np.dtype:
    le = dt.newbyteorder("<") if dt.byteorder == ">" else dt
    if le not in _DTYPE_CODE:
        raise WireError(f"arrays of {dt} are not carried")
    return le


def _put_array(out: bytearray, a: np.ndarray) -> None:
    dt = a.dtype
    code = _CODE_OF.get(dt)  # the common case: a little-endian dtype the format carries
    if code is None:
        dt = _wire_dtype(dt)
        code = _DTYPE_CODE[dt]
        a = a.astype(dt)
    ndim = a.ndim
    if ndim > _MAX_NDIM:
        raise WireError(f"an array of {ndim} dimensions")
    # the memory order is kept (a Fortran-ordered array stays one) so that what is computed
    # from the decoded value takes the same paths in numpy and BLAS
    fortran = ndim > 1 and _f_only(a)
    out += _ARRAY_HEAD.pack(_ARRAY, code, ndim, 1 if fortran else 0)
    out += _SHAPES[ndim].pack(*a.shape)
    out += a.tobytes(order="F" if fortran else "C")


def _need(buf: bytes, pos: int, n: int) -> None:
    if pos + n > len(buf):
        raise WireError(f"truncated: {n} bytes wanted at {pos}, {len(buf) - pos} left")


def _text(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)  # struct.error when truncated (a WireError in decode)
    pos += 4
    end = pos + n
    if end > len(buf):
        raise WireError(f"truncated: a text of {n} bytes at {pos}")
    return buf[pos:end].decode("utf-8"), end


def _dtype(code: int) -> np.dtype:
    if code >= len(_DT):
        raise WireError(f"unknown dtype code {code}")
    return _DT[code]


def _get_array(buf: bytes, pos: int) -> tuple[np.ndarray, int]:
    if pos + 3 > len(buf):
        raise WireError(f"truncated: an array header at {pos}")
    code, ndim, order = buf[pos], buf[pos + 1], buf[pos + 2]
    if code >= len(_DT):
        raise WireError(f"unknown dtype code {code}")
    if ndim > _MAX_NDIM or order > 1:
        raise WireError(f"bad array header (ndim {ndim}, order {order})")
    dt = _DT[code]
    pos += 3
    shape = _SHAPES[ndim].unpack_from(buf, pos)  # struct.error when truncated (a WireError in decode)
    pos += 4 * ndim
    count = shape[0] if ndim == 1 else math.prod(shape)
    end = pos + count * dt.itemsize
    if end > len(buf):  # checked against what is left before anything is allocated
        raise WireError(f"truncated: {count * dt.itemsize} bytes wanted at {pos}, {len(buf) - pos} left")
    # a copy of the bytes seen as the array: aligned, owning its memory, in the order it was sent
    if order:
        a = np.ndarray(shape, dt, buf, pos, order="F").copy(order="F")
    else:
        a = np.ndarray(shape, dt, buf, pos).copy()
    if code == _BOOL and count and a.view(np.uint8).max() > 1:
        raise WireError("a boolean array holds values other than 0 and 1")
    a.setflags(write=False)
    return a, end


def _get(buf: bytes, pos: int, depth: int) -> tuple[Any, int]:
    """The value at ``pos`` and the position after it; the commonest tags first (this runs for
    every value of every message)."""
    tag = buf[pos]  # IndexError when truncated (a WireError in decode)
    pos += 1
    if tag == _ARRAY:
        return _get_array(buf, pos)
    if tag == _FLOAT:
        return _F64.unpack_from(buf, pos)[0], pos + 8
    if tag == _STR:
        return _text(buf, pos)
    if tag == _NONE:
        return None, pos
    if tag == _RECORD or tag == _MAP:
        fields, pos = _get_fields(buf, pos, depth)
        return (Record.of(fields) if tag == _RECORD else fields), pos
    if tag == _INT:
        return _I64.unpack_from(buf, pos)[0], pos + 8
    if tag == _TUPLE:
        return _get_tuple(buf, pos, depth)
    if tag == _FALSE or tag == _TRUE:
        return tag == _TRUE, pos
    return _get_rare(tag, buf, pos)


def _get_fields(buf: bytes, pos: int, depth: int) -> tuple[dict[str, Any], int]:
    """A record's or map's fields (after its tag)."""
    (n,) = _U32.unpack_from(buf, pos)
    if n and depth >= _MAX_DEPTH:
        raise WireError("value nested too deeply")
    pos += 4
    size = len(buf)
    if n > size - pos:  # every field takes at least a byte
        raise WireError(f"truncated: a record of {n} fields")
    fields: dict[str, Any] = {}
    names = _NAMES
    depth += 1
    for _ in range(n):
        (length,) = _U32.unpack_from(buf, pos)
        end = pos + 4 + length
        if end > size:
            raise WireError(f"truncated: a text of {length} bytes at {pos + 4}")
        raw = buf[pos + 4:end]
        k = names.get(raw)
        if k is None:
            k = raw.decode("utf-8")
            if len(names) < 4096:
                names[raw] = k
        if k in fields:
            raise WireError(f"field {k!r} twice")
        t = buf[end]  # (the commonest field values without a call of their own)
        if t == _ARRAY:
            fields[k], pos = _get_array(buf, end + 1)
        elif t == _FLOAT:
            fields[k] = _F64.unpack_from(buf, end + 1)[0]
            pos = end + 9
        elif t == _NONE:
            fields[k] = None
            pos = end + 1
        else:
            fields[k], pos = _get(buf, end, depth)
    return fields, pos


def _get_tuple(buf: bytes, pos: int, depth: int) -> tuple[tuple, int]:
    """A tuple's items (after its tag)."""
    (n,) = _U32.unpack_from(buf, pos)  # struct.error when truncated (a WireError in decode)
    if n and depth >= _MAX_DEPTH:
        raise WireError("value nested too deeply")
    pos += 4
    if n > len(buf) - pos:  # every item takes at least a byte
        raise WireError(f"truncated: a tuple of {n} items")
    items = []
    depth += 1
    for _ in range(n):
        t = buf[pos]
        if t == _STR:
            item, pos = _text(buf, pos + 1)
        elif t == _INT:
            item = _I64.unpack_from(buf, pos + 1)[0]
            pos += 9
        else:
            item, pos = _get(buf, pos, depth)
        items.append(item)
    return tuple(items), pos


def _get_rare(tag: int, buf: bytes, pos: int) -> tuple[Any, int]:
    """The rarer values: NumPy scalars, segmentations, bytes."""
    if tag == _NPSCALAR:
        _need(buf, pos, 1)
        dt = _dtype(buf[pos])
        pos += 1
        _need(buf, pos, dt.itemsize)
        if dt.kind == "b" and buf[pos] > 1:
            raise WireError("a boolean holds a value other than 0 and 1")
        return np.frombuffer(buf, dtype=dt, count=1, offset=pos)[0], pos + dt.itemsize
    if tag == _SEGMENTS:
        arrays = []
        for _ in range(3):
            _need(buf, pos, 1)
            if buf[pos] != _ARRAY:
                raise WireError("a segmentation holds something other than arrays")
            a, pos = _get_array(buf, pos + 1)
            arrays.append(a)
        return Segments(*arrays), pos
    if tag == _BYTES:
        _need(buf, pos, 4)
        (n,) = _U32.unpack_from(buf, pos)
        pos += 4
        _need(buf, pos, n)
        return buf[pos:pos + n], pos + n
    raise WireError(f"unknown value tag {tag}")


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
