"""AUTO mode: runs the mission items one after another, as ArduCopter does.

Supported navigation items: NAV_WAYPOINT (16, param1 hold s), NAV_LOITER_TIME (19, param1 s),
NAV_RETURN_TO_LAUNCH (20), NAV_LAND (21), NAV_TAKEOFF (22). Other items: CONDITION_YAW (115),
DO_JUMP (177), DO_CHANGE_SPEED (178); any other DO_/CONDITION_ item is skipped with a notice.
Latitude and longitude 0 mean "here", altitude 0 on a waypoint means "keep the altitude", as in
ArduPilot. Seq 0 is home and is never flown. Waypoints are flown as straight legs that stop at
each waypoint (rest to rest), the plain mission the companion's smooth plans are compared with.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from firmware_sitl.control import PositionTarget
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.navigation import HoldGoal, LineGoal
from firmware_sitl.types import MissionItem, Severity

if TYPE_CHECKING:
    from firmware_sitl.vehicle import Vehicle

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
CONDITION_YAW, DO_JUMP, DO_CHANGE_SPEED = 115, 177, 178
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF}
GLOBAL_FRAMES = {0, 5}  # MAV_FRAME_GLOBAL, GLOBAL_INT: altitude AMSL
RELATIVE_FRAMES = {3, 6}  # GLOBAL_RELATIVE_ALT(_INT): altitude above home
MISSION_FRAME = 2


def validate_items(items: list[MissionItem]) -> str | None:
    """Reason the vehicle cannot fly this mission, or None when it can."""
    for i, it in enumerate(items):
        if it.seq != i:
            return f"mission item {i} has seq {it.seq}: items must be numbered 0..n-1"
        values = (*it.params, it.latitude_deg, it.longitude_deg, it.altitude_m)
        if i == 0:
            continue
        here = it.latitude_deg == 0.0 and it.longitude_deg == 0.0
        if it.command == NAV_RTL or (it.command == NAV_LAND and here):
            continue  # position-free items: QGC writes them in MAV_FRAME_MISSION (2)
        if it.command in NAV_COMMANDS:
            if it.frame not in GLOBAL_FRAMES | RELATIVE_FRAMES:
                return f"mission item {i}: frame {it.frame} not supported (use 0, 3, 5 or 6)"
            if not all(math.isfinite(x) for x in values[4:]) or abs(it.latitude_deg) > 90 \
                    or abs(it.longitude_deg) > 180:
                return f"mission item {i}: latitude/longitude/altitude out of range or NaN"
            if it.altitude_m > 10000 or it.altitude_m < -1000:
                return f"mission item {i}: altitude {it.altitude_m} m out of range"
        elif it.command < 100:
            return f"mission item {i}: navigation command {it.command} not supported"
        if it.command == DO_JUMP and not 1 <= it.params[0] < len(items):
            return f"mission item {i}: DO_JUMP to {it.params[0]:g} is outside the mission"
    return None


class MissionRunner:
    """Executes the vehicle's mission from ``current_seq``; gives the AUTO position target."""

    def __init__(self, v: Vehicle) -> None:
        self.v = v
        self.current_seq = 0
        self.goal = None
        self.hold_until: float | None = None
        self.jumps_done: dict[int, int] = {}
        self.speed_m_s: float | None = None
        self.yaw: float | None = None
        self.finished = False
        self._land_after = False  # NAV_LAND with a position: fly there first, then descend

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
        self._begin(self.current_seq, est, t_s)

    def _item_point(self, it: MissionItem, est: NavEstimate) -> tuple[float, float, float]:
        here = est.position_ned_m
        if it.latitude_deg == 0.0 and it.longitude_deg == 0.0:
            n, e = here[0], here[1]
        else:
            n, e, _ = self.v.geodetic_to_ned(it.latitude_deg, it.longitude_deg, 0.0)
        if it.altitude_m == 0.0 and it.command != NAV_TAKEOFF:
            down = self._goal_point(est)[2]
        elif it.frame in RELATIVE_FRAMES:
            down = self.v.home_ned()[2] - it.altitude_m
        else:
            down = self.v.origin.altitude_amsl_m - it.altitude_m
        return n, e, down

    def _goal_point(self, est: NavEstimate) -> tuple[float, float, float]:
        g = self.goal
        if isinstance(g, LineGoal):
            return g.end
        if isinstance(g, HoldGoal):
            return g.point
        return est.position_ned_m

    def _begin(self, seq: int, est: NavEstimate, t_s: float) -> None:
        """Start item ``seq``, running through non-navigation items immediately."""
        v = self.v
        items = v.mission()
        for _ in range(len(items) * 4 + 8):  # bounded: DO_JUMP loops cannot hang the step
            if seq >= len(items):
                self.finished = True
                self.current_seq = len(items) - 1
                self.goal = HoldGoal(self._goal_point(est), self.yaw or est.yaw_rad)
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
                seq += 1
                continue
            if c not in NAV_COMMANDS:
                v.emit(Severity.NOTICE, f"Mission item {seq}: command {c} skipped")
                seq += 1
                continue
            self._begin_nav(it, est, t_s)
            return

    def _begin_nav(self, it: MissionItem, est: NavEstimate, t_s: float) -> None:
        v = self.v
        self.hold_until = None
        start = self._goal_point(est)
        if it.command == NAV_RTL:
            from firmware_sitl.modes import RtlSequence

            self.goal = RtlSequence(v, est, t_s)
            return
        if it.command == NAV_LAND:
            if it.latitude_deg == 0.0 and it.longitude_deg == 0.0:
                self.goal = v.descend_goal(est, t_s, (start[0], start[1]))
            else:
                n, e, _ = self._item_point(it, est)
                self.goal = LineGoal(start, (n, e, start[2]), self._limits(), t_s, self._yaw(est),
                                     v.params["WPNAV_RADIUS"])
                self._land_after = True
            return
        point = self._item_point(it, est)
        if it.command == NAV_TAKEOFF:
            point = (start[0], start[1], min(point[2], start[2]))
        self.goal = LineGoal(start, point, self._limits(), t_s, self._yaw(est),
                             v.params["WPNAV_RADIUS"])


    def _limits(self):
        lim = self.v.speed_limits()
        if self.speed_m_s is None:
            return lim
        return type(lim)(self.speed_m_s, lim.up_m_s, lim.down_m_s, lim.accel_m_s2)

    def _yaw(self, est: NavEstimate) -> float:
        return self.yaw if self.yaw is not None else est.yaw_rad

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        g = self.goal
        if g is None:
            self.goal = g = HoldGoal(est.position_ned_m, est.yaw_rad)
        if not self.finished and isinstance(g, LineGoal) and g.finished(t_s, est):
            self._reached(t_s, est)
        elif self.hold_until is not None and t_s >= self.hold_until:
            self.hold_until = None
            self._begin(self.current_seq + 1, est, t_s)
        return self.goal.target(t_s, est)

    def _reached(self, t_s: float, est: NavEstimate) -> None:
        v = self.v
        it = v.mission()[self.current_seq]
        end = self.goal.end
        self.goal = HoldGoal(end, self._yaw(est))
        if it.command == NAV_LAND and self._land_after:
            self._land_after = False
            self.goal = v.descend_goal(est, t_s, (end[0], end[1]))
            return
        v.mission_item_reached(self.current_seq)
        hold = it.params[0] if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        self.hold_until = t_s + max(0.0, hold)
