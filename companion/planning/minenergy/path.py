"""The geometric path of a waypoint mission: the polyline with G2 corner blends (ENU, metres).

At every interior waypoint C with incoming and outgoing unit directions u₁, u₂ the polyline is
replaced, between C − L u₁ and C + L u₂, by the quintic Bézier curve with control points
    C − L u₁,  C − c₁ L u₁,  C − c₂ L u₁,  C + c₂ L u₂,  C + c₁ L u₂,  C + L u₂     (c₁ > c₂)
Three control points on each leg make B″ parallel to the leg at both ends: the curve is tangent
to the legs with zero curvature there (G2), so the lateral acceleration v²κ is continuous
(the jerk stays bounded). The curve lies in the plane of the two legs and scales with L: its
miss of the waypoint and its largest distance from the two legs are L times those of the unit
blend, κ scales as 1/L and dκ/ds as 1/L². So L is the largest value with miss ≤
``waypoint_radius_m``, distance ≤ ``corridor_m`` and L ≤ half of each leg (closed form, no
bisection), and of the shapes ``SHAPES`` (c₁, c₂) the one with the fastest corner is kept:
v = min(sqrt(a_max / κ_max), (j_max / max|dκ/ds|)^(1/3)) (lateral acceleration v²κ, lateral
jerk v³ dκ/ds). The three shapes are the grid-search bests for 30°, 90° and 145° turns; the
shape that maximises the smallest radius alone, (0.85, 0.35), has 30× the dκ/ds at 90° and
would cap the corner at 0.9 m/s under a 5 m/s³ jerk bound instead of 2.7 m/s.
Collinear waypoints get no blend; ``waypoint_radius_m = 0`` at a true corner gives L = 0:
the path goes through the vertex and the vehicle stops there.

``BlendedPath.frame(s)`` samples position, unit tangent, curvature vector κ = dT/ds (1/m) and
dκ/ds (1/m², a central difference in the Bézier parameter) by arc length s (m).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from companion.planning.polycorridor import distance_to_segment_m

SHAPES = ((0.5, 0.2), (0.6, 0.3), (0.7, 0.55))  # (c₁, c₂), module docstring
COLLINEAR_RAD = 1e-3  # turns smaller than this need no blend (≈ 1 mm off over 1 m)
SHRINK = 0.995  # L slightly below the bound: the arc-length table is exact to ~1e-5 m
TABLE_POINTS = 257  # Bézier parameter samples per blend for the arc-length table


def bezier(ctrl: np.ndarray, t: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Bézier curve (or its derivative w.r.t. the parameter) at t ∈ [0, 1]; ctrl (n+1, D)."""
    p = np.asarray(ctrl, dtype=float)
    n = len(p) - 1
    for _ in range(derivative):
        p = n * (p[1:] - p[:-1])
        n -= 1
    t = np.asarray(t, dtype=float)[:, None]
    basis = [comb(n, i) * t ** i * (1.0 - t) ** (n - i) for i in range(n + 1)]
    return sum(b * p[i] for i, b in enumerate(basis))


def _blend_ctrl(corner: np.ndarray, u_in: np.ndarray, u_out: np.ndarray, half_m: float,
                shape: tuple[float, float]) -> np.ndarray:
    c1, c2 = shape
    return np.array([corner - half_m * u_in, corner - c1 * half_m * u_in,
                     corner - c2 * half_m * u_in, corner + c2 * half_m * u_out,
                     corner + c1 * half_m * u_out, corner + half_m * u_out])


