"""AUTO mode: runs the mission items one after another, as ArduCopter 4.5 does.

Navigation items: NAV_WAYPOINT (16, param1 hold s), NAV_LOITER_UNLIM (17: hold at the point
until the mode or the current item changes; never reached, as in ArduCopter), NAV_LOITER_TURNS
(18: param1 turns, param3 radius m, negative counter-clockwise, 0 or NaN = 10 m as ArduCopter's
CIRCLE_RADIUS; flies to the nearest point of the circle, circles at CIRCLE_RATE, continues from
where it ends), NAV_LOITER_TIME (19, param1 s), NAV_RETURN_TO_LAUNCH (20), NAV_LAND (21),
NAV_TAKEOFF (22), NAV_SPLINE_WAYPOINT (82, param1 hold s: a Catmull-Rom curve through the
point, as AC_WPNav's SplineCurve) and NAV_DELAY (93, param1 s, then reached; the time-of-day
form, param1 -1, is refused as unsupported). Other items: CONDITION_YAW (115),
DO_JUMP (177), DO_CHANGE_SPEED (178); any other DO_/CONDITION_ item is skipped with a notice.
Latitude and longitude 0 mean "here", altitude 0 on a waypoint means "keep the altitude", as in
ArduPilot. Seq 0 is home and is never flown.

Legs are flown as AC_WPNav 4.1+ does (see wpnav.py): a jerk-limited S-curve at WPNAV_SPEED,
WPNAV_ACCEL and WPNAV_JERK. A waypoint without a hold time followed by another (spline)
waypoint is a "fast waypoint": the next leg starts before this one ends, the corner is cut
within WPNAV_RADIUS with the acceleration within WPNAV_ACCEL_C, and MISSION_ITEM_REACHED is
sent halfway through the turn. The last waypoint, one with a hold time, and one before any
other item (LOITER_*, DELAY, LAND, RTL) are reached at rest within WPNAV_RADIUS. WP_STOP 1
flies the thesis's plain mission instead: straight trapezoidal legs that stop at each waypoint.
DO_JUMP is followed when looking ahead, so a looping mission does not stop at the jump.
"""

from __future__ import annotations

import math

from firmware_sitl.control import PositionTarget
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.navigation import HoldGoal, LineGoal, distance
from firmware_sitl.rtl import RtlSequence
from firmware_sitl.types import MissionItem, Severity
from firmware_sitl.vehicle_view import VehicleView
from firmware_sitl.wpnav import (
    CirclePath,
    Leg,
    NavLimits,
    PathGoal,
    StraightPath,
    blend_overlap,
    catmull_rom,
    leg_speed,
    make_leg,
)

Vec3 = tuple[float, float, float]
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = 16, 17, 18, 19
NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_SPLINE_WAYPOINT, NAV_DELAY = 20, 21, 22, 82, 93
CONDITION_YAW, DO_JUMP, DO_CHANGE_SPEED = 115, 177, 178
POSITION_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
                     NAV_LAND, NAV_TAKEOFF, NAV_SPLINE_WAYPOINT}
NAV_COMMANDS = POSITION_COMMANDS | {NAV_RTL, NAV_DELAY}
PASS_THROUGH = {NAV_WAYPOINT, NAV_SPLINE_WAYPOINT}  # may be flown through without stopping
GLOBAL_FRAMES = {0, 5}  # MAV_FRAME_GLOBAL, GLOBAL_INT: altitude AMSL
RELATIVE_FRAMES = {3, 6}  # GLOBAL_RELATIVE_ALT(_INT): altitude above home
MISSION_FRAME = 2
DEFAULT_CIRCLE_RADIUS_M = 10.0  # ArduCopter CIRCLE_RADIUS default, for LOITER_TURNS radius 0
MAX_CIRCLE_RADIUS_M = 1000.0


