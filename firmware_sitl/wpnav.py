"""Jerk-limited S-curve waypoint navigation, after ArduPilot's AC_WPNav 4.1+ (SCurve, SplineCurve).

A leg is a path (straight line, Hermite spline or circular arc) flown with a rest-to-rest
time law ``s(t)`` along its arc length. The time law is ArduPilot's seven-phase S-curve: the
jerk rises and falls as a raised cosine over ``JERK_RISE_S`` (so the snap is bounded and
jerk, acceleration and velocity are continuous), holds at most ``jerk`` between, the
acceleration holds at most ``accel``, the speed at most ``speed``; the deceleration mirrors
the acceleration.

Corners ("fast waypoints", AC_WPNav ``advance_target_along_track``): the next leg's S-curve is
started before the current one has ended and the two are added, so the vehicle decelerates
along the old leg while it accelerates along the new one and cuts the corner without stopping.
The overlap is the longest for which the point halfway through it (where the waypoint counts
as reached) is within the waypoint radius of the corner, the summed speed never exceeds the
legs' cruise speed and the summed acceleration never exceeds the cornering acceleration.
ArduPilot searches the same overlap step by step in flight; here it is found once per corner
by bisection, checked on samples across the whole overlap (ArduPilot checks its midpoint).

Units: NED metres, m/s, m/s^2, m/s^3; times are simulation seconds.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from firmware_sitl.control import PositionTarget
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.navigation import line_speed_m_s

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
# Jerk rise time: ArduPilot derives the snap limit from the attitude input time constant,
# snap = jerk * pi / (2 * ATC_INPUT_TC) / 2, which with ATC_INPUT_TC 0.15 s is a 0.3 s rise.
JERK_RISE_S = 0.3


def _add(a: Vec3, b: Vec3, k: float = 1.0) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@dataclass(frozen=True, slots=True)
class NavLimits:
    """The WPNAV_* parameters in SI units (ArduPilot stores them in cm)."""

    speed_m_s: float
    speed_up_m_s: float
    speed_down_m_s: float
    accel_m_s2: float
    accel_corner_m_s2: float
    jerk_m_s3: float
    radius_m: float


# -- the one-dimensional S-curve ----------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Segment:
    """jerk(tau) = jerk_m_s3 * (c0 + c1 cos(pi tau / rise)), tau from the segment start."""

    t0_s: float
    jerk_m_s3: float
    c0: float
    c1: float
    a0: float
    v0: float
    s0: float

    def at(self, tau: float, rise_s: float) -> tuple[float, float, float, float]:
        j, c0, c1 = self.jerk_m_s3, self.c0, self.c1
        b = math.pi / rise_s
        sn, cs = math.sin(b * tau), math.cos(b * tau)
        a0, v0 = self.a0, self.v0
        jerk = j * (c0 + c1 * cs)
        acc = a0 + j * (c0 * tau + c1 * sn / b)
        vel = v0 + a0 * tau + j * (c0 * tau * tau / 2 + c1 * (1.0 - cs) / (b * b))
        pos = (self.s0 + v0 * tau + a0 * tau * tau / 2
               + j * (c0 * tau ** 3 / 6 + c1 * (tau / (b * b) - sn / b ** 3)))
        return pos, vel, acc, jerk


def _accel_phase(dv: float, accel: float, jerk: float, rise: float) -> tuple[float, float, float]:
    """(peak jerk, constant-jerk time, constant-acceleration time) to gain ``dv`` from rest."""
    j = min(jerk, accel / rise)
    if dv <= 2.0 * j * rise * rise:  # no time at constant jerk: a smaller jerk pulse
        return dv / (2.0 * rise * rise), 0.0, 0.0
    tc_max = accel / j - rise
    if dv <= j * (rise + tc_max) * (2 * rise + tc_max):
        tc = (-3.0 * rise + math.sqrt(rise * rise + 4.0 * dv / j)) / 2.0
        return j, max(0.0, tc), 0.0
    peak = j * (rise + tc_max)
    return j, tc_max, dv / peak - (2 * rise + tc_max)


def _phase_time(dv: float, accel: float, jerk: float, rise: float) -> float:
    _, tc, ta = _accel_phase(dv, accel, jerk, rise)
    return 2 * (2 * rise + tc) + ta if dv > 0 else 0.0


@dataclass(frozen=True, slots=True)
class SCurve:
    """Rest-to-rest jerk-limited profile over ``length_m``: ``at(tau)`` -> s, v, a, jerk."""

    length_m: float
    cruise_m_s: float
    duration_s: float
    accel_time_s: float  # end of the acceleration (ArduPilot's time_turn_in)
    rise_s: float
    segments: tuple[_Segment, ...]
    starts: tuple[float, ...]

    def at(self, tau: float) -> tuple[float, float, float, float]:
        if tau <= 0.0 or not self.segments:
            return 0.0, 0.0, 0.0, 0.0
        if tau >= self.duration_s:
            return self.length_m, 0.0, 0.0, 0.0
        i = bisect.bisect_right(self.starts, tau) - 1
        seg = self.segments[i]
        return seg.at(tau - seg.t0_s, self.rise_s)


def scurve(length_m: float, speed_m_s: float, accel_m_s2: float, jerk_m_s3: float,
           rise_s: float = JERK_RISE_S) -> SCurve:
    """The fastest rest-to-rest S-curve over ``length_m`` within the limits."""
    if length_m <= 1e-9:
        return SCurve(0.0, 0.0, 0.0, 0.0, rise_s, (), ())
    vp = speed_m_s
    if vp * _phase_time(vp, accel_m_s2, jerk_m_s3, rise_s) > length_m:
        lo, hi = 0.0, vp
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if mid * _phase_time(mid, accel_m_s2, jerk_m_s3, rise_s) > length_m:
                hi = mid
            else:
                lo = mid
        vp = lo
    j, tc, ta = _accel_phase(vp, accel_m_s2, jerk_m_s3, rise_s)
    t_acc = _phase_time(vp, accel_m_s2, jerk_m_s3, rise_s)
    cruise = max(0.0, (length_m - vp * t_acc) / vp)
    pulse = ((0.5, -0.5, rise_s), (1.0, 0.0, tc), (0.5, 0.5, rise_s))
    plan: list[tuple[float, float, float, float]] = []  # (jerk, c0, c1, duration)
    for sign in (1.0, -1.0):  # accelerate, then (after the cruise) decelerate
        plan += [(sign * j, c0, c1, d) for c0, c1, d in pulse]
        plan.append((0.0, 0.0, 0.0, ta))
        plan += [(-sign * j, c0, c1, d) for c0, c1, d in pulse]
        if sign > 0:
            plan.append((0.0, 0.0, 0.0, cruise))
    segments: list[_Segment] = []
    t = a = v = s = 0.0
    for jerk, c0, c1, d in plan:
        if d <= 0.0:
            continue
        seg = _Segment(t, jerk, c0, c1, a, v, s)
        segments.append(seg)
        s, v, a, _ = seg.at(d, rise_s)
        t += d
    return SCurve(length_m, vp, t, t_acc, rise_s, tuple(segments),
                  tuple(sg.t0_s for sg in segments))


# -- paths: position and derivatives with respect to arc length ----------------------------------
PathPoint = tuple[Vec3, Vec3, Vec3, Vec3]  # p, dp/ds, d2p/ds2, d3p/ds3


@dataclass(frozen=True, slots=True)
class StraightPath:
    start: Vec3
    end: Vec3

    @property
    def length_m(self) -> float:
        return _norm(_add(self.end, self.start, -1.0))

    @property
    def max_curvature_1_m(self) -> float:
        return 0.0

    def at(self, s: float) -> PathPoint:
        d = self.length_m
        if d < 1e-9:
            return self.start, ZERO, ZERO, ZERO
        u = _add(self.end, self.start, -1.0)
        u = (u[0] / d, u[1] / d, u[2] / d)
        return _add(self.start, u, s), u, ZERO, ZERO


@dataclass(frozen=True, slots=True)
class CirclePath:
    """A horizontal arc around ``centre``: ``sweep_rad`` > 0 clockwise seen from above (NED)."""

    centre: Vec3
    radius_m: float
    start_angle_rad: float  # bearing of the start point from the centre (0 north, +pi/2 east)
    sweep_rad: float

    @property
    def start(self) -> Vec3:
        return self.at(0.0)[0]

    @property
    def end(self) -> Vec3:
        return self.at(self.length_m)[0]

    @property
    def length_m(self) -> float:
        return abs(self.sweep_rad) * self.radius_m

    @property
    def max_curvature_1_m(self) -> float:
        return 1.0 / self.radius_m

    def at(self, s: float) -> PathPoint:
        r, k = self.radius_m, 1.0 if self.sweep_rad >= 0 else -1.0
        th = self.start_angle_rad + k * s / r
        c, sn = math.cos(th), math.sin(th)
        p = (self.centre[0] + r * c, self.centre[1] + r * sn, self.centre[2])
        return (p, (-k * sn, k * c, 0.0), (-c / r, -sn / r, 0.0),
                (k * sn / (r * r), -k * c / (r * r), 0.0))


class HermitePath:
    """A cubic Hermite segment from ``start`` to ``end`` with end tangents ``m0``, ``m1``
    (parameter units, Catmull-Rom: half the chord of the neighbours), as AC_WPNav's
    SplineCurve; flown by arc length through a table of 200 chords."""

    N = 200

    def __init__(self, start: Vec3, end: Vec3, m0: Vec3, m1: Vec3) -> None:
        self.start, self.end, self.m0, self.m1 = start, end, m0, m1
        us = [i / self.N for i in range(self.N + 1)]
        pts = [self._eval(u)[0] for u in us]
        acc = [0.0]
        for a, b in zip(pts, pts[1:], strict=False):
            acc.append(acc[-1] + _norm(_add(b, a, -1.0)))
        self._u, self._s = us, acc
        self.length_m = acc[-1]
        self.max_curvature_1_m = max(_norm(self._frame(u)[2]) for u in us)

    def _eval(self, u: float) -> tuple[Vec3, Vec3, Vec3]:
        p0, p1, m0, m1 = self.start, self.end, self.m0, self.m1
        u2, u3 = u * u, u * u * u
        h = (2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2)
        dh = (6 * u2 - 6 * u, 3 * u2 - 4 * u + 1, -6 * u2 + 6 * u, 3 * u2 - 2 * u)
        ddh = (12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2)

        def comb(w: tuple[float, float, float, float]) -> Vec3:
            return tuple(w[0] * p0[i] + w[1] * m0[i] + w[2] * p1[i] + w[3] * m1[i]
                         for i in range(3))  # type: ignore[return-value]

        return comb(h), comb(dh), comb(ddh)

    def _frame(self, u: float) -> tuple[Vec3, Vec3, Vec3]:
        """Point, unit tangent and curvature vector d2p/ds2 at parameter ``u``."""
        p, d1, d2 = self._eval(u)
        speed = max(_norm(d1), 1e-9)
        t = (d1[0] / speed, d1[1] / speed, d1[2] / speed)
        along = _dot(d2, t)
        k = tuple((d2[i] - along * t[i]) / (speed * speed) for i in range(3))
        return p, t, k  # type: ignore[return-value]

    def _param(self, s: float) -> float:
        s = min(max(s, 0.0), self.length_m)
        i = min(bisect.bisect_right(self._s, s), len(self._s) - 1)
        s0, s1 = self._s[i - 1], self._s[i]
        f = 0.0 if s1 <= s0 else (s - s0) / (s1 - s0)
        return self._u[i - 1] + f * (self._u[i] - self._u[i - 1])

    def at(self, s: float) -> PathPoint:
        ds = 1e-3 * max(self.length_m, 1e-3)
        p, t, k = self._frame(self._param(s))
        _, _, k2 = self._frame(self._param(s + ds))
        _, _, k1 = self._frame(self._param(s - ds))
        dk = tuple((k2[i] - k1[i]) / (2 * ds) for i in range(3))
        return p, t, k, dk  # type: ignore[return-value]


Path = StraightPath | CirclePath | HermitePath


def catmull_rom(prev: Vec3 | None, start: Vec3, end: Vec3, nxt: Vec3 | None) -> HermitePath:
    """The spline segment ``start`` -> ``end`` with Catmull-Rom tangents from the neighbours
    (a missing neighbour: the chord, so the curve leaves or enters along the straight leg)."""
    chord = _add(end, start, -1.0)
    m0 = chord if prev is None else _add(end, prev, -1.0)
    m1 = chord if nxt is None else _add(nxt, start, -1.0)
    if prev is not None:
        m0 = (m0[0] / 2, m0[1] / 2, m0[2] / 2)
    if nxt is not None:
        m1 = (m1[0] / 2, m1[1] / 2, m1[2] / 2)
    return HermitePath(start, end, m0, m1)


# -- legs: a path flown with an S-curve from a start time -------------------------------------
@dataclass(frozen=True, slots=True)
class Leg:
    path: Path
    profile: SCurve
    t0_s: float

    @property
    def end_s(self) -> float:
        return self.t0_s + self.profile.duration_s

    def state(self, t_s: float) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """Displacement from the path's start, velocity, acceleration, jerk at ``t_s``."""
        s, sd, sdd, sddd = self.profile.at(t_s - self.t0_s)
        p, t, k, dk = self.path.at(s)
        p0 = self.path.start
        disp = (p[0] - p0[0], p[1] - p0[1], p[2] - p0[2])
        vel = (t[0] * sd, t[1] * sd, t[2] * sd)
        sd2 = sd * sd
        acc = tuple(k[i] * sd2 + t[i] * sdd for i in range(3))
        jerk = tuple(dk[i] * sd2 * sd + 3 * k[i] * sd * sdd + t[i] * sddd for i in range(3))
        return disp, vel, acc, jerk  # type: ignore[return-value]

    def remaining(self, t_s: float) -> tuple[Vec3, Vec3, Vec3, Vec3]:
        """Like ``state`` but the displacement is measured from the path's end (<= 0 ahead)."""
        disp, vel, acc, jerk = self.state(t_s)
        p0, p1 = self.path.start, self.path.end
        return (disp[0] - (p1[0] - p0[0]), disp[1] - (p1[1] - p0[1]),
                disp[2] - (p1[2] - p0[2])), vel, acc, jerk


