"""Flight modes: each turns pilot sticks, commands or the mission into a setpoint at 250 Hz.

Numbered as ArduCopter custom modes (types.FlightMode). Setpoints are one of:
``PositionTarget`` (position modes), ``AltHoldSetpoint`` (thesis altitude mode),
``AttitudeTarget`` (thesis attitude mode) or ``None`` (motors at spin-idle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_sitl.control import AttitudeTarget, PositionTarget
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.mission import MissionRunner
from firmware_sitl.navigation import (
    HoldGoal,
    LineGoal,
    StreamGoal,
    VelocityGoal,
)
from firmware_sitl.rtl import RtlSequence
from firmware_sitl.types import FlightMode, StickInput
from firmware_sitl.vehicle_view import VehicleView

YAW_STICK_RATE_RAD_S = math.radians(90.0)
CENTRED = StickInput(throttle=0.5)


@dataclass(frozen=True, slots=True)
class AltHoldSetpoint:
    """Thesis altitude mode: roll/pitch from sticks, altitude held by the z loop."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float
    down_m: float
    v_down_m_s: float


Setpoint = PositionTarget | AltHoldSetpoint | AttitudeTarget | None


def _deadband_climb(throttle: float, max_rate: float) -> float:
    """Throttle stick -> climb rate (m/s, up positive), 0.4..0.6 deadband around centre."""
    if throttle > 0.6:
        return (throttle - 0.6) / 0.4 * max_rate
    if throttle < 0.4:
        return (throttle - 0.4) / 0.4 * max_rate
    return 0.0


