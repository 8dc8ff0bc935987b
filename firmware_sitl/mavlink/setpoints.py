"""GUIDED setpoints and pilot sticks from MAVLink messages, validated at the edge.

SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT honour type_mask (ignore bits: X 1, Y 2, Z 4,
VX 8, VY 16, VZ 32, AX 64, AY 128, AZ 256, FORCE 512, YAW 1024, YAW_RATE 2048); a vector is
used only if none of its three bits is set, as ArduCopter does. Local frames: LOCAL_NED (1,
from home), LOCAL_OFFSET_NED (7, from the current position), BODY_NED (8, velocities and
accelerations rotated by yaw), BODY_OFFSET_NED (9). Every used number must be finite and in
range, or the message is refused with a reason and never reaches the vehicle.
"""

from __future__ import annotations

import math

import pymap3d

from firmware_sitl.types import GeoPoint, GuidedTarget, StickInput, Telemetry

POS_BITS, VEL_BITS, ACC_BITS = 0x7, 0x38, 0x1C0
FORCE_BIT, YAW_BIT, YAW_RATE_BIT = 0x200, 0x400, 0x800
MAX_POSITION_M = 20_000.0
MAX_SPEED_M_S = 50.0
MAX_ACCEL_M_S2 = 50.0
MAX_YAW_RATE_RAD_S = 10.0
FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED = 1, 7, 8, 9
FRAMES_AMSL = frozenset({0, 5})  # GLOBAL, GLOBAL_INT
FRAMES_RELATIVE = frozenset({3, 6})  # GLOBAL_RELATIVE_ALT(_INT)


class SetpointError(ValueError):
    """A setpoint that must not reach the vehicle; the message says why."""


def _vec(name: str, v: tuple[float, float, float], limit: float) -> tuple[float, float, float]:
    if not all(math.isfinite(c) for c in v):
        raise SetpointError(f"{name} not finite")
    if math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) > limit:
        raise SetpointError(f"{name} beyond {limit:g}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _rotate_yaw(v: tuple[float, float, float], yaw: float) -> tuple[float, float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _parts(mask: int, pos: tuple[float, float, float] | None, msg: object,
           ) -> tuple[tuple | None, tuple | None, tuple | None, float | None, float | None]:
    if mask & FORCE_BIT and (mask & ACC_BITS) != ACC_BITS:
        raise SetpointError("force setpoints unsupported")
    vel = None if mask & VEL_BITS else (msg.vx, msg.vy, msg.vz)  # type: ignore[attr-defined]
    acc = None if mask & ACC_BITS else (msg.afx, msg.afy, msg.afz)  # type: ignore[attr-defined]
    yaw = None if mask & YAW_BIT else float(msg.yaw)  # type: ignore[attr-defined]
    rate = None if mask & YAW_RATE_BIT else float(msg.yaw_rate)  # type: ignore[attr-defined]
    if pos is None and vel is None and acc is None:
        raise SetpointError("type_mask ignores pos, vel and acc")
    if vel is not None:
        vel = _vec("velocity", vel, MAX_SPEED_M_S)
    if acc is not None:
        acc = _vec("accel", acc, MAX_ACCEL_M_S2)
    if yaw is not None and not (math.isfinite(yaw) and abs(yaw) <= 4 * math.pi):
        raise SetpointError("yaw not finite")
    if rate is not None and not (math.isfinite(rate) and abs(rate) <= MAX_YAW_RATE_RAD_S):
        raise SetpointError("yaw rate not finite or > 10 rad/s")
    return pos, vel, acc, yaw, rate


def local_target(msg: object, tel: Telemetry) -> GuidedTarget:
    """GuidedTarget (NED from home) from SET_POSITION_TARGET_LOCAL_NED."""
    mask = int(msg.type_mask)  # type: ignore[attr-defined]
    frame = int(msg.coordinate_frame)  # type: ignore[attr-defined]
    if frame not in (FRAME_LOCAL_NED, FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED,
                     FRAME_BODY_OFFSET_NED):
        raise SetpointError(f"coordinate_frame {frame} is not a supported local frame")
    pos = None
    if not mask & POS_BITS:
        pos = _vec("position", (msg.x, msg.y, msg.z), MAX_POSITION_M)  # type: ignore
    pos, vel, acc, yaw, rate = _parts(mask, pos, msg)
    if frame in (FRAME_BODY_NED, FRAME_BODY_OFFSET_NED):
        pos = _rotate_yaw(pos, tel.yaw_rad) if pos is not None else None
        vel = _rotate_yaw(vel, tel.yaw_rad) if vel is not None else None
        acc = _rotate_yaw(acc, tel.yaw_rad) if acc is not None else None
    if pos is not None and frame != FRAME_LOCAL_NED:
        here = tel.position_ned_m
        pos = (here[0] + pos[0], here[1] + pos[1], here[2] + pos[2])
    return GuidedTarget(pos, vel, acc, yaw, rate)