def leg_speed(path: Path, lim: NavLimits) -> float:
    """Cruise speed along ``path``: horizontal, climb and descent limits as components, and
    the lateral acceleration on curves (WPNAV_ACCEL, as SplineCurve) bounded."""
    p0, p1 = path.start, path.end
    d = _norm(_add(p1, p0, -1.0))
    v = lim.speed_m_s
    if isinstance(path, StraightPath) and d > 1e-9:
        u = ((p1[0] - p0[0]) / d, (p1[1] - p0[1]) / d, (p1[2] - p0[2]) / d)
        v = line_speed_m_s(u, lim.speed_m_s, lim.speed_up_m_s, lim.speed_down_m_s)
    elif isinstance(path, HermitePath) and d > 1e-9 and abs(p1[2] - p0[2]) > 1e-9:
        rate = lim.speed_up_m_s if p1[2] < p0[2] else lim.speed_down_m_s
        v = min(v, rate * path.length_m / abs(p1[2] - p0[2]))
    k = path.max_curvature_1_m
    if k > 1e-9:
        v = min(v, math.sqrt(lim.accel_m_s2 / k))
    return max(v, 0.05)


def make_leg(path: Path, lim: NavLimits, t0_s: float, speed_m_s: float | None = None) -> Leg:
    v = leg_speed(path, lim) if speed_m_s is None else speed_m_s
    return Leg(path, scurve(path.length_m, v, lim.accel_m_s2, lim.jerk_m_s3), t0_s)


