"""Obstacles and exact segment tests in the local scenario frame (x east, y north, z up, metres).

Obstacles are boxes (2D or 3D), circles (2D) and vertical cylinders (3D). Every test here is
exact for the set it names, so that a path that passes them is safe without sampling:

- ``segment_distance(obs, p, q)`` is the exact Euclidean distance between the segment [p, q] and
  a box or circle (0 when they intersect).
- ``segment_hits_inflated(obs, p, q, d)`` says whether the segment comes closer than ``d`` to the
  obstacle. For cylinders it tests against the cylinder grown by ``d`` in radius and by ``d``
  at both caps, a superset of the true Minkowski sum: conservative, never optimistic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

_EPS = 1e-12


@dataclass(frozen=True)
class Box:
    """Axis-aligned box, ``min_m`` and ``max_m`` corners (2 or 3 coordinates, metres)."""

    min_m: tuple[float, ...]
    max_m: tuple[float, ...]

    @property
    def dim(self) -> int:
        return len(self.min_m)

    def bounds(self, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.min_m) - margin_m, np.asarray(self.max_m) + margin_m


@dataclass(frozen=True)
class Circle:
    """2D disc of centre ``center_m`` (x, y) and radius ``radius_m``."""

    center_m: tuple[float, float]
    radius_m: float

    @property
    def dim(self) -> int:
        return 2

    def bounds(self, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        c, r = np.asarray(self.center_m), self.radius_m + margin_m
        return c - r, c + r


@dataclass(frozen=True)
class Cylinder:
    """Vertical solid cylinder: axis at ``center_m`` (x, y), radius, z in [z_min_m, z_max_m]."""

    center_m: tuple[float, float]
    radius_m: float
    z_min_m: float
    z_max_m: float

    @property
    def dim(self) -> int:
        return 3

    def bounds(self, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        c, r = np.asarray(self.center_m), self.radius_m + margin_m
        return (np.array([c[0] - r, c[1] - r, self.z_min_m - margin_m]),
                np.array([c[0] + r, c[1] + r, self.z_max_m + margin_m]))


Obstacle = Box | Circle | Cylinder


def point_distance(obs: Obstacle, p: np.ndarray) -> float:
    """Euclidean distance from point ``p`` to the obstacle (0 inside); cylinders: exact too."""
    p = np.asarray(p, dtype=float)
    if isinstance(obs, Box):
        lo, hi = obs.bounds()
        return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))
    if isinstance(obs, Circle):
        return max(0.0, float(np.linalg.norm(p - np.asarray(obs.center_m))) - obs.radius_m)
    radial = max(0.0, float(np.linalg.norm(p[:2] - np.asarray(obs.center_m))) - obs.radius_m)
    vertical = max(0.0, obs.z_min_m - p[2], p[2] - obs.z_max_m)
    return float(np.hypot(radial, vertical))


def _point_segment_distance(c: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    d = q - p
    dd = float(d @ d)
    tau = 0.0 if dd < _EPS else min(1.0, max(0.0, float((c - p) @ d) / dd))
    return float(np.linalg.norm(p + tau * d - c))


def _segment_segment_distance(p1, q1, p2, q2) -> float:
    """Exact distance between two segments (any dimension), by the clamped closest-point method."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a < _EPS and e < _EPS:
        return float(np.linalg.norm(r))
    if a < _EPS:
        return _point_segment_distance(p1, p2, q2)
    if e < _EPS:
        return _point_segment_distance(p2, p1, q1)
    c, b = float(d1 @ r), float(d1 @ d2)
    den = a * e - b * b
    s = min(1.0, max(0.0, (b * f - c * e) / den)) if den > _EPS else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, min(1.0, max(0.0, -c / a))
    elif t > 1.0:
        t, s = 1.0, min(1.0, max(0.0, (b - c) / a))
    return float(np.linalg.norm(p1 + s * d1 - (p2 + t * d2)))


def segment_intersects_box(lo: np.ndarray, hi: np.ndarray, p: np.ndarray, q: np.ndarray) -> bool:
    """Slab test: does the closed segment [p, q] meet the closed box [lo, hi]?"""
    t0, t1 = 0.0, 1.0
    d = q - p
    for i in range(len(p)):
        if abs(d[i]) < _EPS:
            if p[i] < lo[i] or p[i] > hi[i]:
                return False
            continue
        a, b = (lo[i] - p[i]) / d[i], (hi[i] - p[i]) / d[i]
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
        if t0 > t1:
            return False
    return True


def _box_edges(lo: np.ndarray, hi: np.ndarray):
    dim = len(lo)
    corners = [np.array(c) for c in product(*[(lo[i], hi[i]) for i in range(dim)])]
    if dim == 2:
        return corners, []
    edges = []
    for a, b in product(range(len(corners)), repeat=2):
        if a < b and int(np.sum(corners[a] != corners[b])) == 1:
            edges.append((corners[a], corners[b]))
    return corners, edges


