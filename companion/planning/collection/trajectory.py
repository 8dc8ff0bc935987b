"""A route's pass points and dwells as a flyable reference: straight legs, trapezoid speeds.

The vertices (home, pass points and the detour corners around obstacles, home; mission frame,
one altitude layer) are joined by straight legs flown at the cruise speed with ``a_max``
ramps; the vehicle stops (speed 0) at home and wherever it dwells, and otherwise crosses a
vertex at the junction speed of a corner of deviation ``JUNCTION_DEVIATION_M`` (the
grbl/Marlin junction-deviation rule: v² = a δ sin(θ/2) / (1 − sin(θ/2)), θ the angle between
the legs; a straight line keeps the cruise). A forward and a backward pass make every leg's
entry and exit speeds reachable within its length; each leg is then up to three pieces of
constant acceleration, sampled at ``SAMPLE_HZ``. Positions are continuous, speeds never above
the cruise, the acceleration along the path within ``a_max``; at a corner crossed without
stopping the direction of the velocity turns at once (the autopilot rounds it, within the
plan's tracking margin).

Speed caps (``caps``: vertex, half-length h, speed u) hold the reference to at most u along h
metres of path on either side of the vertex — a slow pass through a sensor's disk
(``passes.slow_credit_s``): the legs are split where the capped stretch begins and ends, and
each piece flies at most at its cap, entering it already slowed.

``Timeline`` keeps when each vertex is reached and left, for the visits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

JUNCTION_DEVIATION_M = 1.0
SAMPLE_HZ = 50.0
MERGE_M = 1e-3


@dataclass(frozen=True, eq=False)
class Timeline:
    """Samples (s; ENU m, m/s, m/s², arrays (n, 3)) and each vertex's arrival and leave (s)."""

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    vertices_m: np.ndarray  # (K, 3)
    arrive_s: np.ndarray  # (K,)
    leave_s: np.ndarray  # (K,)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def length_m(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.vertices_m, axis=0), axis=1)))


def junction_speeds(pts: np.ndarray, stop: np.ndarray, speed: float | np.ndarray,
                    accel: float) -> np.ndarray:
    """Speed (m/s) at each vertex: 0 where ``stop``, the junction rule elsewhere, within the
    adjacent legs' speeds (``speed``: one for all, or (n − 1,) per leg), reachable."""
    n = len(pts)
    leg_v = np.broadcast_to(np.asarray(speed, float), (n - 1,))
    v = np.empty(n)
    v[1:-1] = np.minimum(leg_v[:-1], leg_v[1:])
    v[0] = v[-1] = 0.0
    seg = np.diff(pts, axis=0)
    length = np.linalg.norm(seg, axis=1)
    u = seg / length[:, None]
    for i in range(1, n - 1):
        if stop[i]:
            v[i] = 0.0
            continue
        cos_turn = float(np.clip(u[i - 1] @ u[i], -1.0, 1.0))
        sin_half = math.sqrt(max((1.0 + cos_turn) / 2.0, 0.0))  # θ = π − turn
        if sin_half < 1.0 - 1e-9:
            v[i] = min(v[i], math.sqrt(accel * JUNCTION_DEVIATION_M * sin_half
                                       / (1.0 - sin_half)))
    for i in range(n - 1):  # forward: reachable from the previous vertex
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] ** 2 + 2 * accel * length[i]))
    for i in range(n - 2, -1, -1):  # backward: can brake to the next
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * accel * length[i]))
    return v


def _pieces(pts, dwell, vj, leg_speed, accel):
    """Constant-acceleration pieces (t0, duration, p0, u, s0, v0, a) and vertex times."""
    pieces, t = [], 0.0
    arrive, leave = np.zeros(len(pts)), np.zeros(len(pts))
    zero = np.zeros(pts.shape[1])
    for i in range(len(pts)):
        arrive[i] = t
        if dwell[i] > 0.0:
            pieces.append((t, float(dwell[i]), pts[i], zero, 0.0, 0.0, 0.0))
            t += float(dwell[i])
        leave[i] = t
        if i == len(pts) - 1:
            break
        d = pts[i + 1] - pts[i]
        length = float(np.linalg.norm(d))
        u = d / length
        u0, u1 = vj[i], vj[i + 1]
        peak = min(float(leg_speed[i]),
                   math.sqrt(max((2 * accel * length + u0**2 + u1**2) / 2, 0.0)))
        peak = max(peak, u0, u1)
        d1 = (peak**2 - u0**2) / (2 * accel)
        d3 = (peak**2 - u1**2) / (2 * accel)
        d2 = max(length - d1 - d3, 0.0)
        for dur, s0, v0, a in (((peak - u0) / accel, 0.0, u0, accel),
                               (d2 / peak if peak > 0 else 0.0, d1, peak, 0.0),
                               ((peak - u1) / accel, d1 + d2, peak, -accel)):
            if dur > 1e-9:
                pieces.append((t, dur, pts[i], u, s0, v0, a))
                t += dur
    return pieces, arrive, leave