class FlightModes:
    """The active mode and its goal; ``update`` gives the setpoint for this step."""

    def __init__(self, v: VehicleView) -> None:
        self.v = v
        self.mode = FlightMode.STABILIZE
        self.goal = None  # navigation goal of the position modes
        self.rtl: RtlSequence | None = None
        self.mission = MissionRunner(v)
        self.yaw_target = 0.0
        self.alt_target_down = 0.0
        self.guided_stream_s: float | None = None  # time of the last streamed setpoint

    # -- entering modes ----
    def enter(self, mode: FlightMode, est: NavEstimate, t_s: float) -> None:
        self.mode = mode
        self.yaw_target = est.yaw_rad
        self.alt_target_down = est.position_ned_m[2]
        self.rtl = None
        self.guided_stream_s = None
        p = est.position_ned_m
        if mode in (FlightMode.LOITER, FlightMode.POSHOLD, FlightMode.BRAKE):
            self.goal = VelocityGoal(p, est.yaw_rad, self.v.params["WPNAV_ACCEL"], t_s)
            self.goal.vel = list(est.velocity_ned_m_s)
        elif mode == FlightMode.GUIDED:
            self.goal = HoldGoal(p if not self.v.landed else (p[0], p[1], 0.0), est.yaw_rad)
        elif mode == FlightMode.LAND:
            self.goal = self.v.descend_goal(est, t_s, (p[0], p[1]))
        elif mode == FlightMode.RTL:
            self.rtl = RtlSequence(self.v, est, t_s)
            self.goal = self.rtl
        elif mode == FlightMode.AUTO:
            self.goal = None
            self.mission.start(est, t_s)
        else:
            self.goal = None

    def fly_to(self, point: tuple[float, float, float], est: NavEstimate, t_s: float,
               yaw_rad: float | None = None) -> None:
        """GUIDED: fly a straight line to ``point`` (take-off, DO_REPOSITION)."""
        start = self._current_target_point(est)
        self.goal = LineGoal(start, point, self.v.speed_limits(), t_s,
                             est.yaw_rad if yaw_rad is None else yaw_rad,
                             self.v.params["WPNAV_RADIUS"])
        self.guided_stream_s = None

    def stream(self, target: PositionTarget, velocity_only: bool, est: NavEstimate,
               t_s: float) -> None:
        """GUIDED: a streamed setpoint; velocity-only targets fly through a VelocityGoal."""
        if velocity_only:
            if not isinstance(self.goal, VelocityGoal):
                self.goal = VelocityGoal(est.position_ned_m, est.yaw_rad,
                                         self.v.params["WPNAV_ACCEL"], t_s)
                self.goal.vel = list(est.velocity_ned_m_s)
            self.goal.set_velocity(target.velocity_ned_m_s, target.yaw_rate_rad_s)
            self.goal.yaw = target.yaw_rad if target.yaw_rate_rad_s == 0.0 else self.goal.yaw
        elif isinstance(self.goal, StreamGoal):
            self.goal.update(target, t_s)
        else:
            p = self.v.params
            self.goal = StreamGoal(target, t_s, p["GUID_CARRY_ON"], p["WPNAV_ACCEL"],
                                   p["PSC_JERK_XY"])
        self.guided_stream_s = t_s

    def _current_target_point(self, est: NavEstimate) -> tuple[float, float, float]:
        g = self.goal
        if isinstance(g, HoldGoal):
            return g.point
        return est.position_ned_m

    # -- per step ----
    def update(self, t_s: float, est: NavEstimate, sticks: StickInput | None,
               dt_s: float) -> Setpoint:
        v = self.v
        s = sticks or CENTRED
        mode = self.mode
        if not v.armed:
            return None
        if mode == FlightMode.STABILIZE:
            return self._stabilize(s, est, dt_s)
        if mode == FlightMode.ALT_HOLD:
            return self._alt_hold(s, est, dt_s)
        if mode in (FlightMode.LOITER, FlightMode.POSHOLD):
            self._stick_velocity(s, est)
        if mode == FlightMode.AUTO:
            target = self.mission.target(t_s, est)
        elif self.goal is None:
            return None
        else:
            target = self.goal.target(t_s, est)
        if v.landed and target is not None and target.position_ned_m[2] > -0.3 \
                and target.velocity_ned_m_s[2] >= -0.05:
            return None  # on the ground with nowhere to climb to: spin-idle
        return target

    def _stabilize(self, s: StickInput, est: NavEstimate, dt_s: float) -> AttitudeTarget | None:
        v = self.v
        if v.landed and s.throttle < 0.05:
            return None
        max_tilt = math.radians(v.params["ANGLE_MAX"])
        self.yaw_target = math.remainder(self.yaw_target + s.yaw * YAW_STICK_RATE_RAD_S * dt_s,
                                         math.tau)
        hover = v.airframe.weight_n
        thr = s.throttle
        thrust = hover * thr / 0.5 if thr <= 0.5 else \
            hover + (v.limits.max_thrust_n - hover) * (thr - 0.5) / 0.5
        return AttitudeTarget(s.roll * max_tilt, -s.pitch * max_tilt, self.yaw_target,
                              s.yaw * YAW_STICK_RATE_RAD_S, thrust)

    def _alt_hold(self, s: StickInput, est: NavEstimate, dt_s: float) -> AltHoldSetpoint | None:
        v = self.v
        climb = _deadband_climb(s.throttle, v.params["PILOT_SPEED_UP"])
        if v.landed and climb <= 0.0:
            self.alt_target_down = est.position_ned_m[2]
            return None
        max_tilt = math.radians(v.params["ANGLE_MAX"])
        self.yaw_target = math.remainder(self.yaw_target + s.yaw * YAW_STICK_RATE_RAD_S * dt_s,
                                         math.tau)
        self.alt_target_down -= climb * dt_s
        # leash: keep the altitude target within 2 m of the vehicle
        d = est.position_ned_m[2]
        self.alt_target_down = min(d + 2.0, max(d - 2.0, self.alt_target_down))
        return AltHoldSetpoint(s.roll * max_tilt, -s.pitch * max_tilt, self.yaw_target,
                               s.yaw * YAW_STICK_RATE_RAD_S, self.alt_target_down, -climb)

    def _stick_velocity(self, s: StickInput, est: NavEstimate) -> None:
        """LOITER/POSHOLD: sticks fly body-relative velocity, throttle the climb rate."""
        g = self.goal
        if not isinstance(g, VelocityGoal):
            return
        speed = self.v.params["LOIT_SPEED"]
        fwd, right = s.pitch * speed, s.roll * speed
        c, sn = math.cos(est.yaw_rad), math.sin(est.yaw_rad)
        climb = _deadband_climb(s.throttle, self.v.params["PILOT_SPEED_UP"])
        g.set_velocity((fwd * c - right * sn, fwd * sn + right * c, -climb),
                       s.yaw * YAW_STICK_RATE_RAD_S)

    def goal_yaw(self, est: NavEstimate) -> float:
        """The heading the current goal holds (for setpoints that leave yaw unset)."""
        return getattr(self.goal, "yaw", est.yaw_rad)
