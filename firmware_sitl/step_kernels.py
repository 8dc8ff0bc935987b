"""The vehicle's 4 ms step in two compiled calls around the flight modes (which stay Python).

``sense``: specific force -> IMU and magnetometer readings -> estimator prediction -> GPS fix
correction (the fix itself is made in Python at 10 Hz) -> barometer reading and correction ->
the estimate. ``act``: setpoint -> PD cascade -> mixer -> motor lag -> wrench (the fused
chains of kernels.py) -> rotor thrusts -> RK4 (rigid_body) -> ground contact -> the battery's
thrust integral and, when due, the electrical power (aero).

Every stage is the compiled function the plain-Python step called, or the same operations in
the same order (no fastmath), so a flight is bit for bit the flight of the Python glue this
replaced (tests/unit/test_sitl_kernels.py hashes one at every step). Per-rotor thrust is
``k_F * w ** 2`` through libm's pow as CPython computes it: the exponent is read from the
constants array (``B_TWO``), so LLVM cannot rewrite it into ``w * w``, which differs in the
last bit now and then.

State: one float64 array per vehicle (``V_*`` layout) holds the true state, rotors, wind,
ground contact, the GPS fix handed in and the estimate handed out; the estimator's and the
sensors' arrays are their own (estimator.py ``E_*``, sensors.py ``S_*``). Constants: the
control array of kernels.py and the body/power array ``B_*`` built by ``pack_body``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from firmware_sitl import kernels
from firmware_sitl.aero import body_air_velocity, quad_power_w
from firmware_sitl.airframe import GRAVITY_M_S2
from firmware_sitl.estimator import (
    E_N,
    E_P,
    E_Q,
    E_QW,
    E_QX,
    E_QY,
    E_QZ,
    E_R,
    E_SIZE,
    _euler_zyx,
    correct_baro_into,
    correct_gps_into,
    predict_into,
)
from firmware_sitl.rigid_body import _ground_contact, _rk4, _yaw_of
from firmware_sitl.sensors import (
    NORMALS_BLOCK,
    S_ORIGIN_AMSL,
    S_SIZE,
    baro_reading,
    heading_reading,
    imu_reading,
)

# -- the vehicle's state array ----
V_X = 0  # 13 floats: the rigid-body state (rigid_body.py): NED m, m/s, quaternion, FRD rad/s
(V_W1, V_W2, V_W3, V_W4,  # rotor speeds, rad/s
 V_T1, V_T2, V_T3, V_T4,  # rotor thrusts k_F w^2, N
 V_TS1, V_TS2, V_TS3, V_TS4,  # thrust integrals since the last battery update, N per step
 V_THRUST_CMD,  # collective thrust command, N
 V_WIND_N, V_WIND_E, V_WIND_D,  # air-mass velocity held over the step, m/s NED
 V_CONTACT, V_CONTACT_CHANGE_S,  # 1.0 touching the ground; sim time it last changed, s
 V_POWER,  # electrical power at the last battery update, W
 V_LAST_BARO_S,  # sim time of the last barometer correction, s
 V_FIX_TYPE, V_FIX_T, V_FIX_N, V_FIX_E, V_FIX_VN, V_FIX_VE, V_FIX_VD,  # fix handed to sense
 ) = range(13, 40)
V_EST = 40  # 12 floats out of sense: position NED m, velocity NED m/s, roll, pitch, yaw rad,
#             rates FRD rad/s (the NavEstimate's fields in order)
V_SIZE = 52

# -- the body and power constants ----
(B_MASS, B_IXX, B_IYY, B_IZZ,  # kg, kg m^2
 B_KX, B_KY, B_KZ,  # drag acceleration per (m/s)^2 along body x, y, z, 1/m
 B_WEIGHT, B_STEP,  # N; s
 B_OMEGA_MIN, B_IDLE_THRUST,  # spin-idle rotor speed rad/s and its collective thrust N
 B_AVIONICS_W, B_TWO,  # W; the exponent 2.0 of the per-rotor thrust (module docstring)
 ) = range(13)
B_ROTOR = 13  # 8 floats: aero.AeroConstants.rotor_args
B_SIZE = 21

# -- the workspace: every array the step reads, in one, so each kernel call passes one array
# (numba's dispatch costs about 0.1 us per argument); the parts are views ----
W_V = 0  # the vehicle state (V_*)
W_E = W_V + V_SIZE  # the estimator's state (estimator.E_*)
W_SK = W_E + E_SIZE  # the sensors' constants (sensors.S_*)
W_NS = W_SK + S_SIZE  # the noise stream's state (2 floats, sensors._Normals.state)
W_K = W_NS + 2  # the control constants (kernels.CONSTANTS)
W_B = W_K + kernels.CONSTANTS  # the body constants (B_*)
W_BLOCK = W_B + B_SIZE  # the noise block being served
W_NEXT = W_BLOCK + NORMALS_BLOCK  # the noise block drawn ahead
W_SIZE = W_NEXT + NORMALS_BLOCK

BATTERY_EVERY = 5  # steps per battery update (20 ms)

# setpoint kinds of ``act``
DISARMED, IDLE, POSITION, ALT_HOLD, ATTITUDE = range(5)


def pack_body(body, rotors, power_model, weight_n: float, step_s: float) -> np.ndarray:
    """The ``B_*`` array of rigid_body.BodyConstants, motors.RotorConstants and
    power.PowerModel."""
    return np.array((
        body.mass_kg, body.ixx, body.iyy, body.izz, *body.drag_per_mass_1_m, weight_n, step_s,
        rotors.omega_min_rad_s, 4 * rotors.thrust_min_n, power_model.avionics_w, 2.0,
        *power_model.rotor_args), dtype=np.float64)


def new_state(x: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(workspace, its vehicle state view) at rest in contact with the ground, rotors
    stopped."""
    w = np.zeros(W_SIZE)
    v = w[W_V:W_V + V_SIZE]
    v[V_X:V_X + 13] = x
    v[V_CONTACT] = 1.0
    return w, v


