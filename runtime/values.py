"""Runtime representations of the specification language's value types.

Every value that crosses a buffer is a plain, immutable-by-convention Python or
NumPy object; this module fixes which one stands for which type so that
operations written by different people agree:

* ``T[A <- B]`` (pose of frame B in frame A): ``numpy.ndarray`` float64, shape (4, 4), homogeneous.
* ``P[A <- B]`` (position of B's origin in A, orientation undetermined): float64, shape (3,).
* ``vector[n]``: float64, shape (n,);  ``matrix[n, m]``: float64, shape (n, m).
* ``image[h, w, 3]``: uint8, shape (h, w, 3), RGB;  ``binary[h, w]``: uint8, shape (h, w), 0 or 255.
* ``segments``: :class:`Segments`;  ``features``: float64, shape (n, FEATURE_LENGTH), one row per segment.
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


class Record(Mapping[str, Any]):
    """An immutable record value: named fields, read with ``r["field"]`` or ``r.field``."""

    __slots__ = ("_fields",)

    def __init__(self, fields: Mapping[str, Any] | None = None, /, **kw: Any) -> None:
        data = dict(fields or {})
        data.update(kw)
        object.__setattr__(self, "_fields", data)

    @classmethod
    def of(cls, fields: dict[str, Any]) -> Record:
        """A record of the dict ``fields`` itself, not a copy (the caller gives it up)."""
        r = object.__new__(cls)
        object.__setattr__(r, "_fields", fields)
        return r

    def __getitem__(self, key: str) -> Any:
        return self._fields[key]

    def __getattr__(self, key: str) -> Any:
        try:
            return self._fields[key]
        except KeyError:
            raise AttributeError(key) from None

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("records are immutable")

    def __iter__(self) -> Iterator[str]:
        return iter(self._fields)

    def __len__(self) -> int:
        return len(self._fields)

    def replace(self, **changes: Any) -> "Record":
        data = dict(self._fields)
        data.update(changes)
        return Record(data)

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self._fields.items())
        return f"Record({inner})"


class DeferredRecord(Record):
    """A record whose fields arrive later (a camera image rendered in another process while the
    simulation goes on): ``produce()`` gives them on first access, once. What it produces must be
    immutable (read-only arrays), so freezing the record need not wait for it. Pickled or
    copied, it is a plain :class:`Record`."""

    __slots__ = ("_produce", "_value")

    def __init__(self, produce: Callable[[], Mapping[str, Any]]) -> None:
        object.__setattr__(self, "_produce", produce)
        object.__setattr__(self, "_value", None)

    @property
    def _fields(self) -> dict[str, Any]:
        value = self._value
        if value is None:
            value = dict(self._produce())
            object.__setattr__(self, "_value", value)
            object.__setattr__(self, "_produce", None)
        return value

    def __reduce__(self):
        return Record, (self._fields,)
