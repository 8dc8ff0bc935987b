"""From a speed profile b(s) on a path to a time-sampled trajectory, checked on a fine grid.

Station times t_i = Σ 2Δs/(v_i + v_{i+1}) (v = √b, no ε). Between stations s(t) is the quintic
Hermite polynomial matching s, ṡ = v and s̈ = a_i at both ends, the a_i chosen to minimise
∫ s⃛² dt (0 at rest points): a C2 spline whose jerk follows the NLP's finite-difference jerk
(averaging the adjacent intervals' a_t instead gave 600 m/s³ spikes next to long intervals).
Then, ENU,
    p = r(s),  v = T ṡ,  a = T s̈ + κ ṡ²,  j = T s⃛ + 3 κ ṡ s̈ + κ′ ṡ³
with T, κ, κ′ = dκ/ds the path frame (``path.BlendedPath.frame``). ``fit_limits`` checks |v|,
|a|, |j| and the vertical speeds on the grid and, if a bound is exceeded (the discretised NLP
constrains stations, not everything between them), stretches time uniformly by the smallest
factor k that restores it (v/k, a/k², j/k³), as ``timing.py`` does for polynomials.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.planning.errors import ConstraintViolation
from companion.planning.minenergy.path import BlendedPath
from companion.planning.minenergy.speed import SpeedLimits, Stations

SAMPLE_HZ = 50.0
CHECK_HZ = 200.0
TOLERANCE = 1e-3  # relative slack of the limit check


@dataclass(frozen=True, eq=False)
class SampledTrajectory:
    """Uniform-time samples (s from the start; ENU m, m/s, m/s², m/s³; arrays (n, 3)) and the
    arc length s_m (n,) along the path."""

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    jerk_m_s3: np.ndarray
    s_m: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def to_energy_samples(self, dim: int = 3):
        """``companion.planning.energy.TrajectorySamples`` of the first ``dim`` columns."""
        from companion.planning.energy import TrajectorySamples

        return TrajectorySamples(self.t_s, self.position_m[:, :dim], self.velocity_m_s[:, :dim],
                                 self.acceleration_m_s2[:, :dim], self.jerk_m_s3[:, :dim])


@dataclass(frozen=True, eq=False)
class TimeLaw:
    """Station times (s), arc lengths (m), speeds (m/s) and tangential accelerations (m/s²)."""

    t_s: np.ndarray
    s_m: np.ndarray
    v_m_s: np.ndarray
    a_m_s2: np.ndarray

    def stretched(self, k: float) -> TimeLaw:
        return TimeLaw(self.t_s * k, self.s_m, self.v_m_s / k, self.a_m_s2 / (k * k))

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """s, ṡ, s̈, s⃛ at times t (s) from the quintic Hermite pieces."""
        t = np.clip(t, 0.0, self.t_s[-1])
        i = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, len(self.t_s) - 2)
        h = self.t_s[i + 1] - self.t_s[i]
        x = (t - self.t_s[i]) / h
        s0, s1 = self.s_m[i], self.s_m[i + 1]
        v0, v1 = self.v_m_s[i] * h, self.v_m_s[i + 1] * h
        a0, a1 = self.a_m_s2[i] * h * h, self.a_m_s2[i + 1] * h * h
        # quintic Hermite in x ∈ [0, 1]: c0..c5
        d = s1 - s0
        c3 = 10 * d - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
        c4 = -15 * d + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
        c5 = 6 * d - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
        c2 = 0.5 * a0
        s = s0 + x * (v0 + x * (c2 + x * (c3 + x * (c4 + x * c5))))
        ds = v0 + x * (2 * c2 + x * (3 * c3 + x * (4 * c4 + x * 5 * c5)))
        dds = 2 * c2 + x * (6 * c3 + x * (12 * c4 + x * 20 * c5))
        ddds = 6 * c3 + x * (24 * c4 + x * 60 * c5)
        return s, ds / h, dds / h ** 2, ddds / h ** 3


def _jerk_coefficients(h: np.ndarray, d: np.ndarray, v0: np.ndarray, v1: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Per interval, s⃛ (in x ∈ [0, 1], times h³) = (6c₃, 24c₄, 60c₅) as M @ (a₀h², a₁h², 1):
    returns M's a-columns (n, 3, 2) and constant column (n, 3)."""
    a_part = np.array([[-1.5 * 6, 0.5 * 6], [1.5 * 24, -24.0], [-0.5 * 60, 0.5 * 60]])
    const = np.stack((6 * (10 * d - 6 * v0 - 4 * v1), 24 * (-15 * d + 8 * v0 + 7 * v1),
                      60 * (6 * d - 3 * v0 - 3 * v1)), axis=1)
    return np.broadcast_to(a_part, (len(h), 3, 2)), const


