"""Runtime representations of the specification language's value types.

Every value that crosses a buffer is a plain, immutable-by-convention Python or
NumPy object; this module fixes which one stands for which type so that
operations written by different people agree:

* ``T[A <- B]`` (pose of frame B in frame A): ``numpy.ndarray`` float64, shape (4, 4), homogeneous.
* ``P[A <- B]`` (position of B's origin in A, orientation undetermined): float64, shape (3,).
* ``vector[n]``: float64, shape (n,);  ``matrix[n, m]``: float64, shape (n, m).
* ``image[h, w, 3]``: uint8, shape (h, w, 3), RGB;  ``binary[h, w]``: uint8, shape (h, w), 0 or 255.
* the vision library's ``Segments`` (``opaque "easpec.runtime.values:Segments"``): :class:`Segments`;
  its ``Features`` (``matrix[?, 12]``): float64, shape (n, FEATURE_LENGTH), one row per segment.
* ``optional[X]``: an X, or ``None`` for "no value" (e.g. no target in view).
* records: :class:`Record`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping

import numpy as np

#: Columns of a feature vector ${}^{C}F_s$: centre (cx, cy) in pixels, bounding width and
#: height in pixels, area in pixels, then the seven Hu moment invariants of the shape.
FEATURE_COLUMNS = ("cx", "cy", "width", "height", "area", "hu1", "hu2", "hu3", "hu4", "hu5", "hu6", "hu7")
FEATURE_LENGTH = len(FEATURE_COLUMNS)


@dataclass(frozen=True, eq=False)
class Segments:
    """Segmentation ${}^{C}S$ of a binary image into connected segments (background excluded).

    ``labels``: int32 (h, w), 0 = background, segment s has label s + 1.
    ``stats``: int32 (n, 5) rows (x, y, width, height, area) as cv2.connectedComponentsWithStats gives.
    ``centroids``: float64 (n, 2) rows (cx, cy).
    """

    labels: np.ndarray
    stats: np.ndarray
    centroids: np.ndarray

    def __len__(self) -> int:
        return int(self.stats.shape[0])


class _Method:
    """A method of :class:`Record` that no field can hide: a record's fields live in its instance
    dict (so that ``r.field`` is a plain attribute lookup, the cost generated code pays for every
    buffer and memory read), and a data descriptor on the class comes before the instance dict."""

    __slots__ = ("fn",)

    def __init__(self, fn: Callable) -> None:
        self.fn = fn

    def __get__(self, obj: Any, cls: Any = None) -> Any:
        return self.fn if obj is None else self.fn.__get__(obj, cls)

    def __set__(self, obj: Any, value: Any) -> None:
        raise AttributeError("records are immutable")


class Record(Mapping[str, Any]):
    """An immutable record value: named fields, read with ``r["field"]`` or ``r.field``."""

    __slots__ = ("__dict__",)

    def __init__(self, fields: Mapping[str, Any] | None = None, /, **kw: Any) -> None:
        data = dict(fields or {})
        data.update(kw)
        object.__setattr__(self, "__dict__", data)

    @classmethod
    def of(cls, fields: dict[str, Any]) -> Record:
        """A record of the dict ``fields`` itself, not a copy (the caller gives it up)."""
        r = object.__new__(cls)
        object.__setattr__(r, "__dict__", fields)
        return r

    @property
    def _fields(self) -> dict[str, Any]:
        return self.__dict__

    def __getitem__(self, key: str) -> Any:
        return self.__dict__[key]

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("records are immutable")

    def __delattr__(self, key: str) -> None:
        raise AttributeError("records are immutable")

    def __iter__(self) -> Iterator[str]:
        return iter(self.__dict__)

    def __len__(self) -> int:
        return len(self.__dict__)

    def __reduce__(self):
        return Record, (dict(self._fields),)

    def _replace(self, **changes: Any) -> Record:
        data = dict(self._fields)
        data.update(changes)
        return Record(data)

    # the views of the fields' dict itself (read-only): Mapping's generic ones look every field
    # up again through __getitem__, and the runtime walks records at every step
    def _get(self, key: str, default: Any = None) -> Any:
        return self._fields.get(key, default)

    def _keys(self):
        return self._fields.keys()

    def _items(self):
        return self._fields.items()

    def _values(self):
        return self._fields.values()

    replace = _Method(_replace)
    get = _Method(_get)
    keys = _Method(_keys)
    items = _Method(_items)
    values = _Method(_values)

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self._fields.items())
        return f"Record({inner})"


class DeferredRecord(Record):
    """A record whose fields arrive later (a camera image rendered in another process while the
    simulation goes on): ``produce()`` gives them on first access, once. What it produces must be
    immutable (read-only arrays), so freezing the record need not wait for it. Pickled or
    copied, it is a plain :class:`Record`."""

    __slots__ = ("_produce",)

    def __init__(self, produce: Callable[[], Mapping[str, Any]]) -> None:
        object.__setattr__(self, "__dict__", {})
        object.__setattr__(self, "_produce", produce)

    @property
    def _fields(self) -> dict[str, Any]:
        produce = self._produce
        if produce is not None:
            self.__dict__.update(produce())
            object.__setattr__(self, "_produce", None)
        return self.__dict__

    def __getattr__(self, key: str) -> Any:  # only for a field not yet produced
        if key.startswith("__") or self._produce is None:
            raise AttributeError(key)
        try:
            return self._fields[key]
        except KeyError:
            raise AttributeError(key) from None

    def __getitem__(self, key: str) -> Any:
        return self._fields[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._fields)

    def __len__(self) -> int:
        return len(self._fields)
