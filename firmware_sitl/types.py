"""Typed values crossing the vehicle's boundary: commands in, telemetry and events out.

Frames: local positions are NED (north, east, down) in metres from the home point; body rates
are FRD (forward, right, down) in rad/s; attitudes are ZYX Euler angles (roll, pitch, yaw) in
radians, as MAVLink ATTITUDE reports them. Geodetic positions are WGS-84 degrees; altitudes say
whether they are AMSL or relative to home.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field


class FlightMode(enum.IntEnum):
    """Flight modes numbered as ArduCopter custom modes, so every MAVLink GCS knows them."""

    STABILIZE = 0  # thesis attitude mode: sticks command roll, pitch, yaw rate and thrust
    ALT_HOLD = 2  # thesis altitude mode: sticks command roll, pitch, yaw rate, climb rate
    AUTO = 3  # mission items
    GUIDED = 4  # position / velocity / acceleration setpoints from a GCS or companion
    LOITER = 5  # thesis GPS fixed-point flight, sticks nudge the held point
    RTL = 6  # thesis Return To Home: climb +20 m, fly home, descend, land, disarm
    LAND = 9
    POSHOLD = 16
    BRAKE = 17


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE values."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Severity(enum.IntEnum):
    """MAV_SEVERITY values for STATUSTEXT."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True, slots=True)
class CommandResult:
    """Outcome of a command: accepted, or refused with a reason a person can read."""

    accepted: bool
    reason: str = ""

    @staticmethod
    def ok(reason: str = "") -> CommandResult:
        return CommandResult(True, reason)

    @staticmethod
    def refused(reason: str) -> CommandResult:
        return CommandResult(False, reason)


@dataclass(frozen=True, slots=True)
class GuidedTarget:
    """A GUIDED setpoint in the local NED frame; None means "not commanded" for that part.

    Position alone holds a point; velocity alone flies at that velocity (ArduCopter stops after
    3 s without a new one); position + velocity + acceleration is a full trajectory setpoint.
    """

    position_ned_m: tuple[float, float, float] | None = None
    velocity_ned_m_s: tuple[float, float, float] | None = None
    acceleration_ned_m_s2: tuple[float, float, float] | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None


@dataclass(frozen=True, slots=True)
class StickInput:
    """Normalised pilot sticks, as RC_CHANNELS_OVERRIDE or MANUAL_CONTROL carry them.

    roll +1 = full right, pitch +1 = full forward (nose down), yaw +1 = full clockwise,
    each in [-1, 1]; throttle in [0, 1] with 0.5 = centre (hover / hold altitude).
    """

    roll: float = 0.0
    pitch: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item with MAVLink numbering (MAV_CMD, MAV_FRAME), as MISSION_ITEM_INT carries.

    ``latitude_deg``/``longitude_deg``/``altitude_m`` are x/y/z of the item; ``params`` are
    param1..param4. Seq 0 is home, as in ArduPilot, and is never flown.
    """

    seq: int
    command: int
    frame: int = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    latitude_deg: float = 0.0
    longitude_deg: float = 0.0
    altitude_m: float = 0.0
    autocontinue: bool = True


@dataclass(frozen=True, slots=True)
class FenceCircle:
    latitude_deg: float
    longitude_deg: float
    radius_m: float


@dataclass(frozen=True, slots=True)
class FencePolygon:
    vertices_deg: tuple[tuple[float, float], ...]  # (latitude, longitude) pairs


@dataclass(frozen=True, slots=True)
class Fence:
    """Geofence zones as the MAVLink fence protocol carries them (obstacles are exclusions)."""

    inclusion_polygons: tuple[FencePolygon, ...] = ()
    exclusion_polygons: tuple[FencePolygon, ...] = ()
    inclusion_circles: tuple[FenceCircle, ...] = ()
    exclusion_circles: tuple[FenceCircle, ...] = ()


@dataclass(frozen=True, slots=True)
class StatusText:
    """A message for the operator (refusal, failsafe, mode change), sent as STATUSTEXT."""

    severity: Severity
    text: str
    time_s: float


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    seq: int
    time_s: float


VehicleEvent = StatusText | MissionItemReached


@dataclass(frozen=True, slots=True)
class GeoPoint:
    latitude_deg: float
    longitude_deg: float
    altitude_amsl_m: float


@dataclass(frozen=True, slots=True)
class Telemetry:
    """A snapshot of everything the MAVLink endpoint reports; built on demand, not per step."""

    time_s: float  # simulation time since boot
    mode: FlightMode
    armed: bool
    landed_state: LandedState
    # attitude (estimated), ZYX Euler, rad and rad/s body FRD
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rollspeed_rad_s: float
    pitchspeed_rad_s: float
    yawspeed_rad_s: float
    # position (estimated)
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    global_position: GeoPoint
    relative_altitude_m: float
    home: GeoPoint | None
    # GPS receiver output (raw, what GPS_RAW_INT carries)
    gps_fix_type: int  # GPS_FIX_TYPE: 0 none, 3 3D fix
    gps_satellites: int
    gps_position: GeoPoint
    gps_eph_m: float
    gps_epv_m: float
    gps_ground_speed_m_s: float
    gps_course_rad: float
    # battery
    battery_voltage_v: float
    battery_current_a: float
    battery_remaining_pct: float
    battery_consumed_mah: float
    battery_energy_used_wh: float
    electrical_power_w: float
    # air data for VFR_HUD
    ground_speed_m_s: float
    climb_rate_m_s: float
    throttle_pct: float
    # motors: PWM-equivalent outputs 1000..2000 us, rotor speeds rad/s
    motor_pwm_us: tuple[int, int, int, int]
    rotor_speed_rad_s: tuple[float, float, float, float]
    # health and missions
    prearm_ok: bool
    sensors_healthy: bool
    mission_current_seq: int
    mission_count: int
    rc_channels_us: tuple[int, ...] = field(default=())
