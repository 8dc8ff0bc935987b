"""Local NED <-> WGS-84 for the telemetry path: pymap3d, re-anchored, first order in between.

pymap3d's ``ned2geodetic`` costs ~90 us a call, too much at telemetry rates for a SITL that runs
100x real time. ``NedToGeodetic`` calls pymap3d exactly at an anchor point (and at two points
1 m north and east of it, for the Jacobian) and moves along the first-order expansion within
``REANCHOR_M`` of the anchor. The neglected second-order terms are below d^2 / R_earth:
(20 m)^2 / 6.4e6 m = 6e-5 m, far under the 1e-7 deg (1 cm) resolution of MAVLink positions.
"""

from __future__ import annotations

import math

import pymap3d

from firmware_sitl.types import GeoPoint

REANCHOR_M = 20.0


class NedToGeodetic:
    """Converts NED metres around ``origin`` to WGS-84, exact at anchors re-placed every 20 m."""

    def __init__(self, origin: GeoPoint) -> None:
        self.origin = origin
        self._anchor: tuple[float, float, float] | None = None

    def _exact(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        o = self.origin
        lat, lon, alt = pymap3d.ned2geodetic(n, e, d, o.latitude_deg, o.longitude_deg,
                                             o.altitude_amsl_m)
        return float(lat), float(lon), float(alt)

    def _reanchor(self, n: float, e: float, d: float) -> None:
        self._anchor = (n, e, d)
        self._at = self._exact(n, e, d)
        north, east = self._exact(n + 1.0, e, d), self._exact(n, e + 1.0, d)
        a = self._at
        self._dn = (north[0] - a[0], north[1] - a[1], north[2] - a[2])
        self._de = (east[0] - a[0], east[1] - a[1], east[2] - a[2])

    def __call__(self, ned: tuple[float, float, float]) -> GeoPoint:
        n, e, d = ned
        anchor = self._anchor
        if anchor is None or math.hypot(n - anchor[0], e - anchor[1]) > REANCHOR_M:
            self._reanchor(n, e, d)
            anchor = self._anchor
        dn, de, dd = n - anchor[0], e - anchor[1], d - anchor[2]
        a, jn, je = self._at, self._dn, self._de
        return GeoPoint(a[0] + jn[0] * dn + je[0] * de, a[1] + jn[1] * dn + je[1] * de,
                        a[2] + jn[2] * dn + je[2] * de - dd)
