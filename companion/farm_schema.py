"""The farm collection's API schemas, shared by the companion's and the GCS's APIs.

The fields of ``ecoswarm_common.sensor_report`` (``SensorReport.as_dict``, ``farm_progress``);
kB throughout. A module of its own so that the GCS imports it without the companion's app.
"""

from __future__ import annotations

from pydantic import BaseModel


class SensorOut(BaseModel):
    """One farm sensor as one vehicle reports it (kB; None: not reported yet); the fields of
    ecoswarm_common.sensor_report.SensorReport."""

    index: int  # 0-based, the sensor's place in the farm file the SITL flies
    data_kb: float | None
    collected_kb: float | None  # in total, by every vehicle of the vehicle's SITL process
    remaining_kb: float | None
    by_vehicle_kb: float | None  # by this vehicle


class FarmSensorOut(BaseModel):
    index: int
    data_kb: float | None  # None until a vehicle reported it
    collected_kb: float | None  # the largest total any vehicle reported
    remaining_kb: float | None
    by_sysid_kb: dict[str, float]  # what each vehicle says it collected (kB), by sysid
    # one companion per vehicle (the GCS's gcs.members): the member whose share it is now
    assigned_sysid: int | None = None


class FarmProgressOut(BaseModel):
    """Every vehicle's reports folded (ecoswarm_common.sensor_report.farm_progress)."""

    sensors: list[FarmSensorOut]
    data_kb: float  # summed over the sensors whose data volume is known
    collected_kb: float
    complete: int  # sensors whose data are all in
    fraction: float | None  # collected / data; None before any report
