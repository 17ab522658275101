"""Vision operations of the virtual receptor that locates a blue ball (paper, section 5.3).

The aggregation function ${}^{r,c}f_{1,1}$ is the chain::

    classify_colour -> segment -> describe_segments -> select_ball -> ball_position

plus two helpers that build the plane argument of :func:`ball_position`
(:func:`plane_in_camera`, :func:`no_plane`).  All functions are pure: they read only their
arguments (the specification passes every parameter explicitly) and never modify them.
Value conventions are those of :mod:`easpec.runtime.values`: images are RGB ``uint8``
(h, w, 3), binary images ``uint8`` (h, w) holding 0 or 255, features ``float64``
(n, FEATURE_LENGTH) with columns :data:`~easpec.runtime.values.FEATURE_COLUMNS`.
Camera frame C follows the OpenCV convention: x right, y down, z forward (optical axis).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from ..values import FEATURE_COLUMNS, FEATURE_LENGTH, Record, Segments

__all__ = [
    "classify_colour",
    "segment",
    "describe_segments",
    "select_ball",
    "ball_candidates",
    "select_ball_near",
    "ball_position",
    "plane_in_camera",
    "no_plane",
    "DISC_HU1",
    "MIN_DESCRIBED_AREA",
]

#: First Hu invariant of a filled disc, 1/(2*pi).  It is the smallest value any shape can have.
DISC_HU1 = 1.0 / (2.0 * math.pi)

#: Segments with fewer pixels than this are not described: their hu1..hu7 are NaN (cx, cy,
#: width, height, area are still filled in), so :func:`select_ball` never picks them.
MIN_DESCRIBED_AREA = 4

#: Structuring element of the speckle-removing opening in :func:`classify_colour`.
_OPENING_KERNEL = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))

#: Largest value of H, S, V in OpenCV's 8-bit HSV.
_HSV_TOP = (179, 255, 255)

#: select_ball decides among at most this many segments on Python floats (same rule, cheaper)
_FEW_SEGMENTS = 16

_COL = {name: i for i, name in enumerate(FEATURE_COLUMNS)}
_CX, _CY, _W, _H, _AREA, _HU1 = (_COL[k] for k in ("cx", "cy", "width", "height", "area", "hu1"))


# --------------------------------------------------------------------------------------------
# colour classification, segmentation, description, selection
# --------------------------------------------------------------------------------------------

def _hsv_bounds(hsv_low: np.ndarray, hsv_high: np.ndarray) -> tuple[list[int], list[int]]:
    low = np.asarray(hsv_low, dtype=np.float64).reshape(-1).tolist()
    high = np.asarray(hsv_high, dtype=np.float64).reshape(-1).tolist()
    if len(low) != 3 or len(high) != 3:
        raise ValueError(f"HSV bounds must be vectors of 3, got {len(low)} and {len(high)} values")
    if not all(math.isfinite(v) for v in low + high):
        raise ValueError("HSV bounds must be finite")
    # integer pixel values v with low <= v <= high  <=>  ceil(low) <= v <= floor(high)
    lo = [min(max(math.ceil(v), 0), top) for v, top in zip(low, _HSV_TOP)]
    hi = [min(max(math.floor(v), -1), top) for v, top in zip(high, _HSV_TOP)]
    return lo, hi


def classify_colour(image: np.ndarray, hsv_low: np.ndarray, hsv_high: np.ndarray) -> np.ndarray:
    """Colour classification ${}^{C}I_{RGB} \\to {}^{C}I_B$.

    ``image``: RGB uint8 (h, w, 3).  ``hsv_low``, ``hsv_high``: vectors of 3 (H, S, V) in
    OpenCV's 8-bit ranges (H 0..179, S and V 0..255); the bounds are inclusive and may be
    fractional (a pixel value v qualifies iff low <= v <= high).
    If ``hsv_low[0] > hsv_high[0]`` the hue range wraps around 180 (e.g. red: low H 170,
    high H 10 means H in [170, 179] or [0, 10]).  Any other empty range gives an empty image.

    Returns a binary uint8 image (h, w): 255 where the pixel's HSV lies in the box, else 0.
    The result is cleaned by a morphological **opening with a 3x3 cross**, which removes
    isolated pixels and one-pixel-wide lines (speckle noise) but leaves solid blobs such as
    a digitised disc of radius >= 2 px essentially unchanged.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (h, w, 3), got {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {img.dtype}")
    lo, hi = _hsv_bounds(hsv_low, hsv_high)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    if lo[0] > hi[0]:  # hue interval wraps around 180
        mask = cv2.inRange(hsv, (lo[0], lo[1], lo[2]), (179, hi[1], hi[2]))
        mask = cv2.bitwise_or(mask, cv2.inRange(hsv, (0, lo[1], lo[2]), (hi[0], hi[1], hi[2])))
    elif lo[1] > hi[1] or lo[2] > hi[2]:
        return np.zeros(img.shape[:2], np.uint8)
    else:
        mask = cv2.inRange(hsv, tuple(lo), tuple(hi))
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, _OPENING_KERNEL)