def segment_distance(obs: Box | Circle, p: np.ndarray, q: np.ndarray) -> float:
    """Exact Euclidean distance between the segment [p, q] and a box or circle (0 if they meet).

    For a box the minimum is reached at an endpoint of the segment, or against a corner (2D) or an
    edge (3D) of the box; all candidates are evaluated.
    """
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    if isinstance(obs, Circle):
        return max(0.0, _point_segment_distance(np.asarray(obs.center_m), p, q) - obs.radius_m)
    lo, hi = obs.bounds()
    if segment_intersects_box(lo, hi, p, q):
        return 0.0
    best = min(point_distance(obs, p), point_distance(obs, q))
    corners, edges = _box_edges(lo, hi)
    if edges:
        for a, b in edges:
            best = min(best, _segment_segment_distance(p, q, a, b))
    else:
        for c in corners:
            best = min(best, _point_segment_distance(c, p, q))
    return best


def _segment_hits_cylinder(obs: Cylinder, p: np.ndarray, q: np.ndarray, d: float) -> bool:
    """Segment against the cylinder of radius r+d and z range [z_min-d, z_max+d], exactly."""
    dz = q[2] - p[2]
    lo_t, hi_t = 0.0, 1.0
    zlo, zhi = obs.z_min_m - d, obs.z_max_m + d
    if abs(dz) < _EPS:
        if p[2] < zlo or p[2] > zhi:
            return False
    else:
        a, b = sorted(((zlo - p[2]) / dz, (zhi - p[2]) / dz))
        lo_t, hi_t = max(lo_t, a), min(hi_t, b)
        if lo_t > hi_t:
            return False
    c = np.asarray(obs.center_m)
    a0 = p[:2] + lo_t * (q[:2] - p[:2])
    a1 = p[:2] + hi_t * (q[:2] - p[:2])
    return _point_segment_distance(c, a0, a1) < obs.radius_m + d


