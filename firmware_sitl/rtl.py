"""Thesis Return To Home (5.3.2), flown by the RTL mode and by a mission's NAV_RETURN_TO_LAUNCH."""

from __future__ import annotations

from firmware_sitl.control import PositionTarget
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.navigation import HoldGoal, LineGoal
from firmware_sitl.types import Severity
from firmware_sitl.vehicle_view import VehicleView


class RtlSequence:
    """Thesis Return To Home (5.3.2): climb to take-off altitude + 20 m, fly home, descend."""

    def __init__(self, v: VehicleView, est: NavEstimate, t_s: float) -> None:
        self.v = v
        home = v.home_ned()
        p = est.position_ned_m
        climb_to = home[2] - v.params["RTL_ALT_ADD"]
        if v.params["FENCE_ENABLE"]:  # never climb through the fence ceiling (2 m margin)
            climb_to = max(climb_to, home[2] - (v.params["FENCE_ALT_MAX"] - 2.0))
        self.safe_down = min(p[2], climb_to)
        self.home = home
        self.phase = "climb"
        self.goal = LineGoal(p, (p[0], p[1], self.safe_down), v.speed_limits(), t_s, est.yaw_rad)
        self.loiter_until = 0.0

    def target(self, t_s: float, est: NavEstimate) -> PositionTarget:
        v, g = self.v, self.goal
        if self.phase == "climb" and g.finished(t_s, est):
            self.phase = "return"
            start = g.end
            self.goal = LineGoal(start, (self.home[0], self.home[1], self.safe_down),
                                 v.speed_limits(), t_s, est.yaw_rad,
                                 v.params["WPNAV_RADIUS"])
            v.emit(Severity.INFO, "RTL: climbed to return altitude, flying home")
        elif self.phase == "return" and self.goal.finished(t_s, est):
            self.phase = "loiter"
            self.loiter_until = t_s + v.params["RTL_LOIT_TIME"]
            self.goal = HoldGoal(self.goal.end, est.yaw_rad)
        elif self.phase == "loiter" and t_s >= self.loiter_until:
            self.phase = "land"
            self.goal = v.descend_goal(est, t_s, (self.home[0], self.home[1]))
            v.emit(Severity.INFO, "RTL: over home, landing")
        return self.goal.target(t_s, est)
