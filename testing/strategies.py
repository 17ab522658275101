"""Hypothesis strategies for the values of the language's types, built from the runtime type
descriptors the generated modules declare every buffer and memory field with.

:func:`from_type` is the entry point: ``from_type(element.definition.inputs["c_x"])`` draws values
an input buffer may hold. Every value is finite; bounds are keyword arguments. Values are drawn the
way a producer would make them: transforms are proper rigid transforms (orthonormal rotation,
det +1), images are small synthetic pictures of a disc of any saturated colour on a background
(what a receptor looks for: the paper's a blue one, another a red one), the vision library's
Segments and Features (any ``matrix[?, 12]``) are what :mod:`easpec.runtime.ops.vision` computes
from such pictures, a kinematic model is one of those registered.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from easpec.runtime import value_types as vt
from easpec.runtime.values import FEATURE_LENGTH, Record

__all__ = [
    "REAL_BOUND", "TRANSLATION_BOUND", "OpaqueProviderError", "register_opaque", "from_type", "reals",
    "integers", "vectors", "matrices", "rotations", "transforms", "positions", "images", "binaries",
    "camera_frames", "segments", "features", "kinematic_models", "around",
]

#: largest magnitude of a drawn real (vector and matrix entries too), unless a bound is given
REAL_BOUND = 1e3
#: largest translation (m, per axis) of a drawn transform or position, unless a bound is given
TRANSLATION_BOUND = 5.0
#: sides (pixels) of drawn images whose size the type leaves open (``image[?, ?, 3]``)
IMAGE_SIDES = (16, 96)


class OpaqueProviderError(LookupError):
    """A value of an opaque type (a Python class the spec only names) was asked for and nothing
    provides one: register a provider with :func:`register_opaque`."""


# ---- scalars, vectors, matrices -----------------------------------------------------------
def reals(bound: float = REAL_BOUND, low: float | None = None, high: float | None = None) -> st.SearchStrategy:
    """Finite reals in [low, high] (default [-bound, bound])."""
    lo = -bound if low is None else low
    hi = bound if high is None else high
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def integers(bound: int = 10**6) -> st.SearchStrategy:
    return st.integers(-bound, bound)


def _shape(dims: tuple, sides: tuple[int, int] = (1, 8)) -> st.SearchStrategy:
    return st.tuples(*(st.just(d) if d is not None else st.integers(*sides) for d in dims))


def vectors(n: int | None, bound: float = REAL_BOUND) -> st.SearchStrategy:
    """float64 arrays of n finite entries (n None: any length 1..8)."""
    return matrices((n,), bound)


def matrices(dims: tuple, bound: float = REAL_BOUND) -> st.SearchStrategy:
    """float64 arrays of the given dimensions (None: any size 1..8), finite entries."""
    if all(d is not None for d in dims):
        return _float_arrays(tuple(dims), reals(bound))
    return _shape(dims).flatmap(lambda shape: _float_arrays(shape, reals(bound)))


def _float_arrays(shape: tuple, elements: st.SearchStrategy) -> st.SearchStrategy:
    """float64 arrays of ``shape``; small ones as a tuple of floats (several times cheaper to draw
    than hypothesis.extra.numpy.arrays, which pays off for the many 3- and 6-vectors of a snapshot)."""
    size = int(np.prod(shape))
    if size > 64:
        return hnp.arrays(np.float64, shape, elements=elements)
    return st.tuples(*([elements] * size)).map(lambda v: np.array(v, dtype=np.float64).reshape(shape))


# ---- rigid motions ------------------------------------------------------------------------
def rotations(max_angle: float | None = None) -> st.SearchStrategy:
    """Proper rotation matrices (3, 3): orthonormal, det +1; at most ``max_angle`` rad when given."""
    # the axis by its spherical angles: every axis, nothing drawn in vain (no filter)
    return st.builds(_axis_angle, st.floats(0, np.pi), st.floats(0, 2 * np.pi),
                     st.floats(0, np.pi if max_angle is None else max_angle))


def _axis_angle(polar: float, azimuth: float, angle: float) -> np.ndarray:
    """Rodrigues' formula, then one orthonormalisation so that R R^T = I to rounding."""
    a = np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)])
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    r = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
    u, _, vt_ = np.linalg.svd(r)
    return u @ vt_