def validate_items(items: list[MissionItem]) -> str | None:
    """Reason the vehicle cannot fly this mission, or None when it can."""
    for i, it in enumerate(items):
        if it.seq != i:
            return f"mission item {i} has seq {it.seq}: items must be numbered 0..n-1"
        values = (*it.params, it.latitude_deg, it.longitude_deg, it.altitude_m)
        if i == 0:
            continue
        here = it.latitude_deg == 0.0 and it.longitude_deg == 0.0
        if it.command == NAV_DELAY:
            if not math.isfinite(it.params[0]):
                return f"mission item {i}: NAV_DELAY of {it.params[0]} s"
            if it.params[0] < 0:
                return (f"mission item {i}: NAV_DELAY until a time of day (param1 -1) is not "
                        "supported; give the delay in seconds")
            continue
        if it.command == NAV_RTL or (it.command == NAV_LAND and here):
            continue  # position-free items: QGC writes them in MAV_FRAME_MISSION (2)
        if it.command in POSITION_COMMANDS:
            if it.frame not in GLOBAL_FRAMES | RELATIVE_FRAMES:
                return f"mission item {i}: frame {it.frame} not supported (use 0, 3, 5 or 6)"
            if not all(math.isfinite(x) for x in values[4:]) or abs(it.latitude_deg) > 90 \
                    or abs(it.longitude_deg) > 180:
                return f"mission item {i}: latitude/longitude/altitude out of range or NaN"
            if it.altitude_m > 10000 or it.altitude_m < -1000:
                return f"mission item {i}: altitude {it.altitude_m} m out of range"
            if it.command == NAV_LOITER_TURNS:
                turns, radius = it.params[0], it.params[2]
                if not (math.isfinite(turns) and 0 <= turns <= 255):
                    return f"mission item {i}: LOITER_TURNS of {turns} turns (0..255)"
                if math.isfinite(radius) and abs(radius) > MAX_CIRCLE_RADIUS_M:
                    return f"mission item {i}: LOITER_TURNS radius {radius} m out of range"
        elif it.command < 100:
            return f"mission item {i}: navigation command {it.command} not supported"
        if it.command == DO_JUMP and not 1 <= it.params[0] < len(items):
            return f"mission item {i}: DO_JUMP to {it.params[0]:g} is outside the mission"
    return None


