"""Navigation goals that produce a ``PositionTarget`` for the position loop at every step.

A goal is a small object with ``target(t_s, est)`` and ``finished(t_s, est)``. The modes choose
goals; the goals know nothing of modes. All positions are local NED metres from the origin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sitl.control import PositionTarget
from firmware_sitl.estimator import NavEstimate

Vec3 = tuple[float, float, float]


def distance(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    horizontal_m_s: float
    up_m_s: float
    down_m_s: float
    accel_m_s2: float


def line_speed_m_s(u: Vec3, horizontal_m_s: float, up_m_s: float, down_m_s: float) -> float:
    """Largest speed (m/s) along the unit NED direction ``u`` whose horizontal, climb and
    descent components stay within their limits."""
    horiz = math.hypot(u[0], u[1])
    caps = [horizontal_m_s / horiz if horiz > 1e-9 else math.inf]
    if u[2] < -1e-9:
        caps.append(up_m_s / -u[2])
    elif u[2] > 1e-9:
        caps.append(down_m_s / u[2])
    return min(caps)


class HoldGoal:
    """Hold a point and a heading."""

    def __init__(self, point: Vec3, yaw_rad: float) -> None:
        self.point, self.yaw = point, yaw_rad
        self._target: PositionTarget | None = None

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        # the same (immutable) target while point and yaw are the same objects: the vehicle's
        # step then reuses its packed setpoint
        tg = self._target
        if tg is None or tg.position_ned_m is not self.point or tg.yaw_rad is not self.yaw:
            self._target = tg = PositionTarget(self.point, yaw_rad=self.yaw)
        return tg

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        return True


class LineGoal:
    """Fly a straight line from rest to rest with a trapezoidal speed profile.

    The line speed is the largest that keeps the horizontal, climb and descent components
    within their limits; acceleration is limited along the line.
    """

    def __init__(self, start: Vec3, end: Vec3, limits: SpeedLimits, t0_s: float,
                 yaw_rad: float, accept_radius_m: float = 1.0) -> None:
        self.start, self.end, self.t0, self.yaw = start, end, t0_s, yaw_rad
        self.accept = accept_radius_m
        self._at_end: PositionTarget | None = None  # the target once the profile has ended
        d = distance(start, end)
        self.length = d
        if d < 1e-6:
            self.u = (0.0, 0.0, 0.0)
            self.v = self.a = 1.0
            self.t_acc = self.duration = 0.0
            return
        u = ((end[0] - start[0]) / d, (end[1] - start[1]) / d, (end[2] - start[2]) / d)
        self.u = u
        v = line_speed_m_s(u, limits.horizontal_m_s, limits.up_m_s, limits.down_m_s)
        a = limits.accel_m_s2
        if d < v * v / a:  # triangular profile
            v = math.sqrt(d * a)
        self.v, self.a = v, a
        self.t_acc = v / a
        self.duration = d / v + self.t_acc

    def _progress(self, tau: float) -> tuple[float, float, float]:
        """Arc length, speed and acceleration along the line at ``tau`` s after the start."""
        v, a, ta, T = self.v, self.a, self.t_acc, self.duration
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau >= T:
            return self.length, 0.0, 0.0
        if tau < ta:
            return 0.5 * a * tau * tau, a * tau, a
        if tau <= T - ta:
            return 0.5 * a * ta * ta + v * (tau - ta), v, 0.0
        rem = T - tau
        return self.length - 0.5 * a * rem * rem, a * rem, -a

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        tau = t_s - self.t0
        end = self._at_end
        if end is not None and tau >= self.duration and tau > 0.0 and end.yaw_rad is self.yaw:
            return end  # at rest at the end: the same target from now on
        s, sd, sdd = self._progress(tau)
        u, p0 = self.u, self.start
        tg = PositionTarget(
            (p0[0] + u[0] * s, p0[1] + u[1] * s, p0[2] + u[2] * s),
            (u[0] * sd, u[1] * sd, u[2] * sd),
            (u[0] * sdd, u[1] * sdd, u[2] * sdd),
            self.yaw,
        )
        if tau >= self.duration and tau > 0.0:
            self._at_end = tg
        return tg

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        return (t_s - self.t0 >= self.duration
                and distance(est.position_ned_m, self.end) <= self.accept)


class VelocityGoal:
    """Fly a commanded NED velocity: the target point moves with it (ArduCopter's carrot).

    The target velocity slews toward the command at the acceleration limit; the target point
    is kept within a leash of the vehicle so that a blocked vehicle does not wind up.
    """

    LEASH_M = 4.0

    def __init__(self, start: Vec3, yaw_rad: float, accel_m_s2: float, t0_s: float) -> None:
        self.point = list(start)
        self.vel = [0.0, 0.0, 0.0]
        self.acc = [0.0, 0.0, 0.0]
        self.command: Vec3 = (0.0, 0.0, 0.0)
        self.yaw, self.yaw_rate = yaw_rad, 0.0
        self.accel = accel_m_s2
        self._t = t0_s

    def set_velocity(self, v_ned: Vec3, yaw_rate_rad_s: float = 0.0) -> None:
        self.command, self.yaw_rate = v_ned, yaw_rate_rad_s

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        dt, self._t = max(0.0, t_s - self._t), t_s
        dv = [c - v for c, v in zip(self.command, self.vel, strict=True)]
        n = math.sqrt(sum(x * x for x in dv))
        step = self.accel * dt
        k = 1.0 if n <= step or n == 0.0 else step / n
        self.acc = [x * k / dt if dt > 0 else 0.0 for x in dv]
        for i in range(3):
            self.vel[i] += dv[i] * k
            self.point[i] += self.vel[i] * dt
        off = [self.point[i] - est.position_ned_m[i] for i in range(3)]
        m = math.sqrt(sum(x * x for x in off))
        if m > self.LEASH_M:
            self.point = [est.position_ned_m[i] + off[i] * self.LEASH_M / m for i in range(3)]
        self.yaw = math.remainder(self.yaw + self.yaw_rate * dt, math.tau)
        return PositionTarget(tuple(self.point), tuple(self.vel), tuple(self.acc), self.yaw,
                              self.yaw_rate)

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        return all(abs(v) < 0.05 for v in self.vel) and all(c == 0.0 for c in self.command)


class BrakeGoal:
    """Stop from where the vehicle is, along the velocity it has, and hold where it stopped.

    The deceleration ramps at ``jerk_m_s3`` from ``decel0_m_s2`` (the reference's; negative
    while it was still speeding up) to ``accel_m_s2`` and back to zero as the speed runs out:
    an S-curve stop, as ArduCopter's position controller shapes a zero velocity target within
    WPNAV_ACCEL and PSC_JERK_XY. From speed v, starting at zero deceleration, it stops after
    v²/(2a) + v·a/(2j).
    """

    def __init__(self, start: Vec3, velocity: Vec3, yaw_rad: float, accel_m_s2: float,
                 jerk_m_s3: float, t0_s: float, decel0_m_s2: float = 0.0) -> None:
        speed = math.sqrt(sum(c * c for c in velocity))
        moving = speed > 1e-6
        self.start, self.yaw, self._t = start, yaw_rad, t0_s
        self.u: Vec3 = (velocity[0] / speed, velocity[1] / speed, velocity[2] / speed) \
            if moving else (0.0, 0.0, 0.0)
        self.speed_m_s = speed if moving else 0.0
        self.accel, self.jerk = accel_m_s2, jerk_m_s3
        self.decel_m_s2 = max(-accel_m_s2, min(accel_m_s2, decel0_m_s2))
        self.s_m = 0.0  # distance along u so far
        self._rest: PositionTarget | None = None

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        if self._rest is not None:
            return self._rest
        dt, self._t = max(0.0, t_s - self._t), t_s
        w, d0 = self.speed_m_s, self.decel_m_s2
        j = self.jerk
        if d0 > 0.0 and w <= d0 * d0 / (2.0 * j):  # ramping out: d and w reach zero together
            d = max(0.0, d0 - j * dt)
            w_new = min(w, d * d / (2.0 * j))
        else:  # up at the jerk limit to the acceleration limit
            d = min(self.accel, d0 + j * dt)
            w_new = max(0.0, w - d * dt)
        self.s_m += 0.5 * (w + w_new) * dt
        self.speed_m_s, self.decel_m_s2 = w_new, d
        u, p0, s = self.u, self.start, self.s_m
        point = (p0[0] + u[0] * s, p0[1] + u[1] * s, p0[2] + u[2] * s)
        if w_new == 0.0:
            self._rest = PositionTarget(point, yaw_rad=self.yaw)
            return self._rest
        jerk = -(d - d0) / dt if dt > 0.0 else 0.0
        return PositionTarget(point, (u[0] * w_new, u[1] * w_new, u[2] * w_new),
                              (-u[0] * d, -u[1] * d, -u[2] * d), self.yaw, 0.0,
                              (u[0] * jerk, u[1] * jerk, u[2] * jerk))

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        return self._rest is not None


class StreamGoal:
    """Follow streamed GUIDED setpoints (position + velocity + acceleration + yaw).

    Between two setpoints (25-50 Hz) the last one is extrapolated with its velocity,
    acceleration and estimated jerk, so the 250 Hz loop sees a smooth reference. A stream that
    stalls (a companion descheduled for a few frames) is carried on like that for up to
    ``carry_on_s`` (GUID_CARRY_ON). After that the vehicle brakes from where it is, along the
    velocity it has, within ``brake_accel_m_s2`` (WPNAV_ACCEL) and ``brake_jerk_m_s3``
    (PSC_JERK_XY), and holds the point where it stopped (``BrakeGoal``: ArduCopter's stop on a
    stale velocity target, whose velocity goes to zero through the position controller's
    shaping; no return to an earlier point) until the stream resumes or GUID_TIMEOUT sends it
    to LOITER, which holds there.
    """

    def __init__(self, target: PositionTarget, received_s: float, carry_on_s: float,
                 brake_accel_m_s2: float, brake_jerk_m_s3: float) -> None:
        self.last, self.received_s = target, received_s
        self.carry_on_s = carry_on_s
        self.brake_accel_m_s2, self.brake_jerk_m_s3 = brake_accel_m_s2, brake_jerk_m_s3
        self.brake: BrakeGoal | None = None  # the stop, once the stream went stale

    def update(self, target: PositionTarget, received_s: float) -> None:
        """Take a new setpoint; the reference jerk and yaw acceleration are estimated from
        successive accelerations and yaw rates (MAVLink setpoints carry neither)."""
        dt = received_s - self.received_s
        if 0.0 < dt <= 0.25:
            a0, a1 = self.last.acceleration_ned_m_s2, target.acceleration_ned_m_s2
            jerk = ((a1[0] - a0[0]) / dt, (a1[1] - a0[1]) / dt, (a1[2] - a0[2]) / dt)
            yaw_accel = (target.yaw_rate_rad_s - self.last.yaw_rate_rad_s) / dt
            target = PositionTarget(target.position_ned_m, target.velocity_ned_m_s,
                                    target.acceleration_ned_m_s2, target.yaw_rad,
                                    target.yaw_rate_rad_s, jerk, yaw_accel)
        self.last, self.received_s = target, received_s
        self.brake = None

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        age = max(0.0, t_s - self.received_s)
        if age == 0.0:
            return self.last
        if age > self.carry_on_s:  # stale: brake along the vehicle's velocity, hold at rest
            if self.brake is None:
                self.brake = self._start_brake(t_s, est)
            return self.brake.target(t_s, est)
        last, tau = self.last, age
        p, v, a, j = (last.position_ned_m, last.velocity_ned_m_s, last.acceleration_ned_m_s2,
                      last.jerk_ned_m_s3)
        return PositionTarget(
            tuple(p[i] + (v[i] + (0.5 * a[i] + j[i] * tau / 6.0) * tau) * tau for i in range(3)),
            tuple(v[i] + (a[i] + 0.5 * j[i] * tau) * tau for i in range(3)),
            tuple(a[i] + j[i] * tau for i in range(3)),
            self._yaw(tau),
            last.yaw_rate_rad_s + last.yaw_accel_rad_s2 * tau,
            j,
            last.yaw_accel_rad_s2,
        )

    def _yaw(self, tau: float) -> float:
        last = self.last
        return last.yaw_rad + (last.yaw_rate_rad_s + 0.5 * last.yaw_accel_rad_s2 * tau) * tau

    def _start_brake(self, t_s: float, est: NavEstimate) -> BrakeGoal:
        """The stop from the vehicle's estimate; its deceleration starts from the carried-on
        reference's along the velocity, so the acceleration feed-forward does not jump."""
        last, tau = self.last, self.carry_on_s
        a_ref = [a + j * tau for a, j in zip(last.acceleration_ned_m_s2, last.jerk_ned_m_s3,
                                             strict=True)]
        vel = est.velocity_ned_m_s
        speed = math.sqrt(sum(c * c for c in vel))
        along = sum(a * c for a, c in zip(a_ref, vel, strict=True)) / speed \
            if speed > 1e-6 else 0.0
        return BrakeGoal(est.position_ned_m, vel, self._yaw(tau), self.brake_accel_m_s2,
                         self.brake_jerk_m_s3, t_s, -along)

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        return False


class DescendGoal:
    """Descend vertically over a point: fast above ``slow_below_m``, then at landing speed."""

    def __init__(self, point_ne: tuple[float, float], start_down_m: float, yaw_rad: float,
                 fast_m_s: float, slow_m_s: float, t0_s: float, slow_below_m: float = 10.0,
                 ground_down_m: float = 0.0) -> None:
        self.ne, self.yaw = point_ne, yaw_rad
        self.down = start_down_m
        self.fast, self.slow = fast_m_s, slow_m_s
        self.slow_below = slow_below_m
        self.ground = ground_down_m
        self.speed = 0.0
        self._t = t0_s

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        dt, self._t = max(0.0, t_s - self._t), t_s
        height = self.ground - est.position_ned_m[2]
        want = self.fast if height > self.slow_below else self.slow
        self.speed += max(-1.0 * dt, min(1.0 * dt, want - self.speed))
        self.down += self.speed * dt
        # never run the target more than 1.5 m ahead of the vehicle (ground contact stops us)
        self.down = min(self.down, est.position_ned_m[2] + 1.5)
        return PositionTarget((self.ne[0], self.ne[1], self.down), (0.0, 0.0, self.speed),
                              yaw_rad=self.yaw)

    def finished(self, t_s: float, est: NavEstimate) -> bool:
        return False  # ends when the land detector says landed
