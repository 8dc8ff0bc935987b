"""The SITL vehicle is composed of parts that each see it through a narrow interface.

The flight modes and the mission runner get a ``VehicleView``, the command surface a
``CommandTarget``, the telemetry snapshot a ``TelemetrySource``; the ``Vehicle`` satisfies all
three and mixes nothing in. That none of these modules imports the vehicle is the import
contract "no import circles in firmware_sitl" (tests/unit/test_import_contracts.py).
"""

from __future__ import annotations

import pytest

from firmware_sitl.commands import CommandTarget, VehicleCommands
from firmware_sitl.telemetry import TelemetrySource
from firmware_sitl.vehicle import Vehicle, VehicleConfig
from firmware_sitl.vehicle_view import VehicleView

pytestmark = pytest.mark.unit


def test_the_vehicle_satisfies_each_parts_interface() -> None:
    v = Vehicle(VehicleConfig(noise=False))
    for interface in (VehicleView, CommandTarget, TelemetrySource):
        assert isinstance(v, interface), interface.__name__
    assert isinstance(v.commands, VehicleCommands) and v.commands.v is v
    assert v.modes.v is v and v.modes.mission.v is v


def test_the_vehicle_mixes_nothing_in() -> None:
    assert Vehicle.__bases__ == (object,)
    assert not hasattr(Vehicle, "arm") and not hasattr(Vehicle, "set_mode")