def segment(binary: np.ndarray) -> Segments:
    """Segmentation ${}^{C}I_B \\to {}^{C}S$: 8-connected segments of non-zero pixels.

    Background (zero pixels) is excluded: segment s (0-based) has label s + 1 in
    ``labels``; ``stats`` rows are (x, y, width, height, area), ``centroids`` rows (cx, cy),
    both as ``cv2.connectedComponentsWithStats`` computes them, background row removed.
    Accepts uint8 (any non-zero pixel is foreground) or bool images.
    """
    b = np.asarray(binary)
    if b.ndim != 2:
        raise ValueError(f"binary image must be (h, w), got {b.shape}")
    if b.dtype == np.bool_:
        b = b.view(np.uint8)
    elif b.dtype != np.uint8:
        b = (b != 0).view(np.uint8)
    b = np.ascontiguousarray(b)
    height, width = b.shape
    # Label only the bounding box of the foreground (a ball is a small part of the frame): the
    # labelling's cost is per pixel.  The box starts at even coordinates so that BBDT's 2x2
    # blocks, hence the order of the labels, are those of the whole image; labels, stats and
    # centroids are then shifted back (the same values as labelling the whole image).
    x, y, w, h = cv2.boundingRect(b)
    if w == 0 or h == 0:
        return Segments(labels=np.zeros((height, width), np.int32), stats=np.zeros((0, 5), np.int32),
                        centroids=np.zeros((0, 2), np.float64))
    x0, y0 = x & ~1, y & ~1
    # BBDT: as fast as the default (Spaghetti) when OpenCV runs multi-threaded, ~3x faster
    # with stats when it runs single-threaded.
    _, box_labels, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
        b[y0:y + h, x0:x + w], 8, cv2.CV_32S, cv2.CCL_BBDT)
    labels = np.zeros((height, width), np.int32)
    labels[y0:y + h, x0:x + w] = box_labels
    stats = np.array(stats[1:], dtype=np.int32)
    stats[:, cv2.CC_STAT_LEFT] += x0
    stats[:, cv2.CC_STAT_TOP] += y0
    centroids = np.array(centroids[1:], dtype=np.float64)
    centroids += (x0, y0)
    return Segments(labels=labels, stats=stats, centroids=centroids)


def describe_segments(image_segments: Segments) -> np.ndarray:
    """Feature vectors ${}^{C}F_s$ of all segments: float64 (n, FEATURE_LENGTH), n may be 0.

    Row s = (cx, cy, width, height, area, hu1, ..., hu7) of segment s: centroid and bounding
    box size in pixels, area in pixels, and the seven Hu moment invariants of the segment's
    shape (``cv2.moments`` on the segment's mask inside its bounding box, then
    ``cv2.HuMoments``).  Segments with area < :data:`MIN_DESCRIBED_AREA` are not described
    (too small for shape to mean anything, and skipping them saves time on noisy images):
    their hu columns are NaN.
    """
    stats = image_segments.stats
    n = len(image_segments)
    features = np.empty((n, FEATURE_LENGTH), dtype=np.float64)
    if n == 0:
        return features
    features[:, _CX:_CY + 1] = image_segments.centroids
    features[:, _W] = stats[:, cv2.CC_STAT_WIDTH]
    features[:, _H] = stats[:, cv2.CC_STAT_HEIGHT]
    features[:, _AREA] = stats[:, cv2.CC_STAT_AREA]
    features[:, _HU1:] = np.nan
    labels = image_segments.labels
    for s in np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= MIN_DESCRIBED_AREA).tolist():
        x, y, w, h = stats[s, :4].tolist()
        mask = (labels[y:y + h, x:x + w] == s + 1).view(np.uint8)
        features[s, _HU1:] = cv2.HuMoments(cv2.moments(mask, binaryImage=True)).ravel()
    return features


