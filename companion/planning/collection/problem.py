"""The collection problem: a farm's sensors, k vehicles, their batteries, the sky they share.

Mission frame (``companion.geo.MissionFrame``): x east, y north (m) on the tangent plane at the
frame's origin, z up above the vehicles' homes (the sensors sit on the ground at that height).
Each vehicle flies its own altitude layer, ``altitude_m + k × separation_m`` for the k-th
vehicle (k = 0, 1, …): layers ``separation_m`` apart keep the vehicles apart wherever their
routes cross (the climb and the descent are vertical over each home, and homes must be
``separation_m`` apart). A sensor is in range inside the horizontal disk
``Sensor.disk_radius_m(layer)`` of its layer, shrunk by ``tracking_margin_m`` (the vehicle may
be that far off its reference); a vehicle whose layer is too high for a sensor's range cannot
take that sensor.

Obstacles are the planners' 2-D obstacles (``companion.planner.planning_obstacles(…, dim=2)``:
``Circle``/``Box`` in the mission frame), kept ``safety_distance_m`` away.

``CollectionError`` (a ``PlanningError``) names the sensor (or vehicle) and the cause; it is
raised by ``validate`` for a sensor inside an obstacle, out of every layer's reach, a vehicle
without usable energy, two homes too close, and by the planner for a farm the batteries cannot
cover. A range ≤ 0 never gets here: ``ecoswarm_common.farm.Sensor`` refuses it (``FarmError``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.geo import MissionFrame
from companion.planning.errors import PlanningError
from companion.planning.geometry import Box, Circle, point_inside_inflated
from ecoswarm_common.farm import Farm, Sensor


class CollectionError(PlanningError):
    """A collection that cannot be planned; ``sensor``/``vehicle`` name what is at fault."""

    cause = "collection_infeasible"

    def __init__(self, message: str, *, sensor: str | None = None, vehicle: int | None = None,
                 field: str | None = None) -> None:
        where = f"sensor {sensor!r}: " if sensor else (f"vehicle {vehicle}: " if vehicle else "")
        super().__init__(where + message, field=field)
        self.sensor, self.vehicle = sensor, vehicle


@dataclass(frozen=True, slots=True)
class CollectionVehicle:
    """One vehicle: its MAVLink system id, home (mission frame, m) and usable battery (Wh)."""

    sysid: int
    home_east_m: float
    home_north_m: float
    battery_wh: float

    @property
    def home_m(self) -> np.ndarray:
        return np.array([self.home_east_m, self.home_north_m])


@dataclass(frozen=True, slots=True)
class Reserve:
    """What each vehicle must still hold on landing: ``wh`` if set, else ``fraction`` of its
    battery (the operator sets one)."""

    fraction: float = 0.2
    wh: float | None = None

    def of(self, battery_wh: float) -> float:
        return self.wh if self.wh is not None else self.fraction * battery_wh


@dataclass(frozen=True)
class CollectionProblem:
    """Everything the collection planner needs (module docstring for frames and layers)."""

    farm: Farm
    frame: MissionFrame
    vehicles: tuple[CollectionVehicle, ...]
    reserve: Reserve = field(default_factory=Reserve)
    altitude_m: float = 10.0  # lowest layer, above the homes (m)
    separation_m: float = 5.0  # between layers and between homes (m)
    v_max_m_s: float = 15.0
    a_max_m_s2: float = 3.0
    obstacles: tuple[Circle | Box, ...] = ()  # 2-D planning obstacles, mission frame
    safety_distance_m: float = 5.0  # from obstacles (m)
    wind_speed_m_s: float = 0.0  # the operator's estimate, priced in the energy
    wind_from_deg: float = 0.0  # where it blows from, clockwise from north
    tracking_margin_m: float = 3.0  # disks shrunk by this (m): tracking error
    routing_time_limit_s: float = 2.0  # OR-Tools search, always bounded
    socp_time_limit_s: float = 2.0  # each route's SOCP (Clarabel)

    @property
    def sensors(self) -> tuple[Sensor, ...]:
        return self.farm.sensors

    def sensor_xy_m(self) -> np.ndarray:
        """(N, 2) sensor positions in the mission frame (x east, y north, m)."""
        return np.array([self.frame.to_local(s.lat_deg, s.lon_deg) for s in self.sensors])

    def layer_m(self, k: int) -> float:
        """Altitude (m above home) of the k-th vehicle's layer."""
        return self.altitude_m + k * self.separation_m

    def disk_radius_m(self, sensor: Sensor, k: int) -> float:
        """Usable in-range radius (m) of ``sensor`` for the k-th vehicle; ≤ 0: out of reach."""
        return sensor.disk_radius_m(self.layer_m(k)) - self.tracking_margin_m

    def slowest_rate_kb_s(self, sensor: Sensor, k: int) -> float:
        """The rate (kB/s) at the edge of the usable disk: what the plan counts on in range."""
        r = max(self.disk_radius_m(sensor, k) + self.tracking_margin_m, 0.0)
        return sensor.rate_kb_s(min(math.hypot(r, self.layer_m(k)), sensor.range_m))

    @property
    def wind_enu_m_s(self) -> np.ndarray:
        to = math.radians(self.wind_from_deg) + math.pi
        return np.array([self.wind_speed_m_s * math.sin(to),
                         self.wind_speed_m_s * math.cos(to), 0.0])