def segment_hits_inflated(obs: Obstacle, p: np.ndarray, q: np.ndarray, d: float) -> bool:
    """True if the segment [p, q] comes strictly closer than ``d`` metres to the obstacle
    (for d = 0: touches it, up to 1 nm)."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    d = max(float(d), 1e-9)
    if isinstance(obs, Cylinder):
        return _segment_hits_cylinder(obs, p, q, d)
    lo, hi = obs.bounds(d)
    if not segment_intersects_box(lo, hi, p, q):
        return False  # cheap reject: the inflated set lies inside the grown bounding box
    return segment_distance(obs, p, q) < d


def point_inside_inflated(obs: Obstacle, p: np.ndarray, d: float) -> bool:
    """True if ``p`` is strictly closer than ``d`` to the obstacle (cylinder: conservative set)."""
    return segment_hits_inflated(obs, p, p, d)


def point_segment_distance2(cx: float, cy: float, p, q) -> float:
    """Distance from (cx, cy) to the 2D segment [p, q], plain floats (hot path of the checks)."""
    ex, ey = q[0] - p[0], q[1] - p[1]
    ee = ex * ex + ey * ey
    t = 0.0 if ee < 1e-24 else min(1.0, max(0.0, ((cx - p[0]) * ex + (cy - p[1]) * ey) / ee))
    return math.hypot(p[0] + t * ex - cx, p[1] + t * ey - cy)


def box2_distance(lo, hi, p, q) -> float:
    """Exact distance segment–2D box in floats (same candidates as geometry.segment_distance)."""
    t0, t1 = 0.0, 1.0
    hit = True
    for a, b, x, y in zip(lo, hi, p, q, strict=True):
        e = y - x
        if abs(e) < 1e-12:
            if x < a or x > b:
                hit = False
                break
            continue
        u, w = sorted(((a - x) / e, (b - x) / e))
        t0, t1 = max(t0, u), min(t1, w)
        if t0 > t1:
            hit = False
            break
    if hit:
        return 0.0

    def pt_box(x, y):
        return math.hypot(max(lo[0] - x, 0.0, x - hi[0]), max(lo[1] - y, 0.0, y - hi[1]))

    best = min(pt_box(*p), pt_box(*q))
    for cx in (lo[0], hi[0]):
        for cy in (lo[1], hi[1]):
            best = min(best, point_segment_distance2(cx, cy, p, q))
    return best


def polyline_clearance(obstacles: tuple[Obstacle, ...], pts: np.ndarray) -> np.ndarray:
    """Per-segment exact clearance (m) of the polyline ``pts`` (K, D) from boxes and circles.

    Cylinders are measured by their conservative capped set, see ``segment_hits_inflated``: the
    value returned for them is the distance to the cylinder with rounded-off caps treated as flat.
    """
    out = np.full(len(pts) - 1, np.inf)
    arr = np.asarray(pts, dtype=float)
    for obs in obstacles:
        if isinstance(obs, Cylinder):  # segment_hits_inflated(d) iff max(radial, vertical) < d
            # somewhere on the segment, both convex along it: one vectorised search
            worst = _segment_minima(lambda x, o=obs: face_clearance(o, x), arr[:-1], arr[1:])
            out = np.minimum(out, np.maximum(0.0, worst))
        else:  # closed forms (circles, 2D boxes), a vectorised convex search (3D boxes)
            out = np.minimum(out, segment_distances(obs, arr[:-1], arr[1:]))
    return out


def halfspaces(obs: Obstacle, margin_m: float, n_sides: int = 8) -> list[tuple[np.ndarray, float]]:
    """Half-spaces ``n·x >= h`` whose union is the outside of a polytope containing the obstacle
    grown by ``margin_m``: box faces; for circles and cylinders a circumscribed regular
    ``n_sides``-gon (plus the two caps for cylinders). Used by the big-M disjunctions of eq. 7.7.
    """
    if isinstance(obs, Box):
        lo, hi = obs.bounds(margin_m)
        out = []
        for i in range(obs.dim):
            e = np.zeros(obs.dim)
            e[i] = 1.0
            out += [(-e, -float(lo[i])), (e, float(hi[i]))]
        return out
    c, r = np.asarray(obs.center_m), obs.radius_m + margin_m
    th = 2.0 * np.pi * np.arange(n_sides) / n_sides
    dim = obs.dim
    out = []
    for a in th:
        n = np.zeros(dim)
        n[:2] = (np.cos(a), np.sin(a))
        out.append((n, float(n[:2] @ c) + r))  # tangent side at distance r: polygon contains disc
    if isinstance(obs, Cylinder):
        ez = np.array([0.0, 0.0, 1.0])
        out += [(-ez, -(obs.z_min_m - margin_m)), (ez, obs.z_max_m + margin_m)]
    return out


def grown_obstacle(obs: Obstacle, margin_m: float) -> Obstacle:
    """The obstacle grown by ``margin_m`` the way thesis eq. 7.8 grows a box: face by face
    (square corners); circles and cylinders by radius (and caps). The forbidden set of a
    sample under ``clearance: "samples"`` is the interior of this obstacle."""
    if isinstance(obs, Box):
        lo, hi = obs.bounds(margin_m)
        return Box(tuple(lo.tolist()), tuple(hi.tolist()))
    if isinstance(obs, Circle):
        return Circle(obs.center_m, obs.radius_m + margin_m)
    return Cylinder(obs.center_m, obs.radius_m + margin_m, obs.z_min_m - margin_m,
                    obs.z_max_m + margin_m)


def face_clearance(obs: Obstacle, pts: np.ndarray) -> np.ndarray:
    """Largest margin (m) by which ``obs`` could be grown (``grown_obstacle``) with the points
    (K, D) still outside: per face for boxes (the L∞ outside distance), radial for circles,
    radial or cap for cylinders; negative inside. A sample keeps ``clearance: "samples"`` iff
    this is ≥ the safety distance."""
    p = np.atleast_2d(np.asarray(pts, dtype=float))
    if isinstance(obs, Box):
        lo, hi = obs.bounds()
        return np.max(np.maximum(lo - p, p - hi), axis=1)
    radial = np.linalg.norm(p[:, :2] - np.asarray(obs.center_m), axis=1) - obs.radius_m
    if isinstance(obs, Circle):
        return radial
    return np.maximum(radial, np.maximum(obs.z_min_m - p[:, 2], p[:, 2] - obs.z_max_m))


def point_distances(obs: Obstacle, pts: np.ndarray) -> np.ndarray:
    """Euclidean distance (m) of each point (K, D) to the obstacle, 0 inside (vectorised)."""
    p = np.atleast_2d(np.asarray(pts, dtype=float))
    if isinstance(obs, Box):
        lo, hi = obs.bounds()
        return np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi)), axis=1)
    radial = np.maximum(0.0, np.linalg.norm(p[:, :2] - np.asarray(obs.center_m), axis=1)
                        - obs.radius_m)
    if isinstance(obs, Circle):
        return radial
    vertical = np.maximum(0.0, np.maximum(obs.z_min_m - p[:, 2], p[:, 2] - obs.z_max_m))
    return np.hypot(radial, vertical)


_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def segment_distances(obs: Obstacle, p: np.ndarray, q: np.ndarray,
                      iterations: int = 48) -> np.ndarray:
    """Euclidean distance (m) of each segment [p_k, q_k] (rows of (K, D) arrays) to the
    obstacle, vectorised. The distance to a convex set is convex along a segment, so a golden-
    section search on the segment parameter finds its minimum (``_segment_minima``). Cylinders
    are exact here too (their true distance, rounded cap edges). Circles and 2D boxes take the
    closed forms instead (``_segment_distances_closed``)."""
    p, q = np.atleast_2d(np.asarray(p, float)), np.atleast_2d(np.asarray(q, float))
    if isinstance(obs, Circle) or (isinstance(obs, Box) and p.shape[1] == 2):
        return _segment_distances_closed(obs, p, q)
    return _segment_minima(lambda x: point_distances(obs, x), p, q, iterations)


def _segment_minima(f, p: np.ndarray, q: np.ndarray, iterations: int = 48) -> np.ndarray:
    """min over t in [0, 1] of ``f(p_k + t (q_k - p_k))`` for each row k, ``f`` convex along
    segments and vectorised over (K, D) points: a golden-section search on t; after 48 rounds t
    is known to 1e-10 of the segment, a 1-Lipschitz ``f`` to 1e-10 of its length."""
    p, q = np.atleast_2d(np.asarray(p, float)), np.atleast_2d(np.asarray(q, float))
    e = q - p
    a, b = np.zeros(len(p)), np.ones(len(p))
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc = f(p + c[:, None] * e)
    fd = f(p + d[:, None] * e)
    for _ in range(iterations):
        left = fc <= fd  # the minimum lies in [a, d]: d <- c; else in [c, b]: c <- d
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_new = np.where(left, b - _GOLDEN * (b - a), d)
        d_new = np.where(left, c, a + _GOLDEN * (b - a))
        f_new = f(p + np.where(left, c_new, d_new)[:, None] * e)
        fc, fd = np.where(left, f_new, fd), np.where(left, fc, f_new)
        c, d = c_new, d_new
    return np.minimum(np.minimum(fc, fd), np.minimum(f(p), f(q)))


def _points_to_segments(c: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance of point(s) c (2,) or (K, 2) to the 2D segments [p_k, q_k], vectorised."""
    e = q - p
    ee = np.sum(e * e, axis=1)
    t = np.clip(np.sum((c - p) * e, axis=1) / np.where(ee < 1e-24, 1.0, ee), 0.0, 1.0)
    return np.linalg.norm(p + t[:, None] * e - c, axis=1)


