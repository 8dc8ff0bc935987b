"""Electrical power of the rotors (momentum theory) and the 3S Li-Po battery.

Per rotor, ideal induced power at thrust T is T^1.5 / sqrt(2 rho A) (momentum theory, hover);
the electrical power drawn is that over the figure of merit FM and the motor + ESC efficiency
eta: P_e = T^1.5 / (sqrt(2 rho A) FM eta). For the thesis F450 this is ~192 W in hover.

The battery is an open-circuit voltage over state of charge with a series internal resistance:
V_terminal = V_oc(SoC) - I R, I = P / V_terminal (solved exactly as a quadratic), and it
integrates charge (mAh) and energy (Wh) drawn.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from firmware_sitl.airframe import Airframe


@dataclass(frozen=True, slots=True)
class PowerModel:
    coefficient_w_per_n15: float  # 1 / (sqrt(2 rho A) FM eta)
    avionics_w: float

    @staticmethod
    def of(af: Airframe) -> PowerModel:
        p = af.power
        ideal = math.sqrt(2.0 * p.air_density_kg_m3 * af.rotor.disk_area_m2)
        return PowerModel(1.0 / (ideal * p.figure_of_merit * p.motor_esc_efficiency),
                          p.avionics_power_w)

    def rotor_power_w(self, thrust_n: float) -> float:
        return self.coefficient_w_per_n15 * max(thrust_n, 0.0) ** 1.5

    def electrical_power_w(self, thrusts_n: tuple[float, ...], armed: bool) -> float:
        """Total electrical power (W): the four rotors (if armed) plus avionics."""
        if not armed:
            return self.avionics_w
        c = self.coefficient_w_per_n15
        return self.avionics_w + sum(c * max(t, 0.0) ** 1.5 for t in thrusts_n)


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
    """Li-Po pack: OCV(SoC) table, internal resistance, charge and energy integration."""

    def __init__(self, af: Airframe) -> None:
        b = af.battery
        self.cells = b.cells
        self.capacity_mah = b.capacity_mah
        self.resistance_ohm = b.internal_resistance_ohm
        self._soc = b.ocv_soc
        self._ocv = b.ocv_cell_v
        v0 = self.open_circuit_v(1.0)
        self.state = BatteryState(0.0, 0.0, v0, 0.0)

    def state_of_charge(self, consumed_mah: float | None = None) -> float:
        used = self.state.consumed_mah if consumed_mah is None else consumed_mah
        return max(0.0, min(1.0, 1.0 - used / self.capacity_mah))

    def open_circuit_v(self, soc: float) -> float:
        """Pack open-circuit voltage (V) at state of charge ``soc`` (0..1), linear in the table."""
        i = min(max(bisect.bisect_right(self._soc, soc), 1), len(self._soc) - 1)
        s0, s1 = self._soc[i - 1], self._soc[i]
        v0, v1 = self._ocv[i - 1], self._ocv[i]
        return self.cells * (v0 + (v1 - v0) * (soc - s0) / (s1 - s0))

    def resting_voltage_v(self) -> float:
        """Voltage with the load's sag removed (what battery failsafes compare), V."""
        return self.state.voltage_v + self.state.current_a * self.resistance_ohm

    def draw(self, power_w: float, dt_s: float) -> BatteryState:
        """Draw ``power_w`` for ``dt_s``: V = V_oc - I R and P = V I give I; integrate."""
        voc = self.open_circuit_v(self.state_of_charge())
        disc = voc * voc - 4.0 * self.resistance_ohm * power_w
        if disc <= 0.0:  # more power asked than the pack can deliver: it browns out at V_oc/2
            current = voc / (2.0 * self.resistance_ohm)
        else:
            current = (voc - math.sqrt(disc)) / (2.0 * self.resistance_ohm)
        voltage = voc - current * self.resistance_ohm
        s = self.state
        self.state = BatteryState(
            s.consumed_mah + current * dt_s / 3.6,
            s.energy_used_wh + voltage * current * dt_s / 3600.0,
            voltage,
            current,
        )
        return self.state
