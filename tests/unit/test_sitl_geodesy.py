"""The re-anchored NED -> WGS-84 conversion agrees with pymap3d everywhere it is used."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from firmware_sitl.geodesy import NedToGeodetic
from firmware_sitl.types import GeoPoint

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("origin", [GeoPoint(44.418163, 26.086555, 80.0),
                                    GeoPoint(-35.362881, 149.165222, 582.0),
                                    GeoPoint(69.0, -20.0, 0.0)])
def test_matches_pymap3d_along_a_random_flight(origin):
    conv = NedToGeodetic(origin)
    rng = np.random.default_rng(0)
    p = np.zeros(3)
    walk, ours = [], []
    for _ in range(3000):  # a 3 km random walk, up to 300 m high
        p = p + rng.normal(0, 1.0, 3)
        p[2] = min(0.0, max(-300.0, p[2]))
        walk.append(p)
        got = conv(tuple(p))
        ours.append((got.latitude_deg, got.longitude_deg, got.altitude_amsl_m))
    # pymap3d on the whole walk at once (its numpy path), every point checked as before
    n_, e_, d_ = np.array(walk).T
    lat, lon, alt = pymap3d.ned2geodetic(n_, e_, d_, origin.latitude_deg, origin.longitude_deg,
                                         origin.altitude_amsl_m)
    glat, glon, galt = np.array(ours).T
    n, e, d = pymap3d.geodetic2ned(glat, glon, galt, lat, lon, alt)
    assert len(n) == 3000
    assert np.abs(n).max() < 1e-3 and np.abs(e).max() < 1e-3 and np.abs(d).max() < 1e-3