def transforms(translation_bound: float = TRANSLATION_BOUND, max_angle: float | None = None) -> st.SearchStrategy:
    """``T[A <- B]``: float64 (4, 4) proper rigid transforms, translation within the bound."""
    return st.builds(_pose, rotations(max_angle), vectors(3, translation_bound))


def _pose(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = t
    return out


def positions(bound: float = TRANSLATION_BOUND) -> st.SearchStrategy:
    """``P[A <- B]``: float64 (3,)."""
    return vectors(3, bound)


# ---- images and what vision makes of them -------------------------------------------------
@st.composite
def images(draw, height: int | None = None, width: int | None = None, disc: bool | None = None) -> np.ndarray:
    """RGB uint8 (h, w, 3): a background colour with noise and, unless ``disc`` is False, a disc
    of a saturated colour at a random place and size (it may be cut by the border); ``disc`` None:
    sometimes none."""
    return draw(_pictures(height, width, disc))[0]


#: the disc's colour: OpenCV's HSV (hue 0-180, wrapping), saturated and bright enough to be a
#: target, of any hue: a receptor looking for a red ball is given red discs as often as one looking
#: for the paper's blue one is given blue ones
DISC_SATURATION, DISC_VALUE = (110, 255), (90, 255)


def _disc_colour(draw) -> tuple[int, int, int]:
    import cv2  # (OpenCV's own HSV, as the receptors' classify_colour reads it)

    hsv = np.array([[[draw(st.integers(0, 179)), draw(st.integers(*DISC_SATURATION)),
                      draw(st.integers(*DISC_VALUE))]]], np.uint8)
    r, g, b = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].tolist()
    return r, g, b