def _segment_distances_closed(obs: Obstacle, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Exact distances of segments to a circle (horizontal, as ``point_distances``) or a 2D box:
    zero where the segment meets the box (slab clipping), else the least of its end points'
    distances and the box corners' distances to it (two disjoint convex polygons are closest
    at a vertex of one of them)."""
    if isinstance(obs, Circle):
        c = np.asarray(obs.center_m, float)
        return np.maximum(0.0, _points_to_segments(c, p[:, :2], q[:, :2]) - obs.radius_m)
    lo, hi = np.asarray(obs.min_m, float), np.asarray(obs.max_m, float)
    e = q - p
    flat = np.abs(e) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        u, w = (lo - p) / e, (hi - p) / e
    u, w = np.where(flat, -np.inf, np.minimum(u, w)), np.where(flat, np.inf, np.maximum(u, w))
    outside_flat = np.any(flat & ((p < lo) | (p > hi)), axis=1)
    hit = ~outside_flat & (np.maximum(0.0, np.max(u, axis=1)) <= np.minimum(1.0, np.min(w, axis=1)))
    best = np.minimum(point_distances(obs, p), point_distances(obs, q))
    for cx in (lo[0], hi[0]):
        for cy in (lo[1], hi[1]):
            best = np.minimum(best, _points_to_segments(np.array([cx, cy]), p, q))
    return np.where(hit, 0.0, best)


def polyline_min_distance(obs: Obstacle, pts: np.ndarray) -> tuple[float, int]:
    """Smallest Euclidean distance (m) of the polyline ``pts`` (K, D) to ``obs`` and the index
    of the segment where it occurs, exactly (``segment_distances``) but only on the segments
    whose bounding box comes closer to the obstacle's bounding box than the best vertex."""
    pts = np.asarray(pts, dtype=float)
    vert = point_distances(obs, pts)
    if len(pts) < 2:
        return float(vert[0]), 0
    p, q = pts[:-1], pts[1:]
    lo, hi = obs.bounds()
    gap = np.maximum(0.0, np.maximum(lo - np.maximum(p, q), np.minimum(p, q) - hi))
    lower = np.linalg.norm(gap, axis=1)
    best_v = float(np.min(vert))
    cand = np.nonzero(lower < best_v)[0]
    k_best = int(min(np.argmin(vert), len(p) - 1))
    if len(cand):
        seg = segment_distances(obs, p[cand], q[cand], iterations=36)
        j = int(np.argmin(seg))
        if seg[j] < best_v:
            return float(seg[j]), int(cand[j])
    return best_v, k_best