def blend_overlap(current: Leg, nxt_path: Path, nxt_profile: SCurve, lim: NavLimits,
                  max_overlap_s: float = math.inf) -> float:
    """Overlap (s) of the next leg's S-curve with the end of the current one at the corner."""
    p1, p2 = current.profile, nxt_profile
    if p1.duration_s <= 0.0 or p2.duration_s <= 0.0:
        return 0.0
    top = min(max_overlap_s, 0.5 * p1.duration_s, 0.5 * p2.duration_s,
              p1.accel_time_s + p2.accel_time_s)
    speed_cap = max(p1.cruise_m_s, p2.cruise_m_s) * 1.001 + 1e-6
    accel_cap = 0.99 * lim.accel_corner_m_s2  # a margin for what falls between the samples
    t_end = current.end_s
    nxt = Leg(nxt_path, nxt_profile, 0.0)

    def ok(overlap: float) -> bool:
        start = t_end - overlap
        mid, *_ = current.remaining(t_end - overlap / 2)
        if _norm(_add(mid, nxt.state(overlap / 2)[0])) > lim.radius_m:
            return False
        for k in range(25):
            tau = overlap * k / 24
            _, v1, a1, _ = current.remaining(start + tau)
            _, v2, a2, _ = nxt.state(tau)
            if _norm(_add(v1, v2)) > speed_cap or _norm(_add(a1, a2)) > accel_cap:
                return False
        return True

    if top <= 0.0:
        return 0.0
    if ok(top):
        return top
    lo, hi = 0.0, top
    for _ in range(22):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return lo