def adopt(w: np.ndarray, estimator, sensors) -> None:
    """Move the estimator's state, the sensors' constants and their noise stream into the
    workspace ``w``: their attributes become views of it, with the same values."""
    for obj, name, at in ((estimator, "state", W_E), (sensors, "k", W_SK),
                          (sensors.rng, "state", W_NS), (sensors.rng, "block", W_BLOCK),
                          (sensors.rng, "next_block", W_NEXT)):
        a = getattr(obj, name)
        view = w[at:at + a.size]
        view[:] = a
        setattr(obj, name, view)


def put_constants(w: np.ndarray, k: np.ndarray, b: np.ndarray) -> None:
    """The control (kernels.pack_constants) and body (pack_body) constants into ``w``."""
    w[W_K:W_K + kernels.CONSTANTS] = k
    w[W_B:W_B + B_SIZE] = b


@njit(cache=True)
def sense_in(w, t, landed, have_fix):
    """``sense`` on the workspace's parts."""
    return sense(w[W_V:W_E], w[W_E:W_SK], w[W_B:W_BLOCK], w[W_SK:W_NS], w[W_BLOCK:W_NEXT],
                 w[W_NEXT:W_SIZE], w[W_NS:W_K], t, landed, have_fix)


@njit(cache=True)
def truth_in(w):
    """``truth`` on the workspace's vehicle state."""
    return truth(w[W_V:W_E])


@njit(cache=True)
def act_in(w, sp, kind, t, battery_due, armed):
    """``act`` on the workspace's parts."""
    return act(w[W_V:W_E], w[W_K:W_B], w[W_B:W_BLOCK], sp, kind, t, battery_due, armed)


@njit(cache=True)
def rotor_thrusts(w1, w2, w3, w4, k_f, two):
    """Per-rotor thrust k_F w ** 2 (N) for speeds in rad/s, bit for bit CPython's float power:
    ``two`` is 2.0 passed at run time (module docstring)."""
    return k_f * w1 ** two, k_f * w2 ** two, k_f * w3 ** two, k_f * w4 ** two