def select_ball(features: np.ndarray, min_area: float, max_aspect_deviation: float,
                max_hu1_deviation: float) -> np.ndarray | None:
    """Choose the segment whose features best match a ball; its row (vector of 12) or None.

    A row is a candidate iff all its values are finite and

    * ``area >= min_area``,
    * ``|width / height - 1| <= max_aspect_deviation`` (bounding box nearly square),
    * ``|hu1 - 1/(2 pi)| <= max_hu1_deviation`` (1/(2 pi) ~ 0.1592 is hu1 of a filled disc;
      a square has 1/6 ~ 0.1667, so a tolerance below ~0.005 rejects squares).

    Score: the candidate with the **largest area** wins (the ball is assumed to be the biggest
    round blue thing in view); ties are broken by the smaller hu1 deviation, then by the
    lower row index.  Returns a copy of the winning row, or None if no row qualifies.
    """
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != FEATURE_LENGTH:
        raise ValueError(f"features must be (n, {FEATURE_LENGTH}), got {f.shape}")
    if f.shape[0] == 0:
        return None
    if f.shape[0] <= _FEW_SEGMENTS:  # the usual case: the same rule on Python floats, cheaper
        best, best_key = None, None
        for i, row in enumerate(f.tolist()):
            area, w, h, hu1 = row[_AREA], row[_W], row[_H], row[_HU1]
            if not (all(math.isfinite(v) for v in row) and h > 0 and area >= min_area):
                continue
            hu1_dev = abs(hu1 - DISC_HU1)
            if abs(w / h - 1.0) <= max_aspect_deviation and hu1_dev <= max_hu1_deviation:
                key = (-area, hu1_dev, i)
                if best_key is None or key < best_key:
                    best, best_key = i, key
        return None if best is None else f[best].copy()
    area, w, h, hu1 = f[:, _AREA], f[:, _W], f[:, _H], f[:, _HU1]
    hu1_dev = np.abs(hu1 - DISC_HU1)
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect_dev = np.abs(w / h - 1.0)
    ok = (np.all(np.isfinite(f), axis=1) & (h > 0) & (area >= min_area)
          & (aspect_dev <= max_aspect_deviation) & (hu1_dev <= max_hu1_deviation))
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return None
    # lexsort: last key is primary -> largest area, then smallest hu1 deviation, then index
    best = idx[np.lexsort((idx, hu1_dev[idx], -area[idx]))[0]]
    return f[best].copy()


