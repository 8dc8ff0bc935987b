"""One simulated vehicle: physics, sensors, estimator, PD cascade, modes and failsafes at 4 ms.

``Vehicle.step`` advances the simulation by fixed 4 ms steps (the thesis's attitude-loop period).
The MAVLink endpoint reaches the vehicle through ``vehicle.commands`` (``commands.py``'s
``VehicleCommands``: each command is checked and returns a ``CommandResult`` with the reason when
it refuses), ``telemetry()`` (a snapshot) and ``drain_events()`` (the operator messages).
Deterministic for a given seed. The parts are composed, each given the vehicle as the narrow
interface it needs (``vehicle_view.VehicleView`` for the modes and the mission,
``commands.CommandTarget``, ``telemetry.TelemetrySource``), so none of them imports this module.

The step's arithmetic runs in two compiled calls (``step_kernels.sense`` before the flight
modes, ``step_kernels.act`` after them) on one workspace array; the modes, GPS fixes (10 Hz),
battery bookkeeping (50 Hz) and slow checks (10 Hz) stay Python. ``x``, ``rotor_speeds`` and
the like read that array as tuples of floats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pymap3d

from ecoswarm_common.farm import Farm
from firmware_sitl import kernels, motors, rigid_body, step_kernels
from firmware_sitl.airframe import load_airframe
from firmware_sitl.commands import VehicleCommands
from firmware_sitl.control import (
    AttitudeTarget,
    ControlLimits,
    PositionTarget,
    attitude_for_acceleration,
    attitude_loop,
    position_loop,
)
from firmware_sitl.estimator import Estimator, NavEstimate, nav_estimate
from firmware_sitl.failsafe import FailsafeInputs, FailsafeLatch, check, horizontal_distance_m
from firmware_sitl.farm_world import FarmCollector, FarmWorld
from firmware_sitl.fence import FenceGeometry
from firmware_sitl.gains import GainSet, load_gains
from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.modes import AltHoldSetpoint, FlightModes
from firmware_sitl.navigation import DescendGoal, LineGoal, SpeedLimits
from firmware_sitl.params import ParameterStore
from firmware_sitl.power import Battery, PowerModel
from firmware_sitl.sensors import GpsFix, Sensors
from firmware_sitl.telemetry import snapshot
from firmware_sitl.types import (
    Fence,
    FlightMode,
    GeoPoint,
    LandedState,
    MissionItem,
    MissionItemReached,
    Severity,
    StatusText,
    StickInput,
    Telemetry,
    VehicleEvent,
)
from firmware_sitl.wind import Wind, WindSettings

DEFAULT_HOME = GeoPoint(44.418163, 26.086555, 80.0)  # thesis table 5.1 GPS-hold point
SLOW_CHECKS_EVERY = 25  # failsafes, fence, land detector run at 10 Hz
FARM_EVERY = SLOW_CHECKS_EVERY  # sensors upload over 0.1 s steps at the true position
BATTERY_EVERY = step_kernels.BATTERY_EVERY  # the battery integrates the power at the mean
# rotor thrusts every 20 ms
_sense, _truth, _act = step_kernels.sense_in, step_kernels.truth_in, step_kernels.act_in
_V_CONTACT, _V_POWER = step_kernels.V_CONTACT, step_kernels.V_POWER
_SETPOINT_KIND = {PositionTarget: step_kernels.POSITION, AltHoldSetpoint: step_kernels.ALT_HOLD,
                  AttitudeTarget: step_kernels.ATTITUDE}


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    sysid: int = 1
    home: GeoPoint = DEFAULT_HOME
    seed: int = 0
    noise: bool = True  # False: ideal sensors, the controller flies on the true state
    params_path: Path | None = None
    airframe: str = "f450"
    gps_receiver: str | None = None  # one of the airframe's [gps.NAME]; None: the fitted one
    gains: str = "spirala"  # the flight set; "linie" is the thesis line set (yaw zeta 0.025)
    initial_yaw_rad: float = 0.0
    farm: Farm | None = None  # ground sensors to collect from (farm_world.py); None: none



class _Constant:
    """A vehicle attribute the kernels' constant arrays are packed from (gains, limits, rotor
    and body constants, power model, motor lag factor): assigning one drops the arrays, so the
    step finds them in one check (``Vehicle._constants``)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.key = "_c_" + name

    def __get__(self, obj, owner=None):
        return self if obj is None else obj.__dict__[self.key]

    def __set__(self, obj, value) -> None:
        obj.__dict__[self.key] = value
        obj.__dict__["_consts"] = None