def _ray_distance(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Distance of points p (n, 3) (relative to the corner) to the ray {λ u, λ ≥ 0}."""
    lam = np.maximum(p @ u, 0.0)
    return np.linalg.norm(p - lam[:, None] * u, axis=1)


@dataclass(frozen=True, slots=True)
class UnitBlend:
    """Numbers of a blend with L = 1 m: miss of the corner (m), largest distance from the legs
    (m), largest curvature (1/m) and largest |dκ/ds| (1/m²)."""

    miss_m: float
    off_m: float
    curvature_1_m: float
    curvature_rate_1_m2: float


def unit_blend(u_in: np.ndarray, u_out: np.ndarray, shape: tuple[float, float]) -> UnitBlend:
    ctrl = _blend_ctrl(np.zeros(3), u_in, u_out, 1.0, shape)
    t = np.linspace(0.0, 1.0, 201)
    p = bezier(ctrl, t)
    miss = float(np.min(np.linalg.norm(p, axis=1)))
    off = float(np.max(np.minimum(_ray_distance(p, -u_in), _ray_distance(p, u_out))))
    _, k = _tangent_curvature(ctrl, t)
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))))
    dk = np.gradient(k, s, axis=0)
    return UnitBlend(miss, off, float(np.max(np.linalg.norm(k, axis=1))),
                     float(np.max(np.linalg.norm(dk, axis=1))))


def _tangent_curvature(ctrl: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent and curvature vector κ = (B″ − (B″·T) T) / |B′|² (1/m) at parameters t."""
    d1, d2 = bezier(ctrl, t, 1), bezier(ctrl, t, 2)
    sp = np.linalg.norm(d1, axis=1)[:, None]
    unit = d1 / sp
    return unit, (d2 - np.sum(d2 * unit, axis=1)[:, None] * unit) / sp ** 2


@dataclass(frozen=True, eq=False)
class Piece:
    """A straight segment (``ctrl`` its 2 end points) or a blend (6 Bézier control points);
    ``table_s`` maps the Bézier parameter ``table_t`` to arc length from the piece start (m)."""

    ctrl: np.ndarray
    length_m: float
    leg: int  # leg index (leg k runs from waypoint k to k + 1); blends: the incoming leg
    table_t: np.ndarray | None = None
    table_s: np.ndarray | None = None


def _blend_piece(ctrl: np.ndarray, leg: int) -> Piece:
    t = np.linspace(0.0, 1.0, TABLE_POINTS)
    speed = np.linalg.norm(bezier(ctrl, t, 1), axis=1)
    # Simpson on each pair of intervals would be nicer; trapezoid on 256 intervals: < 1e-5 m
    s = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))))
    return Piece(ctrl, float(s[-1]), leg, t, s)


