"""One consistent energy (Wh) and time (s) price for the router, the SOCP and the baseline.

From the SITL's own power law (``companion.planning.minenergy.power.PowerModel``, the aero model
every planner prices with), level flight in calm air:
- cruise at ``speed_m_s`` = argmin (P(v) + τ P_hover)/v over [1 m/s, v_max]: with τ = 0 the
  speed of least energy per metre (the max-range speed, 13.2 m/s for the f450; the baseline's
  choice), with the planner's time weight τ > 0 the price of the flight time too (τ = 1:
  15 m/s, +2.4 % energy per metre for 12 % less time), at ``cruise_w``;
- hover (dwell) at ``hover_w``;
- every stop (arriving at rest to dwell, leaving from rest) costs the time of the acceleration
  ramps, v/a for a stop-and-go, priced at hover power (the ramps' mean power is close to it);
- collecting in a slow pass at ``collect_speed_m_s`` = argmin P(v), the speed of least power
  (8 m/s and 161.5 W for the f450, 17 % under hover): the time a sensor's upload needs in its
  disk costs least there, and a metre of disk gives 1.9× the in-range time of a metre at 15 m/s;
  the two ramps between cruise and it cost (v − u)²/(a v) s more than cruising through.
A leg of length d between two stops takes d/v + v/a s and costs cruise_w·d/v + hover_w·v/a.
The wind is not priced here (the trajectory's estimate in ``trajectory.py`` does price it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planning.minenergy.power import PowerModel

WH_PER_J = 1.0 / 3600.0


@dataclass(frozen=True, slots=True)
class CostModel:
    speed_m_s: float  # cruise (m/s)
    cruise_w: float  # power at cruise (W)
    hover_w: float  # power in hover (W)
    a_max_m_s2: float
    collect_speed_m_s: float = 0.0  # slow passes (m/s): the speed of least power
    collect_w: float = 0.0  # power there (W)

    @staticmethod
    def of(v_max_m_s: float, a_max_m_s2: float, time_weight: float = 0.0,
           model: PowerModel | None = None) -> CostModel:
        m = model or PowerModel.of()
        v = np.linspace(1.0, max(v_max_m_s, 1.0), 200)
        air = np.column_stack([v, np.zeros_like(v), np.zeros_like(v)])
        p = m.power_w(air, np.zeros_like(air))
        hover = m.hover_power_w()
        k = int(np.argmin((p + time_weight * hover) / v))
        c = int(np.argmin(p))
        return CostModel(float(v[k]), float(p[k]), hover, a_max_m_s2, float(v[c]), float(p[c]))

    @property
    def wh_per_m(self) -> float:
        return self.cruise_w / self.speed_m_s * WH_PER_J

    @property
    def hover_wh_per_s(self) -> float:
        return self.hover_w * WH_PER_J

    @property
    def stop_s(self) -> float:
        """Extra time (s) of one stop-and-go against cruising through."""
        return self.speed_m_s / self.a_max_m_s2

    @property
    def collect_wh_per_m(self) -> float:
        return self.collect_w / self.collect_speed_m_s * WH_PER_J

    @property
    def slow_ramps_s(self) -> float:
        """Extra time (s) of slowing from cruise to the collection speed and back."""
        dv = self.speed_m_s - self.collect_speed_m_s
        return dv * dv / (self.a_max_m_s2 * self.speed_m_s)

    def leg_wh(self, distance_m: float | np.ndarray, dwell_s: float | np.ndarray = 0.0,
               stops: int = 1) -> float | np.ndarray:
        """Energy (Wh) of a leg flown at cruise, ``stops`` stop-and-goes, then a dwell."""
        return (self.wh_per_m * distance_m
                + self.hover_wh_per_s * (np.asarray(dwell_s) + stops * self.stop_s))

    def leg_s(self, distance_m: float | np.ndarray, dwell_s: float | np.ndarray = 0.0,
              stops: int = 1) -> float | np.ndarray:
        return distance_m / self.speed_m_s + np.asarray(dwell_s) + stops * self.stop_s