def global_target(msg: object, tel: Telemetry) -> GuidedTarget:
    """GuidedTarget (NED from home) from SET_POSITION_TARGET_GLOBAL_INT."""
    mask = int(msg.type_mask)  # type: ignore[attr-defined]
    frame = int(msg.coordinate_frame)  # type: ignore[attr-defined]
    if frame not in FRAMES_AMSL | FRAMES_RELATIVE:
        raise SetpointError(f"coordinate_frame {frame} is not GLOBAL or GLOBAL_RELATIVE_ALT")
    pos = None
    if not mask & POS_BITS:
        if tel.home is None:
            raise SetpointError("global position setpoint before home is set")
        lat = msg.lat_int * 1e-7  # type: ignore[attr-defined]
        lon = msg.lon_int * 1e-7  # type: ignore[attr-defined]
        alt = float(msg.alt)  # type: ignore[attr-defined]
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise SetpointError(f"position {lat:.7f}, {lon:.7f}, {alt} m is out of range")
        pos = ned_from_global(lat, lon, alt, frame in FRAMES_RELATIVE, tel.home)
        pos = _vec("position", pos, MAX_POSITION_M)
    pos, vel, acc, yaw, rate = _parts(mask, pos, msg)
    return GuidedTarget(pos, vel, acc, yaw, rate)


def ned_from_global(lat: float, lon: float, alt_m: float, relative: bool,
                    home: GeoPoint) -> tuple[float, float, float]:
    """NED metres from home of a WGS-84 point; ``alt_m`` above home if ``relative``."""
    n, e, _ = pymap3d.geodetic2ned(lat, lon, home.altitude_amsl_m, home.latitude_deg,
                                   home.longitude_deg, home.altitude_amsl_m)
    down = -alt_m if relative else home.altitude_amsl_m - alt_m
    return (float(n), float(e), down)


# -- sticks ------------------------------------------------------------------------------------
def _axis(pwm: int, name: str) -> float:
    if not 800 <= pwm <= 2200:
        raise SetpointError(f"RC {name} {pwm} us is outside 800..2200")
    return max(-1.0, min(1.0, (pwm - 1500) / 500.0))


def sticks_from_rc_override(msg: object) -> StickInput | None:
    """StickInput from RC_CHANNELS_OVERRIDE (RCMAP 1 roll, 2 pitch, 3 throttle, 4 yaw).

    PWM 1000..2000 us; channel 2 low is pitch forward (as on a mode-2 transmitter), throttle
    1500 us is centre. A channel at 0 or 65535 is released (centred); all four: None.
    """
    raw = [msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw]  # type: ignore
    if all(r in (0, 65535) for r in raw):
        return None
    roll, pitch, thr, yaw = ((1500 if r in (0, 65535) else r) for r in raw)
    if not 800 <= thr <= 2200:
        raise SetpointError(f"RC throttle {thr} us is outside 800..2200")
    return StickInput(_axis(roll, "roll"), -_axis(pitch, "pitch"),
                      max(0.0, min(1.0, (thr - 1000) / 1000.0)), _axis(yaw, "yaw"))


def sticks_from_manual_control(msg: object) -> StickInput:
    """StickInput from MANUAL_CONTROL (x pitch forward+, y roll right+, z throttle 0..1000 with
    500 centre, r yaw clockwise+; each -1000..1000)."""
    x, y, z, r = msg.x, msg.y, msg.z, msg.r  # type: ignore[attr-defined]
    for name, v in (("x", x), ("y", y), ("z", z), ("r", r)):
        if not -1000 <= v <= 1000:
            raise SetpointError(f"MANUAL_CONTROL {name}={v} is outside -1000..1000")
    return StickInput(y / 1000.0, x / 1000.0, max(0.0, z / 1000.0), r / 1000.0)