class Vehicle:
    STEP_S = 0.004
    gains, limits, rotors, body, power_model, _lag = (_Constant() for _ in range(6))

    def __init__(self, cfg: VehicleConfig = VehicleConfig(),
                 farm_world: FarmWorld | None = None) -> None:
        """``farm_world``: the sensors' progress shared with the other vehicles of the process
        (it must hold ``cfg.farm`` if both are given); None with ``cfg.farm``: a world of this
        vehicle's own, on the ground at its home altitude."""
        self.cfg = cfg
        self._consts = None  # (control array, body array): _constants
        # true state, rotors, wind, contact: step_kernels' array (the properties below read
        # it), a view of the workspace that also holds the estimator's and sensors' arrays
        self._ws, self._v = step_kernels.new_state(
            rigid_body.initial_state(cfg.initial_yaw_rad))
        self.sysid = cfg.sysid
        self.airframe = af = load_airframe(cfg.airframe)
        self.body = rigid_body.BodyConstants.of(af)
        self.rotors = motors.RotorConstants.of(af)
        self._lag = motors.lag_factor(self.rotors, self.STEP_S)
        self._kconst = None  # (gains, limits, rotors, lag, array): _kernel_constants
        self._bconst = None  # (body, rotors, power model, array): _body_constants
        self._sp_packed = (None, step_kernels.DISARMED, (0.0,) * 15)  # _setpoint's last
        self.power_model = PowerModel.of(af)
        self.wind = Wind(cfg.seed)
        self.wind_ned_m_s = self.wind.velocity_ned_m_s
        self.battery = Battery(af)
        self.params = ParameterStore(load_gains(cfg.gains), cfg.params_path)
        if self.params["SYSID_THISMAV"] != cfg.sysid:
            self.params.set("SYSID_THISMAV", cfg.sysid, persist=False)
        self.origin = cfg.home  # EKF origin: LOCAL_POSITION_NED is relative to it
        self._to_geodetic = NedToGeodetic(cfg.home)
        self.home: GeoPoint | None = None
        self._home_ned = (0.0, 0.0, 0.0)
        self.sensors = Sensors(af, cfg.home, cfg.seed, cfg.noise, cfg.gps_receiver)
        self.params.on_change(lambda _n, _v: self._apply_params())
        self._apply_params()
        self.estimator = Estimator(cfg.home, cfg.initial_yaw_rad)
        step_kernels.adopt(self._ws, self.estimator, self.sensors)
        self.modes = FlightModes(self)
        self.time_s = 0.0
        self.steps = 0
        self.armed = False
        self.landed = True
        self._disarm_at: float | None = None
        self.takeoff_in_progress = False
        self.sticks: StickInput | None = None
        self.speed_override_m_s: float | None = None
        self.last_gcs_heartbeat_s: float | None = None
        self.last_gps: GpsFix | None = None
        self.latch = FailsafeLatch()
        self._mission: tuple[MissionItem, ...] = ()
        self._fence = Fence()
        self.fence_geometry = FenceGeometry(Fence(), self.origin)
        self._events: list[VehicleEvent] = []
        self.est: NavEstimate = self.estimator.estimate()
        self.commands = VehicleCommands(self)
        self.farm_world, self.farm_collector = self._farm_collector(cfg, farm_world)

    @staticmethod
    def _farm_collector(cfg: VehicleConfig, world: FarmWorld | None
                        ) -> tuple[FarmWorld | None, FarmCollector | None]:
        if world is None:
            if cfg.farm is None:
                return None, None
            world = FarmWorld(cfg.farm, cfg.home.altitude_amsl_m)
        elif cfg.farm is not None and cfg.farm != world.farm:
            raise ValueError(f"sysid {cfg.sysid}: VehicleConfig.farm {cfg.farm.name!r} is not "
                             f"the shared world's farm {world.farm.name!r}")
        return world, world.collector(cfg.home, cfg.sysid)

    # -- the state in step_kernels' array, as tuples of floats ----
    @property
    def x(self) -> rigid_body.State:
        """The rigid-body state (rigid_body.py's 13 floats)."""
        return tuple(self._v[:13].tolist())

    @x.setter
    def x(self, x: rigid_body.State) -> None:
        self._v[:13] = x

    @property
    def rotor_speeds(self) -> tuple[float, float, float, float]:
        """Rotor speeds (rad/s), rotors 1..4."""
        return tuple(self._v[step_kernels.V_W1:step_kernels.V_W1 + 4].tolist())

    @rotor_speeds.setter
    def rotor_speeds(self, w: tuple[float, float, float, float]) -> None:
        self._v[step_kernels.V_W1:step_kernels.V_W1 + 4] = w

    @property
    def rotor_thrusts(self) -> tuple[float, float, float, float]:
        """Rotor thrusts k_F w^2 (N) of the last step."""
        return tuple(self._v[step_kernels.V_T1:step_kernels.V_T1 + 4].tolist())

    @property
    def thrust_cmd_n(self) -> float:
        """The collective thrust command (N)."""
        return self._v.item(step_kernels.V_THRUST_CMD)

    @thrust_cmd_n.setter
    def thrust_cmd_n(self, thrust_n: float) -> None:
        self._v[step_kernels.V_THRUST_CMD] = thrust_n

    @property
    def wind_ned_m_s(self) -> tuple[float, float, float]:
        """The air mass's velocity held over the step (m/s, NED)."""
        return tuple(self._v[step_kernels.V_WIND_N:step_kernels.V_WIND_N + 3].tolist())

    @wind_ned_m_s.setter
    def wind_ned_m_s(self, w: tuple[float, float, float]) -> None:
        self._v[step_kernels.V_WIND_N:step_kernels.V_WIND_N + 3] = w
        self._wind_set = w

    @property
    def contact(self) -> bool:
        """Touching the ground (rigid_body.ground_contact)."""
        return self._v.item(step_kernels.V_CONTACT) != 0.0

    @property
    def _contact_change_s(self) -> float:
        return self._v.item(step_kernels.V_CONTACT_CHANGE_S)

    # -- configuration from parameters ----
    def _apply_params(self) -> None:
        p, af = self.params, self.airframe
        self.sensors.gps_enabled = not p["SIM_GPS_DISABLE"]
        self.battery.capacity_mah = float(p["BATT_CAPACITY"])  # mAh, as ArduPilot's
        self.wind.configure(WindSettings(p["SIM_WIND_SPD"], p["SIM_WIND_DIR"], p["SIM_WIND_DIR_Z"],
                                         p["SIM_WIND_TURB"]))
        self.wind_ned_m_s = self.wind.velocity_ned_m_s
        self.gains = GainSet(
            p["POS_X_KP"], p["POS_X_KD"], p["POS_Y_KP"], p["POS_Y_KD"], p["POS_Z_KP"],
            p["POS_Z_KD"], p["ATT_RLL_KP"], p["ATT_RLL_KD"], p["ATT_PIT_KP"], p["ATT_PIT_KD"],
            p["ATT_YAW_KP"], p["ATT_YAW_KD"])
        f = af.frame
        self.limits = ControlLimits(
            f.mass_kg, (f.inertia_xx_kg_m2, f.inertia_yy_kg_m2, f.inertia_zz_kg_m2),
            math.radians(p["ANGLE_MAX"]), p["ACC_MAX_XY"],
            0.1 * af.weight_n, 0.95 * af.rotor.max_total_thrust_n,
            self.body.drag_per_mass_1_m if p["CTL_FF_DRAG"] else (0.0, 0.0, 0.0),
            af.rotor.time_constant_s if p["CTL_FF_LAG"] else 0.0)

    # -- the 4 ms step ----
    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self._step_once()

    def _step_once(self) -> None:
        """One 4 ms step: GPS (10 Hz, Python), then step_kernels.sense (sensors, estimator),
        the flight modes (Python), step_kernels.act (cascade, rotors, rigid body, contact,
        battery power), the battery (50 Hz) and the slow checks (10 Hz)."""
        dt = self.STEP_S
        self.time_s = t = self.time_s + dt
        self.steps += 1
        v, ws = self._v, self._ws
        if self._consts is None:
            self._constants()
        sens = self.sensors
        fix = None
        if t >= sens._next_gps_s:
            x = v[:6].tolist()
            fix = sens.gps(t, (x[0], x[1], x[2]), (x[3], x[4], x[5]))
            self.last_gps = fix
        if self.cfg.noise:
            if fix is not None:
                self._hand_fix(fix)
            r = _sense(ws, t, self.landed, fix is not None)
            if r[0]:
                sens.rng.after_compiled()
            self.est = est = nav_estimate(r[1], r[2], r[3], r[4], r[5], r[6])
        else:  # ideal sensors: the controller flies on the true state, as the thesis's sims do
            if fix is not None and fix.fix_type >= 3:
                self.estimator.have_position = True
            self.est = est = nav_estimate(*_truth(ws))
        if self.home is None and fix is not None and fix.fix_type >= 3:
            # home from the estimate (GPS horizontally, barometer vertically), as at arming
            self.set_home_point(self.ned_to_geodetic(est.position_ned_m))
        # modes -> setpoint -> PD cascade -> rotors -> rigid body
        sp = self.modes.update(t, est, self.sticks, dt)
        kind, values = self._setpoint(sp)
        w = self.wind.step(dt, v.item(_V_CONTACT) == 0.0)
        if w is not self._wind_set:
            self.wind_ned_m_s = w
        battery_due = self.steps % BATTERY_EVERY == 0
        if not _act(ws, values, kind, t, battery_due, self.armed):
            # last guard: a NaN or inf never reaches the motors (the speeds were held)
            self.emit(Severity.CRITICAL, "Controller produced a non-finite output: motors held")
        if battery_due:
            self.battery.integrate(v.item(_V_POWER), BATTERY_EVERY * dt)
        if self.steps % SLOW_CHECKS_EVERY == 0:
            self._slow_checks(est)
        if self.farm_collector is not None and self.steps % FARM_EVERY == 0:
            self._collect(FARM_EVERY * dt)

    def _collect(self, dt_s: float) -> None:
        """Upload ``dt_s`` seconds from the sensors in range of the true position; a sensor
        this vehicle completes is announced (INFO)."""
        farm = self.farm_collector
        x = self._v[:3].tolist()
        farm.step((x[0], x[1], x[2]), dt_s)
        for i in farm.drain_completed():
            s = farm.world.progress[i].sensor
            self.emit(Severity.INFO, f"Sensor {s.name} collected: {s.data_kb:g} kB")

    def _hand_fix(self, fix: GpsFix) -> None:
        """The fix's numbers into the state array, for step_kernels.sense's GPS correction."""
        v, n, e = self._v, *fix.position_ned_m[:2]
        o = step_kernels.V_FIX_TYPE
        v[o:o + 7] = (fix.fix_type, fix.time_s, n, e, *fix.velocity_ned_m_s)

    def _setpoint(self, sp) -> tuple[int, tuple[float, ...]]:
        """(step_kernels kind, the setpoint's numbers as step_kernels.act reads them); the
        last one is kept, so a goal that hands out the same target object costs nothing."""
        last, kind, values = self._sp_packed
        if not self.armed:
            return step_kernels.DISARMED, values
        if sp is None:
            return step_kernels.IDLE, values
        if sp is last:
            return kind, values
        kind = _SETPOINT_KIND[type(sp)]
        if kind == step_kernels.POSITION:
            p, vel, a, j = (sp.position_ned_m, sp.velocity_ned_m_s, sp.acceleration_ned_m_s2,
                            sp.jerk_ned_m_s3)
            values = (p[0], p[1], p[2], vel[0], vel[1], vel[2], a[0], a[1], a[2], sp.yaw_rad,
                      sp.yaw_rate_rad_s, j[0], j[1], j[2], sp.yaw_accel_rad_s2)
        elif kind == step_kernels.ALT_HOLD:
            values = (sp.roll_rad, sp.pitch_rad, sp.yaw_rad, sp.yaw_rate_rad_s, sp.v_down_m_s,
                      sp.down_m, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        else:
            values = (sp.roll_rad, sp.pitch_rad, sp.yaw_rad, sp.yaw_rate_rad_s, sp.thrust_n,
                      sp.roll_rate_rad_s, sp.pitch_rate_rad_s, sp.yaw_accel_rad_s2, 0.0, 0.0,
                      0.0, 0.0, 0.0, 0.0, 0.0)
        self._sp_packed = (sp, kind, values)
        return kind, values

    def _rotor_step(self, sp, est: NavEstimate) -> tuple[tuple[float, ...], float,
                                                           tuple[float, float, float]]:
        """Setpoint -> PD cascade -> mixer -> motor lag -> wrench in one compiled call
        (firmware_sitl/kernels.py); sets ``rotor_speeds`` and ``thrust_cmd_n``, returns the
        speeds, the collective thrust and the body torques."""
        k = self._kernel_constants()
        w1, w2, w3, w4 = self.rotor_speeds
        if not self.armed or sp is None:
            rc = self.rotors
            if self.armed:
                self.thrust_cmd_n, c = 4 * rc.thrust_min_n, rc.omega_min_rad_s
            else:
                self.thrust_cmd_n, c = 0.0, 0.0
            w1, w2, w3, w4, f, tx, ty, tz = kernels.fixed_rotor_step(c, k, w1, w2, w3, w4)
            self.rotor_speeds = speeds = (w1, w2, w3, w4)
            return speeds, f, (tx, ty, tz)
        p, v, (rp, rq, rr) = est.position_ned_m, est.velocity_ned_m_s, est.rates_frd_rad_s
        roll, pitch, yaw = est.roll_rad, est.pitch_rad, est.yaw_rad
        if type(sp) is PositionTarget:
            pd, vd, ad, jd = (sp.position_ned_m, sp.velocity_ned_m_s, sp.acceleration_ned_m_s2,
                              sp.jerk_ned_m_s3)
            ok, thrust_cmd, w1, w2, w3, w4, f, tx, ty, tz = kernels.position_rotor_step(
                p[0], p[1], p[2], v[0], v[1], v[2], roll, pitch, yaw, rp, rq, rr, pd[0], pd[1],
                pd[2], vd[0], vd[1], vd[2], ad[0], ad[1], ad[2], sp.yaw_rad, sp.yaw_rate_rad_s,
                jd[0], jd[1], jd[2], sp.yaw_accel_rad_s2, k, w1, w2, w3, w4)
        elif type(sp) is AltHoldSetpoint:
            ok, thrust_cmd, w1, w2, w3, w4, f, tx, ty, tz = kernels.alt_hold_rotor_step(
                p[2], v[2], roll, pitch, yaw, rp, rq, rr, sp.roll_rad, sp.pitch_rad, sp.yaw_rad,
                sp.yaw_rate_rad_s, sp.v_down_m_s, sp.down_m, k, w1, w2, w3, w4)
        else:
            ok, thrust_cmd, w1, w2, w3, w4, f, tx, ty, tz = kernels.attitude_rotor_step(
                roll, pitch, yaw, rp, rq, rr, sp.roll_rad, sp.pitch_rad, sp.yaw_rad,
                sp.yaw_rate_rad_s, sp.thrust_n, sp.roll_rate_rad_s, sp.pitch_rate_rad_s,
                sp.yaw_accel_rad_s2, k, w1, w2, w3, w4)
        if ok:
            self.thrust_cmd_n = thrust_cmd
        else:  # last guard: a NaN or inf never reaches the motors (the speeds were held)
            self.emit(Severity.CRITICAL, "Controller produced a non-finite output: motors held")
        self.rotor_speeds = speeds = (w1, w2, w3, w4)
        return speeds, f, (tx, ty, tz)

    def _kernel_constants(self):
        """The gains, limits and rotor constants as the kernels' array, rebuilt when any of
        ``gains``, ``limits``, ``rotors`` or the lag factor is replaced."""
        c = self._kconst
        if c is None or c[0] is not self.gains or c[1] is not self.limits \
                or c[2] is not self.rotors or c[3] != self._lag:
            g, lim, rc, f = self.gains, self.limits, self.rotors, self._lag
            self._kconst = c = (g, lim, rc, f, kernels.pack_constants(g, lim, rc, f))
        return c[4]

    def _constants(self):
        """(kernels' control array, step_kernels' body array) for this step, also copied into
        the workspace."""
        c = self._consts
        if c is None:
            self._consts = c = (self._kernel_constants(), self._body_constants())
            step_kernels.put_constants(self._ws, *c)
        return c

    def _body_constants(self):
        """step_kernels' body and power array, rebuilt when ``body``, ``rotors`` or
        ``power_model`` is replaced."""
        c = self._bconst
        if c is None or c[0] is not self.body or c[1] is not self.rotors \
                or c[2] is not self.power_model:
            b, rc, pm = self.body, self.rotors, self.power_model
            arr = step_kernels.pack_body(b, rc, pm, self.airframe.weight_n, self.STEP_S)
            self._bconst = c = (b, rc, pm, arr)
        return c[3]

    def _rotor_commands(self, sp, est: NavEstimate) -> tuple[float, ...]:
        """The commanded rotor speeds for a setpoint through the dataclass API (control.py,
        motors.py): the reference the fused ``_rotor_step`` is checked against in the tests."""
        rc = self.rotors
        if not self.armed:
            self.thrust_cmd_n = 0.0
            return (0.0, 0.0, 0.0, 0.0)
        if sp is None:
            self.thrust_cmd_n = 4 * rc.thrust_min_n
            return (rc.omega_min_rad_s,) * 4
        if isinstance(sp, PositionTarget):
            att = position_loop(est, sp, self.gains, self.limits)
        elif isinstance(sp, AltHoldSetpoint):
            g = self.gains
            a_down = g.kd_z * (sp.v_down_m_s - est.velocity_ned_m_s[2]) + g.kp_z * (
                sp.down_m - est.position_ned_m[2])
            t = attitude_for_acceleration(est, (0.0, 0.0, a_down), sp.yaw_rad,
                                          sp.yaw_rate_rad_s, self.limits)
            att = AttitudeTarget(sp.roll_rad, sp.pitch_rad, sp.yaw_rad, sp.yaw_rate_rad_s,
                                 t.thrust_n)
        else:
            att = sp
        torque = attitude_loop(est, att, self.gains, self.limits)
        thrusts = motors.mix(att.thrust_n, torque, rc)
        if not math.isfinite(thrusts[0] + thrusts[1] + thrusts[2] + thrusts[3]):
            # last guard: a NaN or inf never reaches the motors
            self.emit(Severity.CRITICAL, "Controller produced a non-finite output: motors held")
            return self.rotor_speeds
        self.thrust_cmd_n = att.thrust_n
        return motors.speeds_for_thrusts(thrusts, rc)

    # -- 10 Hz: land detector, take-off progress, failsafes ----
    def _slow_checks(self, est: NavEstimate) -> None:
        t = self.time_s
        since = t - self._contact_change_s
        if self.landed and not self.contact and since > 0.2:
            self.landed = False
        elif not self.landed and self.contact and since > 0.5:
            self._touchdown()
        if self._disarm_at is not None and t >= self._disarm_at:
            self._disarm_at = None
            if self.landed and self.armed:
                self.disarm_motors("Landed: disarming")
        g = self.modes.goal
        if self.takeoff_in_progress and (not isinstance(g, LineGoal) or g.finished(t, est)):
            self.takeoff_in_progress = False
            if not self.landed:
                self.emit(Severity.INFO, "Takeoff complete")
        self._run_failsafes(est)

    def _touchdown(self) -> None:
        self.landed = True
        mode = self.modes.mode
        if mode in (FlightMode.LAND, FlightMode.RTL, FlightMode.AUTO) and self.armed:
            self.emit(Severity.INFO, "Landing complete")
            if mode == FlightMode.AUTO:
                self.mission_item_reached(self.modes.mission.current_seq)
            self._disarm_at = self.time_s + self.params["DISARM_DELAY"]

    def _run_failsafes(self, est: NavEstimate) -> None:
        home = self._home_ned
        p = est.position_ned_m
        geo = self.fence_geometry
        inputs = FailsafeInputs(
            self.time_s, self.armed, self.landed, self.modes.mode,
            self.last_gcs_heartbeat_s, self.modes.guided_stream_s,
            self.battery.resting_voltage_v(), self.battery.state.consumed_mah,
            self.battery.capacity_mah, home[2] - p[2], horizontal_distance_m(p, home),
            geo.inside_exclusion(p), geo.outside_inclusion(p))
        result = check(inputs, self.latch, self.params)
        self.latch = result.latch
        for text in result.notices:
            self.emit(Severity.WARNING, text)
        for action in result.actions:
            self.emit(Severity.CRITICAL, action.reason)
            if action.disarm:
                self.disarm_motors(action.reason)
            if action.mode is not None:
                self.modes.enter(action.mode, est, self.time_s)
                self.takeoff_in_progress = False

    # -- helpers the modes use ----
    def emit(self, severity: Severity, text: str) -> None:
        self._events.append(StatusText(severity, text[:200], self.time_s))

    def mission_item_reached(self, seq: int) -> None:
        self._events.append(MissionItemReached(seq, self.time_s))

    def drain_events(self) -> list[VehicleEvent]:
        events, self._events = self._events, []
        return events

    # -- state changes the commands make (commands.py checks them first) ----
    def arm_motors(self) -> None:
        """Armed from now; a pending landed auto-disarm is cancelled."""
        self.armed = True
        self._disarm_at = None

    def disarm_motors(self, reason: str) -> None:
        self.armed = False
        self.takeoff_in_progress = False
        self.emit(Severity.INFO, reason)

    def store_mission(self, items: tuple[MissionItem, ...]) -> None:
        """The mission AUTO flies (validated by ``VehicleCommands.set_mission``)."""
        self._mission = items

    def store_fence(self, fence: Fence) -> None:
        """The fence the failsafes check (validated by ``VehicleCommands.set_fence``)."""
        self._fence = fence
        self.fence_geometry = FenceGeometry(fence, self.origin)

    def telemetry(self) -> Telemetry:
        return snapshot(self, self.commands.prearm_failure() is None)

    def home_ned(self) -> tuple[float, float, float]:
        return self._home_ned

    def geodetic_to_ned(self, lat: float, lon: float, alt_amsl: float) -> tuple[float, ...]:
        o = self.origin
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt_amsl, o.latitude_deg, o.longitude_deg,
                                       o.altitude_amsl_m)
        return float(n), float(e), float(d)

    def ned_to_geodetic(self, ned: tuple[float, float, float]) -> GeoPoint:
        """WGS-84 of a local NED point (pymap3d, re-anchored; see geodesy.py)."""
        return self._to_geodetic(ned)

    def set_home_point(self, point: GeoPoint) -> None:
        self.home = point
        self._home_ned = self.geodetic_to_ned(point.latitude_deg, point.longitude_deg,
                                              point.altitude_amsl_m)

    def speed_limits(self) -> SpeedLimits:
        p = self.params
        return SpeedLimits(self.speed_override_m_s or p["WPNAV_SPEED"], p["WPNAV_SPEED_UP"],
                           p["WPNAV_SPEED_DN"], p["WPNAV_ACCEL"])

    def descend_goal(self, est: NavEstimate, t_s: float,
                     point_ne: tuple[float, float]) -> DescendGoal:
        p = self.params
        return DescendGoal(point_ne, est.position_ned_m[2], est.yaw_rad, p["LAND_SPEED_HIGH"],
                           p["LAND_SPEED"], t_s)

    def mission(self) -> tuple[MissionItem, ...]:
        return self._mission

    def fence(self) -> Fence:
        return self._fence

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        if self.takeoff_in_progress:
            return LandedState.TAKEOFF
        if isinstance(self.modes.goal, DescendGoal) or self.modes.mode == FlightMode.LAND:
            return LandedState.LANDING
        return LandedState.IN_AIR

    # -- truth, for tests and energy measurement ----
    @property
    def true_position_ned_m(self) -> tuple[float, float, float]:
        return self.x[0], self.x[1], self.x[2]

    @property
    def true_velocity_ned_m_s(self) -> tuple[float, float, float]:
        return self.x[3], self.x[4], self.x[5]

    @property
    def true_euler_rad(self) -> tuple[float, float, float]:
        return rigid_body.euler_zyx(self.x)