def ball_candidates(features: np.ndarray, K: np.ndarray, min_area: float, max_aspect_deviation: float,
                    max_hu1_deviation: float) -> Record | None:
    """Every segment that looks like the ball (the criteria of :func:`select_ball`), largest first,
    with the camera matrix they were seen through: a record (F: their rows, K), or none when no
    segment qualifies. What a receptor delivers when the control subsystem, which knows where the
    ball should be, chooses among them (:func:`select_ball_near`)."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != FEATURE_LENGTH:
        raise ValueError(f"features must be (n, {FEATURE_LENGTH}), got {f.shape}")
    keys = []
    for i, row in enumerate(f.tolist()):
        area, w, h, hu1 = row[_AREA], row[_W], row[_H], row[_HU1]
        if not (all(math.isfinite(v) for v in row) and h > 0 and area >= min_area):
            continue
        hu1_dev = abs(hu1 - DISC_HU1)
        if abs(w / h - 1.0) <= max_aspect_deviation and hu1_dev <= max_hu1_deviation:
            keys.append((-area, hu1_dev, i))
    if not keys:
        return None
    rows = f[[i for _, _, i in sorted(keys)]]
    return Record(F=rows, K=np.asarray(K, dtype=np.float64))


def select_ball_near(candidates: Record, prediction: np.ndarray | None, new: bool, gate: float) -> np.ndarray | None:
    """The ball among the candidates of :func:`ball_candidates`: with no ``prediction`` (not
    tracking) the largest, as :func:`select_ball`; once tracking, the candidate whose centre is
    nearest to where ``prediction`` (the ball's predicted position in camera frame C) projects
    through the candidates' K, if within ``gate`` pixels, else none: a larger blob elsewhere (a
    decoy) does not capture the tracker. ``new`` false (a value already used): none."""
    if not new:
        return None
    f = np.asarray(candidates["F"], dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != FEATURE_LENGTH:
        raise ValueError(f"candidates must be (n, {FEATURE_LENGTH}), got {f.shape}")
    Km = np.asarray(candidates["K"], dtype=np.float64)
    if f.shape[0] == 0 or Km.shape != (3, 3) or not np.isfinite(Km).all() \
            or Km[2, 0] != 0.0 or Km[2, 1] != 0.0 or Km[2, 2] == 0.0:
        return None  # nothing, or not a camera matrix (ball_position could not use it)
    if prediction is None:
        return f[0].copy()
    p = np.asarray(prediction, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        return None
    q = Km @ p
    if not q[2] > 0.0:
        return None
    d = np.hypot(f[:, _CX] - q[0] / q[2], f[:, _CY] - q[1] / q[2])
    best = int(np.argmin(d))
    return f[best].copy() if d[best] <= float(gate) else None


# --------------------------------------------------------------------------------------------
# position of the ball in the camera frame
# --------------------------------------------------------------------------------------------

def _solve_sin2_alpha(q: float, k: float, x0: float = 0.0) -> float:
    """x = sin^2(alpha) in (0, k) with  x sqrt(1 - x) / (k - x)^1.5 = q  (q > 0, 0 < k <= 1).

    This is the area (divided by pi) of the image, on the normalised image plane z = 1, of a
    cone of half-angle alpha whose axis makes angle theta (k = cos^2 theta) with the optical
    axis.  The left side increases strictly from 0 to infinity on (0, k): Newton's method on
    its logarithm, safeguarded by bisection.  ``x0``: a starting guess (ignored unless in (0, k)).
    """
    lo, hi = 0.0, k
    x = x0 if 0.0 < x0 < k else q * k ** 1.5 / (1.0 + q * math.sqrt(k))  # good for small x, in (0, k)
    lq = math.log(q)
    for _ in range(100):
        r = math.log(x) + 0.5 * math.log1p(-x) - 1.5 * math.log(k - x) - lq
        if r > 0.0:
            hi = x
        else:
            lo = x
        step = r / (1.0 / x - 0.5 / (1.0 - x) + 1.5 / (k - x))
        if abs(step) <= 1e-15 * x:
            return x
        x_new = x - step
        x = x_new if lo < x_new < hi else 0.5 * (lo + hi)
    return x


def _sphere_axis(feature: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Unit direction (3,) of the ray through the sphere centre, and sin(alpha) (alpha is the
    half-angle of the sphere's silhouette cone; 0 when the area is unknown or zero).

    A sphere's image under a pinhole camera is an ellipse whose centre is *not* the
    projection of the sphere centre when the sphere is off-axis (it is shifted outwards by
    O(alpha^2)).  With m the segment centroid on the normalised image plane, theta the angle
    between the optical axis and the ray to the centre, and alpha from the area:

    * centroid:  |m| = (tan(theta + alpha) + tan(theta - alpha)) / 2
                     = sin(2 theta) / (cos(2 theta) + cos(2 alpha)),
    * area:      A / (fx fy) = pi sin^2(alpha) cos(alpha) / (cos^2(theta) - sin^2(alpha))^1.5,

    solved jointly by a fixed-point iteration (the coupling is weak; it converges in a few
    steps).  The first relation has the closed form
    2 theta = atan|m| + asin(|m| cos(2 alpha) / sqrt(1 + |m|^2)).
    """
    Km = np.asarray(K, dtype=np.float64)
    f = np.asarray(feature, dtype=np.float64).reshape(-1)
    if Km.shape != (3, 3) or f.shape[0] < _AREA + 1:
        raise ValueError(f"K must be (3, 3) and feature a vector of {FEATURE_LENGTH}")
    cx, cy, area = float(f[_CX]), float(f[_CY]), float(f[_AREA])
    if not (np.all(np.isfinite(Km)) and math.isfinite(cx) and math.isfinite(cy) and math.isfinite(area)):
        return None
    if Km[2, 0] != 0.0 or Km[2, 1] != 0.0 or Km[2, 2] == 0.0:
        raise ValueError("K must have the form [[fx, s, cx], [a, fy, cy], [0, 0, k]] with k != 0")
    k22 = float(Km[2, 2])
    scale = k22 * k22
    if scale == 0.0:  # a k so small that k^2 underflows: a degenerate camera, no ray to trust
        return None
    det = abs(float(Km[0, 0] * Km[1, 1] - Km[0, 1] * Km[1, 0])) / scale  # pixels^2 per unit^2 on z = 1
    if det == 0.0 or not math.isfinite(det):
        return None
    ray = np.linalg.solve(Km, np.array([cx, cy, 1.0])).tolist()
    if not (all(math.isfinite(r) for r in ray) and ray[2] != 0.0):
        return None
    mx, my = ray[0] / ray[2], ray[1] / ray[2]
    rho = math.hypot(mx, my)
    beta = math.atan(rho)
    q = area / (math.pi * det) if area > 0.0 else 0.0  # silhouette area on plane z = 1, over pi
    theta, s = beta, 0.0
    if q > 0.0:
        x = 0.0
        c = rho / math.sqrt(1.0 + rho * rho)
        for _ in range(50):
            x = _solve_sin2_alpha(q, math.cos(theta) ** 2, x)
            theta_new = 0.5 * (beta + math.asin(c * (1.0 - 2.0 * x)))
            done = abs(theta_new - theta) <= 1e-12
            theta, s = theta_new, math.sqrt(x)
            if done:
                break
    if rho > 0.0:
        u = np.array([math.sin(theta) * mx / rho, math.sin(theta) * my / rho, math.cos(theta)])
    else:
        u = np.array([0.0, 0.0, 1.0])
    return u, s


