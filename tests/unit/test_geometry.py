"""Exact segment tests of companion.planning.geometry against dense brute-force sampling."""

from __future__ import annotations

import numpy as np
import pytest

from companion.planning.geometry import (
    Box,
    Circle,
    Cylinder,
    halfspaces,
    point_distance,
    polyline_clearance,
    segment_distance,
    segment_hits_inflated,
)

pytestmark = pytest.mark.unit


def _brute(obs, p, q, n=20001):
    """Minimum point distance over n points of the segment (vectorised, boxes and circles)."""
    pts = p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)
    if isinstance(obs, Box):
        lo, hi = obs.bounds()
        return float(np.min(np.linalg.norm(np.maximum(0, np.maximum(lo - pts, pts - hi)), axis=1)))
    return float(max(0.0, np.min(np.linalg.norm(pts - np.asarray(obs.center_m), axis=1))
                     - obs.radius_m))


@pytest.mark.parametrize("dim", [2, 3])
def test_box_segment_distance_matches_dense_sampling(dim):
    rng = np.random.default_rng(dim)
    box = Box(tuple([1.0] * dim), tuple([2.0, 3.0, 1.5][:dim]))
    for _ in range(60):
        p, q = rng.uniform(-1, 4, dim), rng.uniform(-1, 4, dim)
        exact, brute = segment_distance(box, p, q), _brute(box, p, q)
        assert exact <= brute + 1e-12
        assert brute - exact < 5e-4  # sampling resolution


def test_circle_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(7)
    c = Circle((1.0, 2.0), 0.7)
    for _ in range(60):
        p, q = rng.uniform(-2, 4, 2), rng.uniform(-2, 4, 2)
        assert abs(segment_distance(c, p, q) - _brute(c, p, q)) < 5e-4


def test_corner_cut_is_detected_although_both_ends_are_clear():
    box = Box((0.0, 0.0), (1.0, 1.0))
    p, q = np.array([-0.3, 0.8]), np.array([0.8, -0.3])  # both ends outside the box
    assert point_distance(box, p) > 0.29 and point_distance(box, q) > 0.29
    assert segment_distance(box, p, q) == 0.0
    assert segment_hits_inflated(box, p, q, 0.1)
    # a chord that only grazes the rounded corner region of the inflated box
    p2, q2 = np.array([-0.3, 0.1]), np.array([0.1, -0.3])
    d = segment_distance(box, p2, q2)
    assert d == pytest.approx(0.1 * np.sqrt(2), abs=1e-9)
    assert segment_hits_inflated(box, p2, q2, 0.15) and not segment_hits_inflated(box, p2, q2, 0.14)


def test_cylinder_test_is_conservative_and_exact_on_its_capped_set():
    cyl = Cylinder((0.0, 0.0), 1.0, 0.0, 2.0)
    rng = np.random.default_rng(3)
    for _ in range(100):
        p, q = rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        tau = np.linspace(0, 1, 2001)[:, None]
        pts = p + tau * (q - p)
        inside = (np.hypot(pts[:, 0], pts[:, 1]) < 1.2) & (pts[:, 2] > -0.2) & (pts[:, 2] < 2.2)
        hit = segment_hits_inflated(cyl, p, q, 0.2)
        if inside.any():
            assert hit
        true_min = min(point_distance(cyl, x) for x in pts[::20])
        if true_min < 0.2 - 1e-2:
            assert hit  # never optimistic against the true Minkowski sum


def test_halfspace_polygon_contains_the_inflated_circle():
    c = Circle((3.0, -1.0), 0.5)
    hs = halfspaces(c, 0.25, 8)
    rng = np.random.default_rng(0)
    for _ in range(500):
        ang, rad = rng.uniform(0, 2 * np.pi), 0.75 * np.sqrt(rng.uniform())
        x = np.array(c.center_m) + rad * np.array([np.cos(ang), np.sin(ang)])
        assert not any(n @ x >= h for n, h in hs)  # no half-space admits a point of the disc


def test_polyline_clearance_per_segment():
    box = Box((0.0, 0.0), (1.0, 1.0))
    pts = np.array([[-1.0, 2.0], [2.0, 2.0], [2.0, -1.0]])
    assert polyline_clearance((box,), pts) == pytest.approx([1.0, 1.0])


def test_float_fast_paths_agree_with_the_numpy_versions():
    from companion.planning.geometry import box2_distance, point_segment_distance2

    rng = np.random.default_rng(11)
    box, circle = Box((1.0, 1.0), (2.0, 3.0)), Circle((0.5, 0.5), 0.4)
    for _ in range(300):
        p, q = rng.uniform(-1, 4, 2), rng.uniform(-1, 4, 2)
        assert box2_distance(box.min_m, box.max_m, list(p), list(q)) == \
            pytest.approx(segment_distance(box, p, q), abs=1e-12)
        d = max(0.0, point_segment_distance2(0.5, 0.5, list(p), list(q)) - 0.4)
        assert d == pytest.approx(segment_distance(circle, p, q), abs=1e-12)


def test_polyline_clearance_of_cylinders_is_where_the_inflated_cylinder_starts_to_hit():
    """The conservative (flat-capped) cylinder clearance: inflated by a millimetre less, the
    segment is clear of it; by a millimetre more, it hits (``segment_hits_inflated``)."""
    rng = np.random.default_rng(5)
    cyl = Cylinder((1.0, -2.0), 1.5, 0.0, 6.0)
    pts = rng.uniform((-8.0, -10.0, -4.0), (10.0, 6.0, 12.0), size=(300, 3))
    clear = polyline_clearance((cyl,), pts)
    for k, c in enumerate(clear):
        p, q = pts[k], pts[k + 1]
        if c == 0.0:
            assert segment_hits_inflated(cyl, p, q, 1e-6)
            continue
        assert not segment_hits_inflated(cyl, p, q, c - 1e-3), (k, c)
        assert segment_hits_inflated(cyl, p, q, c + 1e-3), (k, c)


def test_polyline_clearance_is_the_exact_segment_distance_in_2d_and_3d():
    """The vectorised per-segment clearance agrees with the per-segment exact distance (box
    edges and corners, circles) on random polylines through and around the obstacles."""
    rng = np.random.default_rng(7)
    cases = (
        ((Box(np.array([2.0, 2.0, -100.0]), np.array([4.0, 5.0, 100.0])),
          Box(np.array([-3.0, 1.0, 0.0]), np.array([-1.0, 2.0, 3.0]))), 3),
        ((Box(np.array([2.0, 2.0]), np.array([4.0, 5.0])), Circle(np.array([0.0, -3.0]), 1.0)),
         2),
    )
    for obstacles, dim in cases:
        pts = rng.uniform(-6.0, 6.0, (400, dim))
        exact = [min(segment_distance(o, pts[k], pts[k + 1]) for o in obstacles)
                 for k in range(len(pts) - 1)]
        assert polyline_clearance(obstacles, pts) == pytest.approx(exact, abs=1e-9)
