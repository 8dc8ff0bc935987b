"""Electrical power of the rotors (firmware_sitl/aero.py's forward-flight law) and the battery.

Power: ``PowerModel`` is the vehicle's side of firmware_sitl.aero, the one energy model the SITL
and the planner share: per rotor Glauert inflow, induced + climb/propulsive + profile power over
the motor + ESC efficiency, the disk inflow from the airspeed (vehicle velocity minus wind) and
the thrust direction (−z body); plus avionics. In hover it is the momentum-theory value
T^1.5 / (sqrt(2 rho A) FM eta) per rotor, ~194 W for the thesis F450.

The battery is an open-circuit voltage over state of charge with a series internal resistance:
V_terminal = V_oc(SoC) - I R, I = P / V_terminal (solved exactly as a quadratic), and it
integrates charge (mAh) and energy (Wh) drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from firmware_sitl.aero import AeroConstants, quad_power_w, rotor_power_w
from firmware_sitl.airframe import Airframe

Vec3 = tuple[float, float, float]
LEVEL = (1.0, 0.0, 0.0, 0.0)  # body-to-NED quaternion of a level vehicle heading north


@dataclass(frozen=True, slots=True)
class PowerModel:
    """Electrical power (W) of the four rotors and the avionics (module docstring)."""

    aero: AeroConstants
    rotor_args: tuple[float, ...]  # aero.rotor_args, flattened once for the compiled law

    @staticmethod
    def of(af: Airframe) -> PowerModel:
        k = AeroConstants.of(af)
        return PowerModel(k, k.rotor_args)

    @property
    def avionics_w(self) -> float:
        return self.aero.avionics_w

    def rotor_power_w(self, thrust_n: float, v_through_m_s: float = 0.0,
                      v_inplane_m_s: float = 0.0) -> float:
        """One rotor at thrust T (N) and disk inflow V sin α, V cos α (m/s); hover by default."""
        return rotor_power_w(thrust_n, v_through_m_s, v_inplane_m_s, *self.rotor_args)

    def electrical_power_w(self, thrusts_n: tuple[float, ...], armed: bool,
                           air_velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0),
                           attitude: tuple[float, float, float, float] = LEVEL) -> float:
        """Total electrical power (W): the four rotors (if armed) plus avionics, the vehicle
        moving at ``air_velocity_ned_m_s`` relative to the air with the body-to-NED quaternion
        ``attitude`` (qw, qx, qy, qz)."""
        if not armed:
            return self.aero.avionics_w
        t1, t2, t3, t4 = thrusts_n
        van, vae, vad = air_velocity_ned_m_s
        qw, qx, qy, qz = attitude
        return self.aero.avionics_w + quad_power_w(t1, t2, t3, t4, van, vae, vad, qw, qx, qy,
                                                   qz, *self.rotor_args)


@dataclass(frozen=True, slots=True)
class BatteryState:
    """Charge and energy drawn so far, and the last terminal voltage and current."""

    consumed_mah: float
    energy_used_wh: float
    voltage_v: float
    current_a: float

    def remaining_pct(self, capacity_mah: float) -> float:
        return max(0.0, 100.0 * (1.0 - self.consumed_mah / capacity_mah))


class Battery:
    """Li-Po pack: OCV(SoC) table, internal resistance, charge and energy integration.

    The integration is compiled (``_draw``) on a float64 array (consumed mAh, energy Wh,
    terminal V, current A); ``state`` is the ``BatteryState`` of that array, built when read."""

    def __init__(self, af: Airframe) -> None:
        b = af.battery
        self.cells = b.cells
        self.capacity_mah = b.capacity_mah
        self.resistance_ohm = b.internal_resistance_ohm
        self._soc = np.array(b.ocv_soc, dtype=np.float64)
        self._ocv = np.array(b.ocv_cell_v, dtype=np.float64)
        v0 = self.open_circuit_v(1.0)
        self._s = np.array((0.0, 0.0, v0, 0.0))
        self._state: BatteryState | None = None

    @property
    def state(self) -> BatteryState:
        s = self._state
        if s is None:
            self._state = s = BatteryState(*self._s.tolist())
        return s

    @state.setter
    def state(self, s: BatteryState) -> None:
        self._s[:] = (s.consumed_mah, s.energy_used_wh, s.voltage_v, s.current_a)
        self._state = s

    def state_of_charge(self, consumed_mah: float | None = None) -> float:
        used = self.state.consumed_mah if consumed_mah is None else consumed_mah
        return _state_of_charge(used, float(self.capacity_mah))

    def open_circuit_v(self, soc: float) -> float:
        """Pack open-circuit voltage (V) at state of charge ``soc`` (0..1), linear in the table."""
        return _open_circuit_v(self._soc, self._ocv, float(self.cells), soc)

    def resting_voltage_v(self) -> float:
        """Voltage with the load's sag removed (what battery failsafes compare), V."""
        return self.state.voltage_v + self.state.current_a * self.resistance_ohm

    def integrate(self, power_w: float, dt_s: float) -> None:
        """Draw ``power_w`` (W) for ``dt_s`` (s): V = V_oc - I R and P = V I give I; integrate
        charge and energy."""
        _draw(self._s, self._soc, self._ocv, float(self.cells), self.resistance_ohm,
              float(self.capacity_mah), power_w, dt_s)
        self._state = None

    def draw(self, power_w: float, dt_s: float) -> BatteryState:
        """``integrate``, returning the new state."""
        self.integrate(power_w, dt_s)
        return self.state


@njit(cache=True)
def _state_of_charge(consumed_mah, capacity_mah):
    """max(0.0, min(1.0, 1 - consumed / capacity)) with Python's min/max semantics."""
    x = 1.0 - consumed_mah / capacity_mah
    x = x if x < 1.0 else 1.0
    return x if x > 0.0 else 0.0


@njit(cache=True)
def _open_circuit_v(soc_table, ocv_table, cells, soc):
    """Pack open-circuit voltage (V): the cell table (bisect_right's interval) times cells."""
    i = np.searchsorted(soc_table, soc, side="right")
    i = min(max(i, 1), len(soc_table) - 1)
    s0, s1 = soc_table[i - 1], soc_table[i]
    v0, v1 = ocv_table[i - 1], ocv_table[i]
    return cells * (v0 + (v1 - v0) * (soc - s0) / (s1 - s0))


@njit(cache=True)
def _draw(s, soc_table, ocv_table, cells, resistance_ohm, capacity_mah, power_w, dt_s):
    """``Battery.integrate`` on the state array ``s`` in place."""
    voc = _open_circuit_v(soc_table, ocv_table, cells, _state_of_charge(s[0], capacity_mah))
    disc = voc * voc - 4.0 * resistance_ohm * power_w
    if disc <= 0.0:  # more power asked than the pack can deliver: it browns out at V_oc/2
        current = voc / (2.0 * resistance_ohm)
    else:
        current = (voc - math.sqrt(disc)) / (2.0 * resistance_ohm)
    voltage = voc - current * resistance_ohm
    s[0] = s[0] + current * dt_s / 3.6
    s[1] = s[1] + voltage * current * dt_s / 3600.0
    s[2] = voltage
    s[3] = current