def ball_position(feature: np.ndarray, K: np.ndarray, radius: float, plane: np.ndarray) -> np.ndarray | None:
    """Position (3,) of the ball centre in the camera frame C — the position part of
    ${}^{C}_{O}T_c$ (a sphere has no meaningful orientation).  None if it cannot be determined.

    ``feature``: the selected segment's feature row (cx, cy, ..., area, ...).
    ``K``: 3x3 camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] (pinhole, no distortion —
    undistort beforehand if needed); a last row other than (0, 0, k) raises ValueError.
    ``radius``: ball radius (metres, or whatever unit the result should have).
    ``plane``: (nx, ny, nz, d), the plane n . p = d in camera coordinates on which the ball
    **centre** lies (e.g. table top raised by the radius; see :func:`plane_in_camera`), or
    all zeros (:func:`no_plane`) when no such plane is known.

    Both methods use the ray from the camera centre through the sphere centre.  It is
    derived from the segment centroid with the exact perspective model of a sphere's
    silhouette (see :func:`_sphere_axis`): the ellipse centre is shifted outwards from the
    projected sphere centre by O(alpha^2); this correction matters for near, off-axis balls
    and vanishes for far ones.

    * Plane method (|n| > 0): the ray is intersected with the plane.  ``radius`` is unused.
      None if the ray is parallel to the plane or meets it behind the camera.
    * Size method (plane all zeros): the silhouette cone half-angle alpha follows from the
      segment area (equivalently the diameter sqrt(4 area / pi) in pixels) and the focal
      lengths, accounting for the off-axis elongation of the ellipse; the distance from the
      camera centre to the ball centre *along the ray* is radius / sin(alpha).
      None if area <= 0 or radius <= 0.

    Also None if any input used is non-finite.  Partly occluded or clipped balls (at the
    image border) give a too small area, hence a too large distance in the size method.
    """
    p = np.asarray(plane, dtype=np.float64).reshape(-1)
    if p.shape != (4,):
        raise ValueError(f"plane must be a vector of 4, got {p.shape}")
    if not np.all(np.isfinite(p)):
        return None
    axis = _sphere_axis(feature, K)
    if axis is None:
        return None
    u, sin_alpha = axis
    n = p[:3]
    n_norm = float(np.linalg.norm(n))
    if n_norm > 0.0:
        n_u = float(n @ u) / n_norm
        d = float(p[3]) / n_norm
        if abs(n_u) <= 1e-12:
            return None
        t = d / n_u
        if not (math.isfinite(t) and t > 0.0):
            return None
        return t * u
    r = float(radius)
    if not (math.isfinite(r) and r > 0.0 and sin_alpha > 0.0):
        return None
    return (r / sin_alpha) * u


def plane_in_camera(camera_pose: np.ndarray, height: float) -> np.ndarray:
    """The horizontal plane z_0 = ``height`` of the base frame 0, in camera coordinates.

    ``camera_pose``: ${}^{0}_{C}T$ = T[0 <- C] (4, 4), the pose of the camera in the base frame.
    Returns (nx, ny, nz, d) with |n| = 1 such that a point p given in C lies on the plane iff
    n . p = d.  With R, t the rotation and translation of the pose, a point p_0 = R p + t,
    so n = R^T e_z (the third row of R) and d = height - t_z.
    For the ball centre use height = table height + ball radius.
    """
    T = np.asarray(camera_pose, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"camera_pose must be (4, 4), got {T.shape}")
    h = float(height)
    if not (np.all(np.isfinite(T)) and math.isfinite(h)):
        raise ValueError("camera_pose and height must be finite")
    n = T[2, :3].copy()
    norm = float(np.linalg.norm(n))
    if norm == 0.0:
        raise ValueError("camera_pose has a degenerate rotation")
    return np.array([n[0] / norm, n[1] / norm, n[2] / norm, (h - T[2, 3]) / norm])


def no_plane() -> np.ndarray:
    """The plane argument meaning "no plane known": zeros(4); :func:`ball_position` then
    estimates the distance from the ball's apparent size."""
    return np.zeros(4)