def validate(problem: CollectionProblem) -> None:
    """Raise CollectionError naming the sensor or vehicle unless the problem can be planned."""
    p = problem
    for name, value in (("altitude_m", p.altitude_m), ("v_max_m_s", p.v_max_m_s),
                        ("a_max_m_s2", p.a_max_m_s2), ("separation_m", p.separation_m),
                        ("routing_time_limit_s", p.routing_time_limit_s),
                        ("socp_time_limit_s", p.socp_time_limit_s)):
        if not math.isfinite(value) or value <= 0.0:
            raise CollectionError(f"{name} = {value!r} must be > 0", field=name)
    for name, value in (("safety_distance_m", p.safety_distance_m),
                        ("tracking_margin_m", p.tracking_margin_m),
                        ("wind_speed_m_s", p.wind_speed_m_s)):
        if not math.isfinite(value) or value < 0.0:
            raise CollectionError(f"{name} = {value!r} must be ≥ 0", field=name)
    if not p.vehicles:
        raise CollectionError("needs at least one vehicle", field="vehicles")
    if not p.sensors:
        raise CollectionError("the farm has no sensors", field="sensors")
    homes = np.array([v.home_m for v in p.vehicles])
    for i, v in enumerate(p.vehicles):
        reserve = p.reserve.of(v.battery_wh)
        if not math.isfinite(v.battery_wh) or v.battery_wh <= 0.0:
            raise CollectionError(f"battery {v.battery_wh!r} Wh must be > 0", vehicle=v.sysid,
                                  field=f"vehicles[{i}].battery_wh")
        if not math.isfinite(reserve) or not 0.0 <= reserve < v.battery_wh:
            raise CollectionError(f"reserve {reserve!r} Wh is not in [0, battery "
                                  f"{v.battery_wh:g} Wh)", vehicle=v.sysid, field="reserve")
        for j in range(i):
            if np.linalg.norm(homes[i] - homes[j]) < p.separation_m:
                raise CollectionError(f"home is less than the separation {p.separation_m:g} m "
                                      f"from vehicle {p.vehicles[j].sysid}'s", vehicle=v.sysid,
                                      field=f"vehicles[{i}].home")
        for o in p.obstacles:
            if point_inside_inflated(o, v.home_m, p.safety_distance_m):
                raise CollectionError("home is inside an obstacle (with the safety distance)",
                                      vehicle=v.sysid, field=f"vehicles[{i}].home")
    xy = p.sensor_xy_m()
    for i, s in enumerate(p.sensors):
        for o in p.obstacles:
            if point_inside_inflated(o, xy[i], p.safety_distance_m):
                raise CollectionError(f"is inside an obstacle (with the safety distance "
                                      f"{p.safety_distance_m:g} m)", sensor=s.name,
                                      field=f"sensors[{i}]")
        if all(p.disk_radius_m(s, k) <= 0.0 for k in range(len(p.vehicles))):
            raise CollectionError(f"range {s.range_m:g} m does not reach the lowest layer at "
                                  f"{p.altitude_m:g} m with the tracking margin "
                                  f"{p.tracking_margin_m:g} m", sensor=s.name,
                                  field=f"sensors[{i}].range_m")