def _split_caps(pts, dwell, halt, caps, speed):
    """The vertices with the capped stretches' ends inserted; the speed of each leg; each
    given vertex's index among the new ones. ``caps``: (vertex, half-length m, m/s)."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    spans = [(max(arc[i] - h, 0.0), min(arc[i] + h, arc[-1]), c) for i, h, c in caps]
    cuts = sorted({x for a, b, _ in spans for x in (a, b)} - set(arc.tolist()))
    at = np.concatenate([arc, cuts])
    order = np.argsort(at, kind="stable")
    at = at[order]
    keep = np.concatenate([[True], np.diff(at) > MERGE_M])  # cuts on a vertex: the vertex
    new_of = np.empty(len(at), int)
    new_of[order] = np.cumsum(keep) - 1
    orig = new_of[:len(arc)]
    ext_at = at[keep]
    leg = np.searchsorted(arc, ext_at, side="right").clip(1, len(arc) - 1) - 1
    f = ((ext_at - arc[leg]) / np.maximum(arc[leg + 1] - arc[leg], 1e-12))[:, None]
    ext = pts[leg] + f * (pts[leg + 1] - pts[leg])
    ext[orig] = pts
    ext_dwell, ext_halt = np.zeros(len(ext)), np.zeros(len(ext), bool)
    ext_dwell[orig], ext_halt[orig] = dwell, halt
    mid = (ext_at[:-1] + ext_at[1:]) / 2.0
    leg_speed = np.full(len(ext) - 1, float(speed))
    for a, b, c in spans:
        inside = (mid > a) & (mid < b)
        leg_speed[inside] = np.minimum(leg_speed[inside], c)
    return ext, ext_dwell, ext_halt, leg_speed, orig


def timeline(vertices_m: np.ndarray, dwell_s: np.ndarray, speed_m_s: float,
             accel_m_s2: float, stop: np.ndarray | None = None,
             caps: tuple[tuple[int, float, float], ...] = ()) -> Timeline:
    """The reference of the module docstring through ``vertices_m`` (K, 3) with ``dwell_s``;
    it comes to rest where ``stop`` (default: where it dwells); ``caps`` (vertex index,
    half-length m, speed m/s) are its slow stretches."""
    pts = np.asarray(vertices_m, float)
    dwell = np.asarray(dwell_s, float).copy()
    halt = (dwell > 0.0) if stop is None else (np.asarray(stop, bool) | (dwell > 0.0))
    keep = [0]
    for i in range(1, len(pts)):  # merge coincident vertices, adding their dwells
        if np.linalg.norm(pts[i] - pts[keep[-1]]) < MERGE_M:
            dwell[keep[-1]] += dwell[i]
            halt[keep[-1]] |= halt[i]
        else:
            keep.append(i)
    pts, dwell, halt = pts[keep], dwell[keep], halt[keep]
    if len(pts) < 2:
        pts = np.vstack([pts, pts + np.array([MERGE_M * 10, 0.0, 0.0])])
        dwell, halt = np.append(dwell, 0.0), np.append(halt, True)
    group = np.searchsorted(keep, np.arange(len(vertices_m)), side="right") - 1
    ext, ext_dwell, ext_halt, leg_speed, orig = _split_caps(
        pts, dwell, halt, [(int(group[i]), h, c) for i, h, c in caps if h > 0.0], speed_m_s)
    vj = junction_speeds(ext, ext_halt, leg_speed, accel_m_s2)
    pieces, ext_arrive, ext_leave = _pieces(ext, ext_dwell, vj, leg_speed, accel_m_s2)
    arrive, leave = ext_arrive[orig], ext_leave[orig]
    total = pieces[-1][0] + pieces[-1][1]
    t = np.append(np.arange(0.0, total, 1.0 / SAMPLE_HZ), total)
    t0 = np.array([p[0] for p in pieces])
    k = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(pieces) - 1)
    tau = np.minimum(t - t0[k], np.array([p[1] for p in pieces])[k])[:, None]
    p0 = np.array([p[2] for p in pieces])[k]
    u = np.array([p[3] for p in pieces])[k]
    s0, v0, a = (np.array([p[j] for p in pieces])[k][:, None] for j in (4, 5, 6))
    pos = p0 + u * (s0 + v0 * tau + 0.5 * a * tau**2)
    vel = u * (v0 + a * tau)
    acc = u * a
    vel[-1] = acc[-1] = 0.0
    # expand vertex times back to the caller's vertices (merged ones share the times)
    full_arrive = np.zeros(len(vertices_m))
    full_leave = np.zeros(len(vertices_m))
    j = 0
    for i in range(len(vertices_m)):
        if j + 1 < len(keep) and i >= keep[j + 1]:
            j += 1
        full_arrive[i], full_leave[i] = arrive[min(j, len(arrive) - 1)], leave[
            min(j, len(leave) - 1)]
    return Timeline(t, pos, vel, acc, np.asarray(vertices_m, float), full_arrive, full_leave)