@njit(cache=True)
def sense(v, e, b, sk, block, next_block, nstate, t, landed, have_fix):
    """Sensors and estimator for one step (noise on), the estimate into ``v[V_EST:]``.

    ``sk``, ``block``, ``next_block``, ``nstate``: sensors.Sensors' constants and its noise
    stream (sensors._Normals); ``have_fix``: a GPS fix is in ``v[V_FIX_*]``; ``landed``: the
    land detector's verdict (zero-velocity update). Returns (True when the noise stream moved
    to its block drawn ahead: call ``_Normals.after_compiled``; then the NavEstimate's fields)."""
    qw, qx, qy, qz = v[V_X + 6], v[V_X + 7], v[V_X + 8], v[V_X + 9]
    if v[V_CONTACT] != 0.0 and v[V_THRUST_CMD] <= b[B_WEIGHT]:
        fx, fy, fz = 0.0, 0.0, -GRAVITY_M_S2  # resting: the ground holds the weight
    else:  # rigid_body.specific_force_body
        thrust = v[V_T1] + v[V_T2] + v[V_T3] + v[V_T4]
        bx, by, bz = body_air_velocity(v[V_X + 3] - v[V_WIND_N], v[V_X + 4] - v[V_WIND_E],
                                       v[V_X + 5] - v[V_WIND_D], qw, qx, qy, qz)
        fx = -b[B_KX] * abs(bx) * bx
        fy = -b[B_KY] * abs(by) * by
        fz = -b[B_KZ] * abs(bz) * bz - thrust / b[B_MASS]
    g0, g1, g2, f0, f1, f2 = imu_reading(sk, block, next_block, nstate, v[V_X + 10],
                                         v[V_X + 11], v[V_X + 12], fx, fy, fz)
    heading = heading_reading(sk, block, next_block, nstate, _yaw_of(qw, qx, qy, qz))
    predict_into(e, f0, f1, f2, g0, g1, g2, heading, b[B_STEP], landed)
    if have_fix:
        correct_gps_into(e, v[V_FIX_TYPE], v[V_FIX_T], v[V_FIX_N], v[V_FIX_E], v[V_FIX_VN],
                         v[V_FIX_VE], v[V_FIX_VD])
    due, alt = baro_reading(sk, block, next_block, nstate, t, v[V_X + 2])
    if due:
        correct_baro_into(e, sk[S_ORIGIN_AMSL], alt, t - v[V_LAST_BARO_S])
        v[V_LAST_BARO_S] = t
    roll, pitch, yaw = _euler_zyx(e[E_QW], e[E_QX], e[E_QY], e[E_QZ])
    o = V_EST
    for i in range(6):  # position and velocity are adjacent in both layouts
        v[o + i] = e[E_N + i]
    v[o + 6], v[o + 7], v[o + 8] = roll, pitch, yaw
    v[o + 9], v[o + 10], v[o + 11] = e[E_P], e[E_Q], e[E_R]
    return (nstate[1] != 0.0, (e[E_N], e[E_N + 1], e[E_N + 2]),
            (e[E_N + 3], e[E_N + 4], e[E_N + 5]), roll, pitch, yaw, (e[E_P], e[E_Q], e[E_R]))


@njit(cache=True)
def truth(v):
    """Ideal sensors (noise off): the estimate is the true state (rigid_body.euler_zyx).
    Returns the NavEstimate's fields."""
    o = V_EST
    for i in range(6):
        v[o + i] = v[V_X + i]
    roll, pitch, yaw = _euler_zyx(v[V_X + 6], v[V_X + 7], v[V_X + 8], v[V_X + 9])
    v[o + 6], v[o + 7], v[o + 8] = roll, pitch, yaw
    v[o + 9], v[o + 10], v[o + 11] = v[V_X + 10], v[V_X + 11], v[V_X + 12]
    return ((v[V_X], v[V_X + 1], v[V_X + 2]), (v[V_X + 3], v[V_X + 4], v[V_X + 5]), roll, pitch,
            yaw, (v[V_X + 10], v[V_X + 11], v[V_X + 12]))


