"""Tests of runtime/ops/vision.py: the blue-ball virtual receptor chain (paper, section 5.3).

Images are synthesised with cv2 (textured grey background, blue disc, blue square decoy, noise);
the sphere is rendered exactly (a pixel belongs to the ball iff the ray through its centre hits
the sphere), so ball_position is checked against the true 3D centre.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from easpec.runtime.ops import vision as v
from easpec.runtime.values import FEATURE_COLUMNS, FEATURE_LENGTH, Segments

BLUE = (30, 60, 200)  # RGB; HSV ~ (114, 217, 200)
HSV_LOW = np.array([100.0, 120.0, 60.0])
HSV_HIGH = np.array([130.0, 255.0, 255.0])
K640 = np.array([[520.0, 0.0, 319.5], [0.0, 515.0, 239.5], [0.0, 0.0, 1.0]])
COL = {name: i for i, name in enumerate(FEATURE_COLUMNS)}
SELECT = dict(min_area=30.0, max_aspect_deviation=0.25, max_hu1_deviation=0.004)


# ------------------------------------------------------------------------------------- helpers

def background(h: int, w: int, seed: int = 0) -> np.ndarray:
    """Textured grey background: gradient + blotches + per-pixel noise, low saturation."""
    rng = np.random.default_rng(seed)
    grad = np.linspace(60, 190, w)[None, :] * np.ones((h, 1))
    blotch = cv2.GaussianBlur(rng.normal(0, 40, (h, w)), (0, 0), 6)
    grey = grad + blotch
    img = grey[..., None] + rng.normal(0, 6, (h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def paint(img: np.ndarray, mask: np.ndarray, colour=BLUE, noise: float = 8.0, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = img.copy()
    n = int(mask.sum())
    out[mask] = np.clip(np.array(colour, float) + rng.normal(0, noise, (n, 3)), 0, 255).astype(np.uint8)
    return out


def disc_mask(h, w, centre, r) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    cv2.circle(m, centre, r, 255, -1)
    return m > 0


def rect_mask(h, w, p0, p1) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    cv2.rectangle(m, p0, p1, 255, -1)
    return m > 0


def sphere_mask(centre, radius, K, shape) -> np.ndarray:
    """Exact silhouette: pixels whose centre ray (pixel (x, y) at coordinates x, y) hits the sphere."""
    h, w = shape
    xs, ys = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = np.stack([xs, ys, np.ones_like(xs)], -1) @ np.linalg.inv(K).T
    c = np.asarray(centre, float)
    dot = rays @ c
    return (dot > 0) & (dot * dot >= np.einsum("ijk,ijk->ij", rays, rays) * (c @ c - radius * radius))


def project(K, p):
    q = K @ p
    return q[:2] / q[2]


def chain(img):
    return v.select_ball(v.describe_segments(v.segment(v.classify_colour(img, HSV_LOW, HSV_HIGH))), **SELECT)


def rot(ax, ay, az):
    Rx = cv2.Rodrigues(np.array([ax, 0.0, 0.0]))[0]
    Ry = cv2.Rodrigues(np.array([0.0, ay, 0.0]))[0]
    Rz = cv2.Rodrigues(np.array([0.0, 0.0, az]))[0]
    return Rz @ Ry @ Rx


def pose(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


# Camera looking straight down from 1.2 m: x_C = x_0, y_C = -y_0, z_C = -z_0.
DOWN = np.diag([1.0, -1.0, -1.0])


# ------------------------------------------------------------------------ classify_colour

def test_classify_picks_blue_pixels():
    h, w = 240, 320
    disc = disc_mask(h, w, (120, 110), 40)
    img = paint(background(h, w), disc)
    img = paint(img, disc_mask(h, w, (250, 60), 25), colour=(200, 40, 30))   # red
    img = paint(img, disc_mask(h, w, (250, 180), 25), colour=(40, 180, 50))  # green
    b = v.classify_colour(img, HSV_LOW, HSV_HIGH)
    assert b.shape == (h, w) and b.dtype == np.uint8
    assert set(np.unique(b).tolist()) <= {0, 255}
    got = b > 0
    assert not (got & ~disc).any()                      # nothing outside the blue disc
    assert (disc & ~got).sum() <= 0.01 * disc.sum()     # (almost) all of it


def test_classify_opening_removes_speckle_keeps_blobs():
    h, w = 240, 320
    rng = np.random.default_rng(3)
    speckle = np.zeros((h, w), bool)
    speckle[rng.integers(0, h, 300), rng.integers(0, w, 300)] = True
    speckle[100:103, 10:300] = False
    line = np.zeros((h, w), bool)
    line[100, 10:300] = True                            # a one-pixel line
    disc = disc_mask(h, w, (200, 60), 12)
    img = paint(background(h, w), (speckle & ~disc) | line | disc)
    got = v.classify_colour(img, HSV_LOW, HSV_HIGH) > 0
    assert not (got & ~disc).any()
    assert (disc & ~got).sum() <= 4


def test_classify_bounds_are_inclusive_and_fractional():
    img = np.full((4, 4, 3), BLUE, np.uint8)
    h_, s_, v_ = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)[0, 0].astype(float)
    exact = np.array([h_, s_, v_])
    assert (v.classify_colour(img, exact, exact) == 255).all()
    assert (v.classify_colour(img, exact - 0.5, exact + 0.5) == 255).all()
    assert (v.classify_colour(img, exact + [0.5, 0, 0], exact + 5) == 0).all()
    assert (v.classify_colour(img, exact - 5, exact - [0, 0.5, 0]) == 0).all()
    assert (v.classify_colour(img, exact + 1, exact - 1) == 0).all()   # empty S/V range


def test_classify_hue_wraps_around():
    img = np.zeros((10, 20, 3), np.uint8)
    img[:, :5] = (220, 20, 30)    # H ~ 178
    img[:, 5:10] = (220, 30, 20)  # H ~ 1
    img[:, 10:15] = (30, 60, 200)  # blue
    img[:, 15:] = (30, 200, 60)   # green
    b = v.classify_colour(img, np.array([170.0, 100, 100]), np.array([10.0, 255, 255]))
    assert (b[:, :10] == 255).all() and (b[:, 10:] == 0).all()


def test_classify_rejects_bad_input():
    with pytest.raises(ValueError):
        v.classify_colour(np.zeros((5, 5), np.uint8), HSV_LOW, HSV_HIGH)
    with pytest.raises(ValueError):
        v.classify_colour(np.zeros((5, 5, 3), np.float32), HSV_LOW, HSV_HIGH)
    with pytest.raises(ValueError):
        v.classify_colour(np.zeros((5, 5, 3), np.uint8), np.array([1.0, 2.0]), HSV_HIGH)


# -------------------------------------------------------------------------------- segment

def test_segment_counts_separate_blobs_8_connected():
    b = np.zeros((60, 80), np.uint8)
    b[5:15, 5:15] = 255            # blob A
    b[15:25, 15:25] = 255          # touches A only diagonally -> same segment (8-connectivity)
    b[40:50, 5:30] = 255           # blob B
    b[30:55, 60:70] = 255          # blob C
    b[2, 78] = 255                 # single pixel D
    s = v.segment(b)
    assert isinstance(s, Segments) and len(s) == 4
    assert s.labels.dtype == np.int32 and s.labels.shape == b.shape
    assert s.stats.shape == (4, 5) and s.centroids.shape == (4, 2)
    assert (s.labels[b == 0] == 0).all() and (s.labels[b > 0] > 0).all()
    assert sorted(s.stats[:, 4].tolist()) == [1, 200, 250, 250]
    for i in range(4):             # row i describes label i + 1
        assert s.stats[i, 4] == (s.labels == i + 1).sum()
    assert len(v.segment(np.zeros((10, 10), np.uint8))) == 0
    assert len(v.segment(b > 0)) == 4   # bool input accepted


def test_segment_counts_blobs_in_classified_image():
    h, w = 240, 320
    m = disc_mask(h, w, (60, 60), 20) | disc_mask(h, w, (160, 60), 20) | rect_mask(h, w, (220, 150), (280, 210))
    s = v.segment(v.classify_colour(paint(background(h, w), m), HSV_LOW, HSV_HIGH))
    assert len(s) == 3


# ---------------------------------------------------------------------- describe_segments

def test_features_of_disc_match_drawn_circle():
    h, w = 240, 320
    cx, cy, r = 210, 130, 35
    img = paint(background(h, w), disc_mask(h, w, (cx, cy), r))
    f = v.describe_segments(v.segment(v.classify_colour(img, HSV_LOW, HSV_HIGH)))
    assert f.shape == (1, FEATURE_LENGTH) and f.dtype == np.float64
    row = f[0]
    assert abs(row[COL["cx"]] - cx) <= 1 and abs(row[COL["cy"]] - cy) <= 1
    assert abs(row[COL["width"]] - (2 * r + 1)) <= 1 and abs(row[COL["height"]] - (2 * r + 1)) <= 1
    assert abs(row[COL["area"]] - math.pi * r * r) <= 0.03 * math.pi * r * r
    assert abs(row[COL["hu1"]] - 1 / (2 * math.pi)) <= 2e-3
    assert np.all(np.abs(row[COL["hu2"]:]) < 1e-4)   # a disc is isotropic: higher invariants ~ 0


@pytest.mark.parametrize("r", [3, 6, 15, 60])
def test_hu1_of_disc_is_one_over_two_pi(r):
    b = disc_mask(200, 200, (100, 100), r).astype(np.uint8) * 255
    f = v.describe_segments(v.segment(b))
    assert abs(f[0, COL["hu1"]] - v.DISC_HU1) <= (3e-3 if r >= 6 else 1e-2)


def test_features_of_square_and_centres_of_several_blobs():
    b = np.zeros((100, 200), np.uint8)
    b[10:41, 20:51] = 255                      # 31x31 square centred (35, 25)
    b[60:71, 100:181] = 255                    # 81x11 bar centred (140, 65)
    f = v.describe_segments(v.segment(b))
    f = f[np.argsort(f[:, COL["cx"]])]
    assert np.allclose(f[:, [COL["cx"], COL["cy"]]], [[35, 25], [140, 65]])
    assert np.allclose(f[:, [COL["width"], COL["height"], COL["area"]]], [[31, 31, 961], [81, 11, 891]])
    assert abs(f[0, COL["hu1"]] - 1 / 6) < 2e-3
    assert f[1, COL["hu1"]] > 0.4              # elongated


def test_describe_empty_and_tiny():
    empty = v.describe_segments(v.segment(np.zeros((30, 30), np.uint8)))
    assert empty.shape == (0, FEATURE_LENGTH)
    b = np.zeros((30, 30), np.uint8)
    b[3, 3] = b[10, 10:13] = 255               # 1 px and 3 px: not described
    b[20:22, 20:22] = 255                      # 4 px: described
    f = v.describe_segments(v.segment(b))
    f = f[np.argsort(f[:, COL["area"]])]
    assert f.shape == (3, FEATURE_LENGTH)
    assert np.allclose(f[:, COL["area"]], [1, 3, 4])
    assert np.isnan(f[:2, COL["hu1"]:]).all() and np.isfinite(f[2]).all()
    assert v.select_ball(f, 0.0, np.inf, np.inf) is not None and v.select_ball(f[:2], 0.0, np.inf, np.inf) is None


# ---------------------------------------------------------------------------- select_ball

def test_select_ball_picks_circle_not_square():
    h, w = 240, 320
    circle = disc_mask(h, w, (90, 150), 22)
    square = rect_mask(h, w, (180, 40), (260, 120))        # bigger than the circle
    rng = np.random.default_rng(5)
    speckle = rng.random((h, w)) < 0.003
    img = paint(background(h, w), circle | square | speckle)
    ball = chain(img)
    assert ball is not None and ball.shape == (FEATURE_LENGTH,)
    assert abs(ball[COL["cx"]] - 90) <= 1 and abs(ball[COL["cy"]] - 150) <= 1


def test_select_ball_none_without_blue():
    h, w = 240, 320
    img = paint(background(h, w), disc_mask(h, w, (90, 150), 22), colour=(40, 180, 50))
    assert chain(img) is None
    assert v.select_ball(np.zeros((0, FEATURE_LENGTH)), **SELECT) is None


def test_select_ball_criteria_and_score():
    def row(cx, w, h, area, hu1):
        r = np.zeros(FEATURE_LENGTH)
        r[[COL["cx"], COL["width"], COL["height"], COL["area"], COL["hu1"]]] = cx, w, h, area, hu1
        return r
    d = v.DISC_HU1
    f = np.array([
        row(0, 20, 20, 300, d),            # small ball
        row(1, 40, 40, 1250, d + 0.001),   # big ball: the winner
        row(2, 60, 60, 3600, 1 / 6),       # square (hu1 too far)
        row(3, 80, 40, 2500, d),           # aspect too far
        row(4, 10, 10, 20, d),             # too small
        row(5, 50, 50, np.nan, d),         # not finite
    ])
    assert v.select_ball(f, **SELECT)[COL["cx"]] == 1
    assert v.select_ball(f[[0, 2, 3, 4, 5]], **SELECT)[COL["cx"]] == 0
    assert v.select_ball(f[[2, 3, 4, 5]], **SELECT) is None
    assert v.select_ball(f, 30.0, 1.0, 0.01)[COL["cx"]] == 2        # looser limits: largest wins
    out = v.select_ball(f, **SELECT)
    out[0] = 99                                                      # a copy, not a view
    assert f[1, 0] == 1


def test_select_ball_picks_larger_of_two_balls():
    h, w = 240, 320
    img = paint(background(h, w), disc_mask(h, w, (70, 70), 15) | disc_mask(h, w, (220, 150), 30))
    ball = chain(img)
    assert abs(ball[COL["cx"]] - 220) <= 1 and abs(ball[COL["cy"]] - 150) <= 1


# -------------------------------------------------------------------------- ball_position

def feature_of_sphere(centre, radius, K=K640, shape=(480, 640), seed=0):
    img = paint(background(*shape, seed=seed), sphere_mask(centre, radius, K, shape), seed=seed + 1)
    return chain(img)


@pytest.mark.parametrize("centre", [(0.0, 0.0, 0.25), (0.06, -0.04, 0.25), (-0.09, 0.07, 0.25), (0.15, 0.1, 0.4)])
def test_ball_position_recovers_rendered_sphere(centre):
    c = np.array(centre)
    R = 0.03
    f = feature_of_sphere(c, R)
    assert f is not None
    # plane through the centre: any orientation that the viewing ray crosses
    n = np.array([0.2, -0.9, 0.4]) / np.linalg.norm([0.2, -0.9, 0.4])
    p = v.ball_position(f, K640, R, np.r_[n, n @ c])
    assert p.shape == (3,) and np.linalg.norm(p - c) < 1e-3
    p = v.ball_position(f, K640, R, np.r_[2 * n, 2 * (n @ c)])     # n need not be unit
    assert np.linalg.norm(p - c) < 1e-3
    q = v.ball_position(f, K640, R, v.no_plane())
    assert np.linalg.norm(q - c) < 0.02 * c[2]                      # size method: < 2 % of depth
    assert abs(np.linalg.norm(q) - np.linalg.norm(c)) < 0.01 * np.linalg.norm(c)


def test_ball_position_from_drawn_circle_on_axis():
    # The brief's recipe: project the centre with K, draw a circle of the apparent radius.
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    c, R = np.array([0.0, 0.0, 0.25]), 0.02
    r_px = 500.0 * math.tan(math.asin(R / 0.25))                     # 40.1 px
    u, w = project(K, c)
    img = paint(background(480, 640), disc_mask(480, 640, (round(u), round(w)), round(r_px)))
    f = chain(img)
    assert np.linalg.norm(v.ball_position(f, K, R, np.array([0, 0, 1.0, 0.25])) - c) < 1e-3
    assert np.linalg.norm(v.ball_position(f, K, R, v.no_plane()) - c) < 0.03 * 0.25


def test_ball_position_off_axis_size_and_plane_use_sphere_geometry():
    # Off-axis and near: the ellipse centre is ~4.5 px away from the projected centre.
    c, R = np.array([0.09, 0.06, 0.22]), 0.03
    f = feature_of_sphere(c, R)
    assert np.linalg.norm(f[:2] - project(K640, c)) > 2.0
    assert np.linalg.norm(v.ball_position(f, K640, R, np.r_[0, 0, 1, c[2]]) - c) < 1e-3
    assert np.linalg.norm(v.ball_position(f, K640, R, v.no_plane()) - c) < 0.02 * c[2]


def test_ball_position_none_cases():
    f = np.zeros(FEATURE_LENGTH)
    f[[COL["cx"], COL["cy"], COL["width"], COL["height"], COL["area"], COL["hu1"]]] = 319.5, 239.5, 20, 20, 314, v.DISC_HU1
    assert v.ball_position(f, K640, 0.03, np.array([1.0, 0, 0, 0.5])) is None     # ray parallel to plane
    assert v.ball_position(f, K640, 0.03, np.array([0, 0, 1.0, -0.5])) is None    # plane behind camera
    assert v.ball_position(f, K640, 0.03, np.array([0, 0, np.nan, 0.5])) is None
    assert v.ball_position(f, K640, 0.0, v.no_plane()) is None                     # no radius
    assert v.ball_position(f, K640, np.nan, v.no_plane()) is None
    g = f.copy()
    g[COL["area"]] = 0
    assert v.ball_position(g, K640, 0.03, v.no_plane()) is None
    assert np.allclose(v.ball_position(g, K640, 0.03, np.array([0, 0, 1.0, 0.5])), [0, 0, 0.5])
    g = f.copy()
    g[COL["cx"]] = np.inf
    assert v.ball_position(g, K640, 0.03, np.array([0, 0, 1.0, 0.5])) is None
    Kbad = K640.copy()
    Kbad[0, 0] = np.nan
    assert v.ball_position(f, Kbad, 0.03, v.no_plane()) is None
    assert np.allclose(v.ball_position(f, K640, 0.03, np.array([0, 0, 1.0, 0.5])), [0, 0, 0.5])


# ------------------------------------------------------------------------- plane_in_camera

def test_no_plane():
    assert np.array_equal(v.no_plane(), np.zeros(4))


def test_plane_in_camera_looking_straight_down():
    T = pose(DOWN, [0.5, -0.2, 1.2])
    pl = v.plane_in_camera(T, 0.1)
    assert np.allclose(pl, [0, 0, -1, -1.1])     # table plane is at depth z_C = 1.1
    p0 = np.array([0.7, 0.1, 0.1, 1.0])          # a point on the world plane
    pc = np.linalg.inv(T) @ p0
    assert np.isclose(pl[:3] @ pc[:3], pl[3])


@pytest.mark.parametrize("angles,t,height", [((0.4, -0.3, 1.0), (0.3, 0.6, 1.5), 0.05),
                                             ((math.pi - 0.6, 0.2, -2.0), (-1.0, 0.2, 0.8), 0.0)])
def test_plane_in_camera_tilted(angles, t, height):
    T = pose(rot(*angles), t)
    pl = v.plane_in_camera(T, height)
    assert np.isclose(np.linalg.norm(pl[:3]), 1.0)
    rng = np.random.default_rng(0)
    pts0 = np.c_[rng.uniform(-2, 2, (20, 2)), np.full(20, height), np.ones(20)]
    pts_c = (np.linalg.inv(T) @ pts0.T).T[:, :3]
    assert np.allclose(pts_c @ pl[:3], pl[3])
    off = (np.linalg.inv(T) @ np.array([0.1, 0.2, height + 0.3, 1.0]))[:3]
    assert np.isclose(off @ pl[:3] - pl[3], 0.3)  # signed distance: + above the plane


def test_tilted_stand_alone_camera_locates_ball_on_table():
    """SAC: camera 0.6 m above the table, tilted; the ball lies on the table (z_0 = 0)."""
    R_cam = rot(0.0, 0.0, 0.3) @ DOWN @ rot(0.5, 0.0, 0.0)   # looks down and forward
    T = pose(R_cam, [0.2, -0.4, 0.6])
    radius = 0.03
    ball0 = np.array([0.3, -0.1, radius])                       # resting on the table
    c = (np.linalg.inv(T) @ np.r_[ball0, 1.0])[:3]
    assert c[2] > 0.2
    f = feature_of_sphere(c, radius)
    p = v.ball_position(f, K640, radius, v.plane_in_camera(T, radius))
    assert np.linalg.norm((T @ np.r_[p, 1.0])[:3] - ball0) < 1e-3


# ------------------------------------------------------------------------------ properties

@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(u=st.floats(0.12, 0.88), w=st.floats(0.12, 0.88), depth=st.floats(0.2, 0.6),
       radius=st.floats(0.015, 0.035), seed=st.integers(0, 1000))
def test_property_random_ball_in_view(u, w, depth, radius, seed):
    # centre projected at a random place of the image, far enough from the border
    px = np.array([u * 640, w * 480, 1.0])
    c = np.linalg.solve(K640, px) * depth
    r_px = 520 * radius / depth
    if min(px[0], 640 - px[0], px[1], 480 - px[1]) < 2.5 * r_px + 5:
        return                                             # (partly) outside the image
    f = feature_of_sphere(c, radius, seed=seed)
    assert f is not None
    n = np.array([0.0, -0.6, 0.8])                         # e.g. a tilted table seen from above
    p = v.ball_position(f, K640, radius, np.r_[n, n @ c])
    assert np.linalg.norm(p - c) < 1e-3
    q = v.ball_position(f, K640, radius, v.no_plane())
    assert np.linalg.norm(q - c) < 0.03 * depth


@settings(max_examples=100, deadline=None)
@given(angles=st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
       t=st.tuples(*[st.floats(-2, 2)] * 3), height=st.floats(-1, 1),
       xy=st.tuples(st.floats(-3, 3), st.floats(-3, 3)))
def test_property_plane_in_camera(angles, t, height, xy):
    T = pose(rot(*angles), t)
    pl = v.plane_in_camera(T, height)
    assert np.isclose(np.linalg.norm(pl[:3]), 1.0)
    pc = (np.linalg.inv(T) @ np.array([xy[0], xy[1], height, 1.0]))[:3]
    assert abs(pl[:3] @ pc - pl[3]) < 1e-9


@settings(max_examples=60, deadline=None)
@given(cx=st.floats(-0.5, 0.5), cy=st.floats(-0.5, 0.5), depth=st.floats(0.1, 5.0),
       radius=st.floats(0.005, 0.2))
def test_property_size_method_inverts_sphere_silhouette_area(cx, cy, depth, radius):
    """Exact analytic silhouette (centre and area of the ellipse) -> exact 3D centre."""
    c = np.array([cx * depth, cy * depth, depth])
    D = np.linalg.norm(c)
    if radius >= 0.5 * D:
        return
    alpha = math.asin(radius / D)
    theta = math.acos(depth / D)
    e = c[:2] / (np.linalg.norm(c[:2]) or 1.0)
    rho = 0.5 * (math.tan(theta + alpha) + math.tan(theta - alpha))
    area_n = math.pi * math.sin(alpha) ** 2 * math.cos(alpha) / (math.cos(theta) ** 2 - math.sin(alpha) ** 2) ** 1.5
    if not math.isfinite(area_n) or theta + alpha >= math.pi / 2 - 0.05:
        return
    m = rho * e
    f = np.zeros(FEATURE_LENGTH)
    f[COL["cx"]], f[COL["cy"]] = K640[0, 0] * m[0] + K640[0, 2], K640[1, 1] * m[1] + K640[1, 2]
    f[COL["area"]] = area_n * K640[0, 0] * K640[1, 1]
    q = v.ball_position(f, K640, radius, v.no_plane())
    assert np.linalg.norm(q - c) < 1e-7 * D


def test_a_degenerate_intrinsic_matrix_gives_no_position_rather_than_an_error():
    """K[2, 2] so small that its square underflows (a drawn snapshot found it): no ray, none."""
    from easpec.runtime.ops import vision

    feature = np.zeros(vision.FEATURE_LENGTH)
    feature[:5] = (10.0, 12.0, 4.0, 4.0, 12.0)
    K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1e-200]])
    assert vision.ball_position(feature, K, 0.03, vision.no_plane()) is None
