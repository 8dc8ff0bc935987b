"""A vehicle's reference trajectory in the mission frame, sampled at any time.

Built from a planner's output (companion.planning.result.VehicleTrajectory):
- held-acceleration plans (OPTACC, IRRTOPT*: u_k held over [t_k, t_k+1)) are evaluated exactly,
  r(t_k + τ) = r_k + v_k τ + u_k τ²/2, with the acceleration feed-forward blended over
  ``BLEND_S`` (a vehicle cannot jump its attitude; energy.TrajectorySamples.from_held does the
  same for the estimate);
- polynomial plans are evaluated from their ``PiecewisePolynomial`` exactly;
- sampled plans (minenergy, 50 Hz) by cubic Hermite interpolation of their samples.
2-D plans fly at the constant altitude ``z_m``. Before 0 and after the end the vehicle is at
rest at the first / last point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BLEND_S = 0.1


@dataclass(frozen=True, slots=True)
class RefSample:
    position_m: tuple[float, float, float]  # mission frame, x east, y north, z up
    velocity_m_s: tuple[float, float, float]
    acceleration_m_s2: tuple[float, float, float]


def _pad3(v: np.ndarray, z: float) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]) if v.shape[0] > 2 else z)


class Reference:
    """Common interface: ``duration_s``, ``sample(t_s)``, ``waypoint_times_s``."""

    duration_s: float
    waypoint_times_s: tuple[float, ...]  # when each waypoint after the start is reached

    def sample(self, t_s: float) -> RefSample:
        raise NotImplementedError

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) positions (for separation and clearance checks)."""
        return np.array([self.sample(float(t)).position_m for t in t_s])


class PolynomialReference(Reference):
    def __init__(self, poly: object, z_m: float = 0.0) -> None:
        self.poly = poly
        self.z_m = z_m
        self.duration_s = float(poly.duration_s)  # type: ignore[attr-defined]
        knots = np.asarray(poly.knot_times_s, dtype=float)  # type: ignore[attr-defined]
        self.waypoint_times_s = tuple(float(t) for t in knots[1:])

    def sample(self, t_s: float) -> RefSample:
        t = min(max(t_s, 0.0), self.duration_s)
        pos, vel, acc, _ = self.poly.sample_all(np.array([t]))  # type: ignore[attr-defined]
        if not 0.0 < t_s < self.duration_s:
            vel, acc = vel * 0.0, acc * 0.0
        return RefSample(_pad3(pos[0], self.z_m), _pad3(vel[0], 0.0), _pad3(acc[0], 0.0))


class HeldReference(Reference):
    def __init__(self, t_s: np.ndarray, r: np.ndarray, v: np.ndarray, u: np.ndarray,
                 z_m: float = 0.0) -> None:
        self.t = np.asarray(t_s, float) - float(t_s[0])
        self.r, self.v, self.u = (np.asarray(x, float) for x in (r, v, u))
        self.z_m = z_m
        self.duration_s = float(self.t[-1])
        self.waypoint_times_s = (self.duration_s,)
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 1.0
        self._dt = dt

    def _acc(self, t: float) -> np.ndarray:
        """Acceleration averaged over [t - BLEND_S/2, t + BLEND_S/2] (exact for held steps)."""
        lo, hi = t - BLEND_S / 2, t + BLEND_S / 2
        total = np.zeros(self.u.shape[1])
        edges = np.append(self.t, np.inf)
        for k in range(max(0, int(lo // self._dt) - 1), min(len(self.u), int(hi // self._dt) + 2)):
            a, b = max(lo, edges[k]), min(hi, edges[k + 1])
            if b > a and k < len(self.u) - 1:
                total += self.u[k] * (b - a)
        return total / BLEND_S

    def sample(self, t_s: float) -> RefSample:
        if t_s >= self.duration_s:
            zero = np.zeros(self.r.shape[1])
            return RefSample(_pad3(self.r[-1], self.z_m), _pad3(zero, 0.0), _pad3(zero, 0.0))
        t = max(t_s, 0.0)
        k = min(int(t // self._dt), len(self.t) - 2)
        tau = t - self.t[k]
        u = self.u[k]
        pos = self.r[k] + self.v[k] * tau + 0.5 * u * tau * tau
        vel = self.v[k] + u * tau if t_s > 0 else self.v[k] * 0.0
        return RefSample(_pad3(pos, self.z_m), _pad3(vel, 0.0), _pad3(self._acc(t), 0.0))


class SampledReference(Reference):
    """A trajectory given as uniform-time samples (the minenergy planner's 50 Hz output):
    position by cubic Hermite interpolation between samples (from position and velocity),
    velocity and acceleration linearly; at rest at the ends as the other references."""

    def __init__(self, t_s: np.ndarray, r: np.ndarray, v: np.ndarray, a: np.ndarray,
                 waypoint_times_s: tuple[float, ...], z_m: float = 0.0) -> None:
        self.t = np.asarray(t_s, float) - float(t_s[0])
        self.r, self.v, self.a = (np.asarray(x, float) for x in (r, v, a))
        self.z_m = z_m
        self.duration_s = float(self.t[-1])
        self.waypoint_times_s = tuple(waypoint_times_s) or (self.duration_s,)

    def sample(self, t_s: float) -> RefSample:
        t = min(max(t_s, 0.0), self.duration_s)
        k = int(min(max(np.searchsorted(self.t, t, side="right") - 1, 0), len(self.t) - 2))
        h = float(self.t[k + 1] - self.t[k])
        u = (t - float(self.t[k])) / h
        h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
        h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
        pos = (h00 * self.r[k] + h10 * h * self.v[k] + h01 * self.r[k + 1]
               + h11 * h * self.v[k + 1])
        if not 0.0 < t_s < self.duration_s:
            zero = np.zeros(self.r.shape[1])
            return RefSample(_pad3(pos, self.z_m), _pad3(zero, 0.0), _pad3(zero, 0.0))
        vel = self.v[k] + u * (self.v[k + 1] - self.v[k])
        acc = self.a[k] + u * (self.a[k + 1] - self.a[k])
        return RefSample(_pad3(pos, self.z_m), _pad3(vel, 0.0), _pad3(acc, 0.0))

    def positions(self, t_s: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t_s, float), 0.0, self.duration_s)
        return np.column_stack([np.interp(t, self.t, self.r[:, i]) for i in range(3)])