# -- the goal the mission runner flies ------------------------------------------------------------
class PathGoal:
    """Fly ``leg``; the tail of ``previous`` (a corner being cut) is added until it ends.

    With ``following`` (a fast waypoint: the next leg, planned to start before this one ends)
    the next leg's S-curve is added from its start, and the goal is finished at ``switch_s``,
    halfway through the overlap, as ArduPilot's ``reached_destination`` for fast waypoints;
    otherwise once the leg has ended and the vehicle is within ``accept_radius_m`` of its end.
    """

    def __init__(self, leg: Leg, yaw_rad: float, accept_radius_m: float,
                 previous: Leg | None = None, following: Leg | None = None,
                 switch_s: float | None = None) -> None:
        self.leg, self.yaw, self.accept = leg, yaw_rad, accept_radius_m
        self.previous, self.following, self.switch_s = previous, following, switch_s
        self.start = leg.path.start
        self.end = leg.path.end

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        disp, vel, acc, jerk = self.leg.state(t_s)
        pos = _add(self.start, disp)
        prev, nxt = self.previous, self.following
        if prev is not None:
            if t_s >= prev.end_s:
                self.previous = None
            else:
                d2, v2, a2, j2 = prev.remaining(t_s)
                pos, vel, acc, jerk = _add(pos, d2), _add(vel, v2), _add(acc, a2), _add(jerk, j2)
        if nxt is not None and t_s > nxt.t0_s:
            d2, v2, a2, j2 = nxt.state(t_s)
            pos, vel, acc, jerk = _add(pos, d2), _add(vel, v2), _add(acc, a2), _add(jerk, j2)
        return PositionTarget(pos, vel, acc, self.yaw, 0.0, jerk)

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        if self.switch_s is not None:
            return t_s >= self.switch_s
        if t_s < self.leg.end_s or (self.previous is not None and t_s < self.previous.end_s):
            return False
        return _norm(_add(est.position_ned_m, self.end, -1.0)) <= self.accept