def time_law(st: Stations, b: np.ndarray) -> TimeLaw:
    """Station times from b; accelerations at the free stations minimise ∫ s⃛² dt over the
    C2 quintic spline through (t_i, s_i, v_i) (a tridiagonal solve), 0 at the rest points."""
    from scipy.linalg import solve_banded

    v = np.sqrt(np.maximum(b, 0.0))
    ds = st.ds_m
    h = 2.0 * ds / np.maximum(v[1:] + v[:-1], 1e-9)
    a_cols, const = _jerk_coefficients(h, ds, v[:-1] * h, v[1:] * h)
    gram = np.array([[1.0, 1 / 2, 1 / 3], [1 / 2, 1 / 3, 1 / 4], [1 / 3, 1 / 4, 1 / 5]])
    # ∫ jerk² dt = (1/h⁵) (A y + c)ᵀ G (A y + c), y = (a₀, a₁) h²  ⇒ in a: scale by h² each
    scale = h ** 4 / h ** 5
    q = np.einsum("nki,kl,nlj->nij", a_cols, gram, a_cols) * scale[:, None, None]
    r = np.einsum("nki,kl,nl->ni", a_cols, gram, const) * (h ** 2 / h ** 5)[:, None]
    n = len(b)
    diag, off, rhs = np.zeros(n), np.zeros(n - 1), np.zeros(n)
    diag[:-1] += q[:, 0, 0]
    diag[1:] += q[:, 1, 1]
    off += q[:, 0, 1]
    rhs[:-1] -= r[:, 0]
    rhs[1:] -= r[:, 1]
    fixed = st.rest
    diag[fixed], rhs[fixed] = 1.0, 0.0
    upper, lower = off.copy(), off.copy()
    upper[fixed[:-1]] = 0.0  # row i fixed: no coupling to i + 1
    lower[fixed[1:]] = 0.0  # row i + 1 fixed: no coupling to i
    ab = np.zeros((3, n))
    ab[0, 1:], ab[1], ab[2, :-1] = upper, diag, lower
    a = solve_banded((1, 1), ab, rhs)
    return TimeLaw(np.concatenate(([0.0], np.cumsum(h))), st.s_m, v, a)


def sample(path: BlendedPath, law: TimeLaw, rate_hz: float) -> SampledTrajectory:
    """The trajectory at ``rate_hz`` (and at its end)."""
    n = max(2, int(np.ceil(law.t_s[-1] * rate_hz)) + 1)
    t = np.minimum(np.arange(n) / rate_hz, law.t_s[-1])
    t[-1] = law.t_s[-1]
    s, sd, sdd, sddd = law.evaluate(t)
    s = np.clip(np.maximum.accumulate(s), 0.0, path.length_m)
    sd = np.maximum(sd, 0.0)
    pos, tan, kap, dkap = path.frame(s)
    vel = tan * sd[:, None]
    acc = tan * sdd[:, None] + kap * (sd * sd)[:, None]
    jerk = tan * sddd[:, None] + kap * (3.0 * sd * sdd)[:, None] + dkap * (sd ** 3)[:, None]
    return SampledTrajectory(t, pos, vel, acc, jerk, s)


def limit_ratio(tr: SampledTrajectory, lim: SpeedLimits) -> float:
    """Smallest uniform time stretch k ≥ 1 that brings every sample within the limits."""
    speed = np.linalg.norm(tr.velocity_m_s, axis=1)
    vz = tr.velocity_m_s[:, 2]
    ratios = (np.max(speed) / lim.v_max_m_s,
              np.max(vz) / lim.climb_max_m_s, np.max(-vz) / lim.descent_max_m_s,
              np.sqrt(np.max(np.linalg.norm(tr.acceleration_m_s2, axis=1)) / lim.a_max_m_s2),
              np.cbrt(np.max(np.linalg.norm(tr.jerk_m_s3, axis=1)) / lim.j_max_m_s3))
    return max(1.0, *ratios)


def fit_limits(path: BlendedPath, law: TimeLaw, lim: SpeedLimits) -> tuple[TimeLaw, float]:
    """Check on a ``CHECK_HZ`` grid, stretch time until every limit holds; returns the law and
    the total stretch factor. Raises ConstraintViolation if five stretches do not suffice."""
    total = 1.0
    for _ in range(5):
        k = limit_ratio(sample(path, law, CHECK_HZ), lim)
        if k <= 1.0 + TOLERANCE:
            return law, total
        law = law.stretched(k * (1.0 + TOLERANCE))
        total *= k * (1.0 + TOLERANCE)
    raise ConstraintViolation(f"limits still exceeded after stretching time {total:.3f}×",
                              field="limits")
