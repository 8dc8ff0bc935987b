"""What the flight modes, the mission runner and RTL see of the vehicle they fly.

``modes.py``, ``mission.py`` and ``rtl.py`` are given an object of this shape (the ``Vehicle``)
instead of importing the vehicle, so the imports point one way: ``vehicle`` -> ``modes`` ->
``mission`` -> ``rtl`` -> here. They read the parameters, the airframe and limits, where home is
and the mission items; they change nothing of the vehicle but its event queue.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from firmware_sitl.airframe import Airframe
from firmware_sitl.control import ControlLimits
from firmware_sitl.estimator import NavEstimate
from firmware_sitl.navigation import DescendGoal, SpeedLimits
from firmware_sitl.params import ParameterStore
from firmware_sitl.types import GeoPoint, MissionItem, Severity


@runtime_checkable
class VehicleView(Protocol):
    """The vehicle as its flight modes use it (``Vehicle`` satisfies it)."""

    params: ParameterStore
    airframe: Airframe
    limits: ControlLimits  # the cascade's limits (max thrust for STABILIZE's throttle)
    origin: GeoPoint  # EKF origin: AMSL mission altitudes are relative to it
    armed: bool
    landed: bool

    def home_ned(self) -> tuple[float, float, float]: ...

    def geodetic_to_ned(self, lat: float, lon: float, alt_amsl: float) -> tuple[float, ...]: ...

    def speed_limits(self) -> SpeedLimits: ...

    def descend_goal(self, est: NavEstimate, t_s: float,
                     point_ne: tuple[float, float]) -> DescendGoal: ...

    def mission(self) -> tuple[MissionItem, ...]: ...

    def emit(self, severity: Severity, text: str) -> None: ...

    def mission_item_reached(self, seq: int) -> None: ...