@njit(cache=True)
def act(v, k, b, sp, kind, t, battery_due, armed):
    """Setpoint ``sp`` (a float tuple laid out per ``kind``, see ``Vehicle._setpoint``) to the
    rotors, then the rigid body one step. Returns False when the cascade's mix was not finite
    (the speeds were held and the thrust command kept). ``battery_due``: also the power at
    the mean thrusts since the last update into ``v[V_POWER]`` (the thrust integrals reset;
    evaluated at the battery's 50 Hz: the thrusts' spread within 20 ms changes the mean power by
    < 0.1 %)."""
    w1, w2, w3, w4 = v[V_W1], v[V_W2], v[V_W3], v[V_W4]
    o = V_EST
    ok = True
    if kind <= IDLE:  # DISARMED or IDLE
        if kind == IDLE:
            v[V_THRUST_CMD], c = b[B_IDLE_THRUST], b[B_OMEGA_MIN]
        else:
            v[V_THRUST_CMD], c = 0.0, 0.0
        w1, w2, w3, w4, f, tx, ty, tz = kernels.fixed_rotor_step(c, k, w1, w2, w3, w4)
    else:
        roll, pitch, yaw = v[o + 6], v[o + 7], v[o + 8]
        rp, rq, rr = v[o + 9], v[o + 10], v[o + 11]
        if kind == POSITION:
            ok, cmd, w1, w2, w3, w4, f, tx, ty, tz = kernels.position_rotor_step(
                v[o], v[o + 1], v[o + 2], v[o + 3], v[o + 4], v[o + 5], roll, pitch, yaw, rp,
                rq, rr, sp[0], sp[1], sp[2], sp[3], sp[4], sp[5], sp[6], sp[7], sp[8], sp[9],
                sp[10], sp[11], sp[12], sp[13], sp[14], k, w1, w2, w3, w4)
        elif kind == ALT_HOLD:
            ok, cmd, w1, w2, w3, w4, f, tx, ty, tz = kernels.alt_hold_rotor_step(
                v[o + 2], v[o + 5], roll, pitch, yaw, rp, rq, rr, sp[0], sp[1], sp[2], sp[3],
                sp[4], sp[5], k, w1, w2, w3, w4)
        else:
            ok, cmd, w1, w2, w3, w4, f, tx, ty, tz = kernels.attitude_rotor_step(
                roll, pitch, yaw, rp, rq, rr, sp[0], sp[1], sp[2], sp[3], sp[4], sp[5], sp[6],
                sp[7], k, w1, w2, w3, w4)
        if ok:
            v[V_THRUST_CMD] = cmd
    v[V_W1], v[V_W2], v[V_W3], v[V_W4] = w1, w2, w3, w4
    t1, t2, t3, t4 = rotor_thrusts(w1, w2, w3, w4, k[kernels.K_F], b[B_TWO])
    v[V_T1], v[V_T2], v[V_T3], v[V_T4] = t1, t2, t3, t4
    x = (v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11], v[12])
    wn, we, wd = v[V_WIND_N], v[V_WIND_E], v[V_WIND_D]
    x = _rk4(x, f, tx, ty, tz, b[B_MASS], b[B_IXX], b[B_IYY], b[B_IZZ], wn, we, wd, b[B_KX],
             b[B_KY], b[B_KZ], b[B_STEP])
    x, contact = _ground_contact(x)
    for i in range(13):
        v[V_X + i] = x[i]
    c = 1.0 if contact else 0.0
    if c != v[V_CONTACT]:
        v[V_CONTACT], v[V_CONTACT_CHANGE_S] = c, t
    v[V_TS1] += t1
    v[V_TS2] += t2
    v[V_TS3] += t3
    v[V_TS4] += t4
    if battery_due:  # Vehicle._draw_battery, power.PowerModel.electrical_power_w
        power = b[B_AVIONICS_W]
        if armed:
            r = B_ROTOR
            s = 1.0 / BATTERY_EVERY  # the mean over the battery's steps
            power = power + quad_power_w(
                v[V_TS1] * s, v[V_TS2] * s, v[V_TS3] * s, v[V_TS4] * s, x[3] - wn, x[4] - we,
                x[5] - wd, x[6], x[7], x[8], x[9], b[r], b[r + 1], b[r + 2], b[r + 3],
                b[r + 4], b[r + 5], b[r + 6], b[r + 7])
        v[V_POWER] = power
        v[V_TS1] = v[V_TS2] = v[V_TS3] = v[V_TS4] = 0.0
    return ok