@st.composite
def _pictures(draw, height: int | None = None, width: int | None = None,
              disc: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """An image (as :func:`images`) and the mask of its disc's pixels (bool; all False: none)."""
    h = height if height is not None else draw(st.integers(*IMAGE_SIDES))
    w = width if width is not None else draw(st.integers(*IMAGE_SIDES))
    background = draw(st.tuples(*(st.integers(0, 255) for _ in range(3))))
    noise = draw(st.integers(0, 24))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    img = np.empty((h, w, 3), np.int16)
    img[:] = background
    if noise:
        img += rng.integers(-noise, noise + 1, size=img.shape, dtype=np.int16)
    mask = np.zeros((h, w), bool)
    if disc if disc is not None else draw(st.integers(0, 3)) > 0:  # a disc three times in four
        cx, cy = draw(st.floats(-0.1 * w, 1.1 * w)), draw(st.floats(-0.1 * h, 1.1 * h))
        radius = draw(st.floats(1.0, max(1.5, 0.45 * min(h, w))))
        yy, xx = np.mgrid[0:h, 0:w]
        mask = (xx - cx) ** 2 + (yy - cy) ** 2 <= radius ** 2
        img[mask] = _disc_colour(draw)
    return np.clip(img, 0, 255).astype(np.uint8), mask


def binaries(height: int | None = None, width: int | None = None) -> st.SearchStrategy:
    """``binary[h, w]``: uint8 0/255, a disc (or nothing) on a blank background."""
    return _pictures(height, width).map(lambda picture: np.where(picture[1], 255, 0).astype(np.uint8))


def segments() -> st.SearchStrategy:
    """``Segments`` (the vision library's opaque type): the segmentation of a drawn binary image
    (runtime/ops/vision.segment)."""
    from easpec.runtime.ops import vision

    return binaries().map(vision.segment)


def features() -> st.SearchStrategy:
    """``Features`` (the vision library's ``matrix[?, 12]``): the feature rows of a drawn
    segmentation (vision.describe_segments)."""
    from easpec.runtime.ops import vision

    return segments().map(vision.describe_segments)


@st.composite
def camera_frames(draw, height: int | None = None, width: int | None = None) -> Record:
    """A camera's reading, record {image, K}: a drawn image and pinhole intrinsics that fit it
    (focal length 0.5 to 2 image widths, principal point near the centre)."""
    img = draw(images(height, width))
    h, w = img.shape[:2]
    f = draw(st.floats(0.5 * w, 2.0 * w))
    k = np.array([[f, 0.0, w / 2 + draw(st.floats(-2, 2))], [0.0, f, h / 2 + draw(st.floats(-2, 2))],
                  [0.0, 0.0, 1.0]])
    return Record(image=img, K=k)


_FEATURES = vt.Array("matrix", (None, FEATURE_LENGTH))


def _is_camera_frame(rtype: vt.RecordType) -> bool:
    fields = dict(rtype.fields)
    return set(fields) == {"image", "K"} and isinstance(fields["image"], vt.Array) and \
        fields["image"].kind == "image" and fields["K"] == vt.Array("matrix", (3, 3))


# ---- opaque values ------------------------------------------------------------------------
_KINEMATIC_MODEL = "easpec.runtime.ops.kinematics:KinematicModel"
_SEGMENTS = "easpec.runtime.values:Segments"  # the vision library's Segments

#: opaque type path -> function returning a strategy (called when a value is drawn)
_OPAQUE: dict[str, Callable[[], st.SearchStrategy]] = {}


def register_opaque(path: str, provider: Callable[[], st.SearchStrategy]) -> None:
    """Make ``from_type(OpaqueType(path))`` draw from ``provider()`` (e.g. a lab's own model class)."""
    _OPAQUE[path] = provider


def kinematic_models() -> st.SearchStrategy:
    """One of the registered kinematic models (the world's [kinematics] entries register them)."""
    from easpec.runtime.ops import kinematics

    names = kinematics.kinematic_model_names()
    if not names:
        raise OpaqueProviderError(
            "a kinematic model is needed and none is registered: register the world's models "
            "(easpec.testing.register_world_kinematics(), or runtime.ops.kinematics.register_kinematic_model)")
    return st.sampled_from(names).map(kinematics.load_kinematic_model)


register_opaque(_KINEMATIC_MODEL, kinematic_models)
register_opaque(_SEGMENTS, segments)


# ---- from a type descriptor ---------------------------------------------------------------
def from_type(rtype: vt.RuntimeType, *, bound: float = REAL_BOUND,
              translation_bound: float = TRANSLATION_BOUND, none_sometimes: bool = True) -> st.SearchStrategy:
    """A strategy for the values of ``rtype`` (one of easpec.runtime.value_types' descriptors)."""

    def of(t: vt.RuntimeType) -> st.SearchStrategy:
        return from_type(t, bound=bound, translation_bound=translation_bound, none_sometimes=none_sometimes)

    if isinstance(rtype, vt.Scalar):
        return {"real": reals(bound), "int": integers(), "bool": st.booleans(), "string": st.text(max_size=16)}[rtype.name]
    if isinstance(rtype, vt.Array):
        if rtype == _FEATURES:  # the vision library's Features: what it makes of a drawn picture
            return features()
        if rtype.kind in ("vector", "matrix"):
            return matrices(rtype.dims, bound)
        if rtype.kind == "image":
            if len(rtype.dims) != 3 or rtype.dims[2] not in (None, 3):
                raise ValueError(f"cannot draw {rtype}: images are (h, w, 3)")
            return images(rtype.dims[0], rtype.dims[1])
        return binaries(*rtype.dims)
    if isinstance(rtype, vt.TransformType):
        return transforms(translation_bound)
    if isinstance(rtype, (vt.PositionType, vt.FreeVectorType)):
        return positions(translation_bound)
    if isinstance(rtype, vt.OptionalType):
        inner = of(rtype.inner)
        return st.one_of(st.none(), inner) if none_sometimes else inner
    if isinstance(rtype, vt.TrajectoryType):
        return st.lists(of(rtype.inner), min_size=1, max_size=6).map(tuple)
    if isinstance(rtype, vt.RecordType):
        if _is_camera_frame(rtype):
            image = dict(rtype.fields)["image"]
            return camera_frames(image.dims[0], image.dims[1])
        names = [k for k, _ in rtype.fields]
        return st.tuples(*(of(t) for _, t in rtype.fields)).map(lambda vs: Record(dict(zip(names, vs))))
    if isinstance(rtype, vt.OpaqueType):
        provider = _OPAQUE.get(rtype.path)
        if provider is None:
            raise OpaqueProviderError(f"no strategy for values of {rtype.path}: register one with "
                                      "easpec.testing.register_opaque(path, provider)")
        return st.deferred(provider)
    if isinstance(rtype, vt.AnyType):
        return st.one_of(st.none(), reals(bound), vectors(None, bound))
    raise TypeError(f"no strategy for {rtype!r}")


def around(rtype: vt.RuntimeType, value: Any, *, scale: float = 0.2) -> st.SearchStrategy:
    """Values of ``rtype`` near ``value`` (a spec's initial value): reals and vector entries within
    ``scale`` of their magnitude (so keeping their sign; zero within ``scale`` / 100), transforms moved by a small rigid motion (5 cm, 0.1 rad), ints
    within 3, optionals sometimes none (a none initial value: sometimes a value of the inner type),
    opaque values, images and segments kept as they are."""
    if value is None:
        return from_type(rtype) if not isinstance(rtype, vt.OptionalType) else st.one_of(st.none(), from_type(rtype.inner))
    if isinstance(rtype, vt.OptionalType):
        return st.one_of(st.none(), around(rtype.inner, value, scale=scale))
    if isinstance(rtype, vt.Scalar):
        if rtype.name == "real":
            width = scale * (abs(float(value)) or 0.01)  # a positive gain or bound stays positive
            return st.floats(float(value) - width, float(value) + width)
        if rtype.name == "int":
            return st.integers(int(value) - 3, int(value) + 3)
        return st.just(value) if rtype.name == "string" else st.booleans()
    if isinstance(rtype, vt.Array) and rtype.kind in ("vector", "matrix"):
        v = np.asarray(value, dtype=np.float64)
        widths = scale * np.where(v == 0, 0.01, np.abs(v))
        return _float_arrays(v.shape, st.floats(-1, 1)).map(lambda n: v + n * widths)
    if isinstance(rtype, vt.TransformType):
        nudge = transforms(translation_bound=0.05, max_angle=0.1)
        return nudge.map(lambda d: np.asarray(value) @ d)
    if isinstance(rtype, (vt.PositionType, vt.FreeVectorType)):
        return vectors(3, 0.05).map(lambda d: np.asarray(value, dtype=np.float64) + d)
    if isinstance(rtype, vt.TrajectoryType):
        return st.tuples(*(around(rtype.inner, v, scale=scale) for v in value))
    if isinstance(rtype, vt.RecordType):
        names = [k for k, _ in rtype.fields]
        parts = [around(t, value[k], scale=scale) for k, t in rtype.fields]
        return st.tuples(*parts).map(lambda vs: Record(dict(zip(names, vs))))
    return st.just(value)  # opaque values, images, segments: the initial value itself


def fields(types: Mapping[str, vt.RuntimeType], initial: Mapping[str, Any] | None = None,
           **kw: Any) -> st.SearchStrategy:
    """A dict slot -> value for a table of types (buffers or memory): each drawn with
    :func:`from_type`, or :func:`around` its value in ``initial`` when given."""
    names = list(types)
    parts = [around(types[k], initial[k]) if initial is not None and k in initial else from_type(types[k], **kw)
             for k in names]
    return st.tuples(*parts).map(lambda vs: dict(zip(names, vs)))