@dataclass(frozen=True, eq=False)
class BlendedPath:
    """The mission path: pieces in order, their start arc lengths, stops and per-waypoint data.

    ``waypoint_s_m[k]``: arc length of the path point closest to waypoint k; ``blend_half_m[k]``:
    L of its blend (0 at the ends, at collinear points and at stops); ``stop_s_m``: arc lengths
    of the interior stops (true corners with ``waypoint_radius_m = 0``)."""

    waypoints_m: np.ndarray
    pieces: tuple[Piece, ...]
    piece_start_m: np.ndarray
    length_m: float
    waypoint_s_m: np.ndarray
    blend_half_m: np.ndarray
    stop_s_m: tuple[float, ...]

    def piece_of(self, s_m: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.piece_start_m, s_m, side="right") - 1
        return np.clip(idx, 0, len(self.pieces) - 1)

    def leg_of(self, s_m: np.ndarray) -> np.ndarray:
        """Leg index of each arc length (blends: incoming leg before their middle)."""
        s_m = np.asarray(s_m, dtype=float)
        idx = self.piece_of(s_m)
        legs = np.array([p.leg for p in self.pieces])[idx]
        local = s_m - self.piece_start_m[idx]
        blend = np.array([p.table_t is not None for p in self.pieces])[idx]
        half = np.array([p.length_m / 2 for p in self.pieces])[idx]
        return legs + (blend & (local > half)).astype(int)

    def frame(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position m, unit tangent, curvature vector 1/m, dκ/ds 1/m²), each (n, 3)."""
        s_m = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        n = len(s_m)
        pos, tan, kap, dkap = (np.zeros((n, 3)) for _ in range(4))
        idx = self.piece_of(s_m)
        for i in np.unique(idx):
            sel = idx == i
            p = self.pieces[i]
            local = np.clip(s_m[sel] - self.piece_start_m[i], 0.0, p.length_m)
            if p.table_t is None:
                u = (p.ctrl[1] - p.ctrl[0]) / p.length_m
                pos[sel] = p.ctrl[0] + local[:, None] * u
                tan[sel] = u
                continue
            t = np.interp(local, p.table_s, p.table_t)
            unit, k_vec = _tangent_curvature(p.ctrl, t)
            h = 1e-4
            lo, hi = np.maximum(t - h, 0.0), np.minimum(t + h, 1.0)
            sp = np.linalg.norm(bezier(p.ctrl, t, 1), axis=1)[:, None]
            dk = (_tangent_curvature(p.ctrl, hi)[1] - _tangent_curvature(p.ctrl, lo)[1]) \
                / ((hi - lo)[:, None] * sp)
            pos[sel], tan[sel], kap[sel], dkap[sel] = bezier(p.ctrl, t), unit, k_vec, dk
        return pos, tan, kap, dkap


def _corner(u_in: np.ndarray, u_out: np.ndarray, legs_m: tuple[float, float], corridor_m: float,
            waypoint_radius_m: float, a_max: float, j_max: float
            ) -> tuple[float, tuple[float, float]]:
    """(L m, shape) of the fastest admissible blend of one corner; L = 0: stop there."""
    best = (-1.0, 0.0, SHAPES[0])
    for shape in SHAPES:
        ub = unit_blend(u_in, u_out, shape)
        half = 0.5 * min(legs_m)
        if ub.miss_m > 0:
            half = min(half, SHRINK * waypoint_radius_m / ub.miss_m)
        if ub.off_m > 0:
            half = min(half, SHRINK * corridor_m / ub.off_m)
        if half <= 1e-6:
            return 0.0, shape
        v = min(np.sqrt(a_max * half / ub.curvature_1_m),
                np.cbrt(j_max * half * half / max(ub.curvature_rate_1_m2, 1e-12)))
        if v > best[0]:
            best = (v, half, shape)
    return best[1], best[2]


def build_path(waypoints_m: np.ndarray, corridor_m: float, waypoint_radius_m: float,
               a_max_m_s2: float, j_max_m_s3: float) -> BlendedPath:
    """Blend the corners of the polyline ``waypoints_m`` (K, 3) (module docstring); the limits
    (m/s², m/s³) choose the blend shape. Consecutive waypoints must differ (caller validates)."""
    w = np.asarray(waypoints_m, dtype=float)
    k = len(w)
    legs = np.diff(w, axis=0)
    leg_len = np.linalg.norm(legs, axis=1)
    u = legs / leg_len[:, None]
    half = np.zeros(k)
    shapes: dict[int, tuple[float, float]] = {}
    stops: list[int] = []
    for i in range(1, k - 1):
        turn = float(np.arccos(np.clip(u[i - 1] @ u[i], -1.0, 1.0)))
        if turn < COLLINEAR_RAD:
            continue
        half[i], shapes[i] = _corner(u[i - 1], u[i], (leg_len[i - 1], leg_len[i]), corridor_m,
                                     waypoint_radius_m, a_max_m_s2, j_max_m_s3)
        if half[i] == 0.0:
            stops.append(i)
    pieces: list[Piece] = []
    wp_s = np.zeros(k)
    stop_s: list[float] = []
    s = 0.0
    for i in range(k - 1):
        a = w[i] + half[i] * u[i]
        b = w[i + 1] - half[i + 1] * u[i]
        seg = float(np.linalg.norm(b - a))
        if i == 0:
            wp_s[0] = 0.0
        if seg > 1e-9:
            pieces.append(Piece(np.array([a, b]), seg, i))
            s += seg
        if i + 1 < k - 1 and half[i + 1] > 0:
            piece = _blend_piece(_blend_ctrl(w[i + 1], u[i], u[i + 1], half[i + 1],
                                            shapes[i + 1]), i)
            wp_s[i + 1] = s + piece.length_m / 2  # symmetric blend: closest at its middle
            pieces.append(piece)
            s += piece.length_m
        else:
            wp_s[i + 1] = s
            if i + 1 in stops:
                stop_s.append(s)
    starts = np.concatenate(([0.0], np.cumsum([p.length_m for p in pieces])[:-1]))
    return BlendedPath(w, tuple(pieces), starts, s, wp_s, half, tuple(stop_s))


def polyline_distance_m(points_m: np.ndarray, waypoints_m: np.ndarray) -> np.ndarray:
    """Distance (m) of each point (n, 3) to the polyline through ``waypoints_m`` (K, 3)."""
    p = np.asarray(points_m, dtype=float)
    return np.min([distance_to_segment_m(p, a, b)
                   for a, b in zip(waypoints_m[:-1], waypoints_m[1:], strict=True)], axis=0)