class MissionRunner:
    """Executes the vehicle's mission from ``current_seq``; gives the AUTO position target."""

    def __init__(self, v: VehicleView) -> None:
        self.v = v
        self.current_seq = 0
        self.goal = None
        self.hold_until: float | None = None
        self.jumps_done: dict[int, int] = {}
        self.speed_m_s: float | None = None
        self.yaw: float | None = None
        self.finished = False
        self._land_after = False  # NAV_LAND with a position: fly there first, then descend
        self._circle: CirclePath | None = None  # LOITER_TURNS: circle once at the edge
        self._reach_after_hold = False  # NAV_DELAY: reached when the delay is over
        self._tail: Leg | None = None  # the leg whose corner is being cut
        self._pending: tuple[int, Leg] | None = None  # the next leg, already started ahead

    def start(self, est: NavEstimate, t_s: float, seq: int | None = None) -> None:
        items = self.v.mission()
        if seq is not None:
            self.current_seq = seq
        if self.current_seq < 1 or self.current_seq >= len(items):
            self.current_seq = 1
        self.jumps_done = {}
        self.finished = False
        self.yaw = est.yaw_rad
        self.goal = HoldGoal(est.position_ned_m, est.yaw_rad)
        self._tail = self._pending = self._circle = None
        self._land_after = self._reach_after_hold = False
        self._begin(self.current_seq, est, t_s)

    # -- where items are ----
    def _item_point(self, it: MissionItem, here: Vec3) -> Vec3:
        """The item's NED point; ``here`` is where the vehicle is when the item starts."""
        if it.latitude_deg == 0.0 and it.longitude_deg == 0.0:
            n, e = here[0], here[1]
        else:
            n, e, _ = self.v.geodetic_to_ned(it.latitude_deg, it.longitude_deg, 0.0)
        if it.altitude_m == 0.0 and it.command != NAV_TAKEOFF:
            down = here[2]
        elif it.frame in RELATIVE_FRAMES:
            down = self.v.home_ned()[2] - it.altitude_m
        else:
            down = self.v.origin.altitude_amsl_m - it.altitude_m
        return n, e, down

    def _goal_point(self, est: NavEstimate) -> Vec3:
        g = self.goal
        if isinstance(g, (LineGoal, PathGoal)):
            return g.end
        if isinstance(g, HoldGoal):
            return g.point
        return est.position_ned_m

    def _next_nav(self, seq: int) -> tuple[int, MissionItem, float | None] | None:
        """The navigation item flown after ``seq`` (DO_JUMPs followed on a copy of their
        counters) and the DO_CHANGE_SPEED in force by then, or None at the end."""
        items = self.v.mission()
        jumps = dict(self.jumps_done)
        speed = self.speed_m_s
        nxt = seq + 1
        for _ in range(len(items) * 4 + 8):
            if nxt >= len(items):
                return None
            it = items[nxt]
            if it.command == DO_JUMP:
                done = jumps.get(nxt, 0)
                if it.params[1] < 0 or done < it.params[1]:
                    jumps[nxt] = done + 1
                    nxt = int(it.params[0])
                else:
                    nxt += 1
            elif it.command in NAV_COMMANDS:
                return nxt, it, speed
            else:
                if it.command == DO_CHANGE_SPEED and it.params[1] > 0:
                    speed = it.params[1]
                nxt += 1
        return None

    def _fast_next(self, it: MissionItem, point: Vec3, seq: int
                   ) -> tuple[int, MissionItem, Vec3, float | None] | None:
        """The next waypoint when ``it`` is a fast waypoint (flown through), else None."""
        if it.command not in PASS_THROUGH or it.params[0] > 0 or self.v.params["WP_STOP"]:
            return None
        found = self._next_nav(seq)
        if found is None or found[1].command not in PASS_THROUGH:
            return None
        nseq, nit, speed = found
        npoint = self._item_point(nit, point)
        if distance(point, npoint) < 0.1:
            return None
        return nseq, nit, npoint, speed

    def _limits(self, speed_m_s: float | None = None) -> NavLimits:
        p, lim = self.v.params, self.v.speed_limits()
        speed = speed_m_s or self.speed_m_s or lim.horizontal_m_s
        accel_c = p["WPNAV_ACCEL_C"] or 2.0 * lim.accel_m_s2
        return NavLimits(speed, lim.up_m_s, lim.down_m_s, lim.accel_m_s2, accel_c,
                         p["WPNAV_JERK"], p["WPNAV_RADIUS"])

    def _line_limits(self):
        lim = self.v.speed_limits()
        if self.speed_m_s is None:
            return lim
        return type(lim)(self.speed_m_s, lim.up_m_s, lim.down_m_s, lim.accel_m_s2)

    # -- starting items ----
    def _begin(self, seq: int, est: NavEstimate, t_s: float) -> None:
        """Start item ``seq``, running through non-navigation items immediately."""
        v = self.v
        items = v.mission()
        for _ in range(len(items) * 4 + 8):  # bounded: DO_JUMP loops cannot hang the step
            if seq >= len(items):
                self.finished = True
                self.current_seq = len(items) - 1
                self._keep_tail_goal(HoldGoal(self._goal_point(est), self.yaw or est.yaw_rad))
                v.emit(Severity.INFO, "Mission complete: holding position")
                return
            self.current_seq = seq
            it = items[seq]
            c = it.command
            if c == DO_JUMP:
                target, repeat = int(it.params[0]), int(it.params[1])
                done = self.jumps_done.get(seq, 0)
                if repeat < 0 or done < repeat:
                    self.jumps_done[seq] = done + 1
                    seq = target
                else:
                    seq += 1
                continue
            if c == DO_CHANGE_SPEED:
                if it.params[1] > 0:
                    self.speed_m_s = it.params[1]
                seq += 1
                continue
            if c == CONDITION_YAW:
                angle = math.radians(it.params[0])
                rel = it.params[3] != 0
                direction = -1.0 if it.params[2] < 0 else 1.0
                base = self.yaw if self.yaw is not None else est.yaw_rad
                self.yaw = math.remainder(base + direction * angle if rel else angle, math.tau)
                if isinstance(self.goal, HoldGoal):
                    self.goal = HoldGoal(self.goal.point, self.yaw)
                elif isinstance(self.goal, PathGoal):
                    self.goal.yaw = self.yaw
                seq += 1
                continue
            if c not in NAV_COMMANDS:
                v.emit(Severity.NOTICE, f"Mission item {seq}: command {c} skipped")
                seq += 1
                continue
            self._begin_nav(seq, it, est, t_s)
            return

    def _keep_tail_goal(self, hold: HoldGoal) -> None:
        """Hold ``hold`` — after the cut corner's tail, if one is still being flown."""
        tail, self._tail = self._tail, None
        if tail is None:
            self.goal = hold
        else:
            still = Leg(StraightPath(hold.point, hold.point), tail.profile, math.inf)
            self.goal = PathGoal(still, hold.yaw, self.v.params["WPNAV_RADIUS"], tail)

    def _stop_goal(self, start: Vec3, point: Vec3, t_s: float, est: NavEstimate
                   ) -> LineGoal | PathGoal:
        """A leg that ends at rest: S-curve, or the thesis's trapezoid with WP_STOP 1."""
        radius = self.v.params["WPNAV_RADIUS"]
        tail, self._tail = self._tail, None
        if self.v.params["WP_STOP"] and tail is None:
            return LineGoal(start, point, self._line_limits(), t_s, self._yaw(est), radius)
        leg = make_leg(StraightPath(start, point), self._limits(), t_s)
        return PathGoal(leg, self._yaw(est), radius, tail)

    def _begin_nav(self, seq: int, it: MissionItem, est: NavEstimate, t_s: float) -> None:
        v = self.v
        self.hold_until = None
        start = self._goal_point(est)
        c = it.command
        pending, self._pending = self._pending, None
        if c == NAV_RTL:
            self._tail = None
            self.goal = RtlSequence(v, est, t_s)
            return
        if c == NAV_DELAY:
            self._keep_tail_goal(HoldGoal(start, self._yaw(est)))
            self.hold_until = t_s + it.params[0]
            self._reach_after_hold = True
            return
        if c == NAV_LAND and it.latitude_deg == 0.0 and it.longitude_deg == 0.0:
            self._tail = None
            self.goal = v.descend_goal(est, t_s, (start[0], start[1]))
            return
        point = self._item_point(it, start)
        if c == NAV_LAND:
            self.goal = self._stop_goal(start, (point[0], point[1], start[2]), t_s, est)
            self._land_after = True
            return
        if c == NAV_TAKEOFF:
            self.goal = self._stop_goal(start, (start[0], start[1], min(point[2], start[2])),
                                        t_s, est)
            return
        if c == NAV_LOITER_TURNS:
            self.goal = self._stop_goal(start, self._circle_entry(it, point, start, est), t_s,
                                        est)
            return
        if c in PASS_THROUGH and not (v.params["WP_STOP"] and c == NAV_WAYPOINT):
            self._begin_pass_through(seq, it, start, point, pending, est, t_s)
            return
        self.goal = self._stop_goal(start, point, t_s, est)

    def _begin_pass_through(self, seq: int, it: MissionItem, start: Vec3, point: Vec3,
                            pending: tuple[int, Leg] | None, est: NavEstimate,
                            t_s: float) -> None:
        """A (spline) waypoint: this leg, and the next one started ahead when flown through."""
        tail, self._tail = self._tail, None
        lim = self._limits()
        fast = self._fast_next(it, point, seq)
        if pending is not None and pending[0] == seq:
            leg = pending[1]
        else:
            prev = tail.path.start if tail is not None else None
            leg = self._leg(it, start, point, prev, fast[2] if fast else None, lim, t_s)
        switch = following = None
        if fast is not None:
            nseq, nit, npoint, nspeed = fast
            after = self._fast_next(nit, npoint, nseq)
            nlim = self._limits(nspeed)
            nleg = self._leg(nit, point, npoint, start, after[2] if after else None, nlim, 0.0)
            room = leg.end_s - tail.end_s if tail is not None else math.inf
            overlap = blend_overlap(leg, nleg.path, nleg.profile, nlim, max(0.0, room))
            following = Leg(nleg.path, nleg.profile, leg.end_s - overlap)
            self._pending = (nseq, following)
            switch = leg.end_s - 0.5 * overlap
        self.goal = PathGoal(leg, self._yaw(est), lim.radius_m, tail, following, switch)

    @staticmethod
    def _leg(it: MissionItem, start: Vec3, end: Vec3, prev: Vec3 | None, nxt: Vec3 | None,
             lim: NavLimits, t0_s: float) -> Leg:
        if it.command == NAV_SPLINE_WAYPOINT:
            return make_leg(catmull_rom(prev, start, end, nxt), lim, t0_s)
        return make_leg(StraightPath(start, end), lim, t0_s)

    def _circle_entry(self, it: MissionItem, centre: Vec3, start: Vec3,
                      est: NavEstimate) -> Vec3:
        """Plan the LOITER_TURNS circle; the point of the circle to fly to first."""
        given = it.params[2] if math.isfinite(it.params[2]) else 0.0  # QGC's null: NaN
        radius = abs(given) or DEFAULT_CIRCLE_RADIUS_M
        dn, de = start[0] - centre[0], start[1] - centre[1]
        bearing = math.atan2(de, dn) if math.hypot(dn, de) > 0.1 else self._yaw(est)
        sweep = math.tau * it.params[0] * (-1.0 if given < 0 else 1.0)
        self._circle = CirclePath(centre, radius, bearing, sweep)
        return self._circle.start

    def _yaw(self, est: NavEstimate) -> float:
        return self.yaw if self.yaw is not None else est.yaw_rad

    # -- per step ----
    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        g = self.goal
        if g is None:
            self.goal = g = HoldGoal(est.position_ned_m, est.yaw_rad)
        if not self.finished and isinstance(g, (LineGoal, PathGoal)) and g.finished(t_s, est):
            self._reached(t_s, est)
        elif self.hold_until is not None and t_s >= self.hold_until:
            self.hold_until = None
            if self._reach_after_hold:
                self._reach_after_hold = False
                self.v.mission_item_reached(self.current_seq)
            self._begin(self.current_seq + 1, est, t_s)
        return self.goal.target(t_s, est)

    def _reached(self, t_s: float, est: NavEstimate) -> None:
        v = self.v
        it = v.mission()[self.current_seq]
        g = self.goal
        if isinstance(g, PathGoal) and g.switch_s is not None:  # fast waypoint: next leg now
            v.mission_item_reached(self.current_seq)
            self._tail = g.leg
            self._begin(self.current_seq + 1, est, t_s)
            return
        end = g.end
        if self._circle is not None:  # LOITER_TURNS: at the edge, now circle
            circle, self._circle = self._circle, None
            lim = self._limits()
            rate = math.radians(v.params["CIRCLE_RATE"]) * circle.radius_m
            leg = make_leg(circle, lim, t_s, min(leg_speed(circle, lim), rate))
            self.goal = PathGoal(leg, self._yaw(est), lim.radius_m)
            return
        self.goal = HoldGoal(end, self._yaw(est))
        if it.command == NAV_LAND and self._land_after:
            self._land_after = False
            self.goal = v.descend_goal(est, t_s, (end[0], end[1]))
            return
        if it.command == NAV_LOITER_UNLIM:
            return  # ArduCopter never completes it: held until the mode or the item changes
        v.mission_item_reached(self.current_seq)
        hold = it.params[0] if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME,
                                              NAV_SPLINE_WAYPOINT) else 0.0
        self.hold_until = t_s + max(0.0, hold)
