"""Shared pytest configuration: the SITL fixtures (`sitl_factory`, `sitl_vehicle`).

MAVLINK20 is set before anything imports pymavlink, so `mavutil` speaks MAVLink 2 (and uses
the v2 dialect for `mavutil.mavlink`) from the first byte, as our vehicles do.
"""

import os

os.environ.setdefault("MAVLINK20", "1")

pytest_plugins = ["firmware_sitl.testing"]
