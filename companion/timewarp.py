"""Trajectory time as a function of clock time, with smooth pauses (the formation's one clock).

τ(t) advances at rate r(t) ∈ [0, 1]; a pause ramps r linearly 1 → 0 over ``ramp_s`` and a
resume 0 → 1, so the reference slows down *along its path* and never jumps. With path velocity
v(τ) and acceleration a(τ), the streamed setpoint is v·r and a·r² + v·ṙ (chain rule). Every
vehicle of a formation reads the same warp: their relative timing, hence separation, is kept.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class WarpState:
    tau_s: float
    rate: float  # dτ/dt
    rate_dot_1_s: float  # d²τ/dt²


class TimeWarp:
    def __init__(self, t0_s: float) -> None:
        self._t_a, self._tau_a = t0_s, 0.0
        self._r0 = self._r1 = 1.0
        self._ramp_s = 0.0

    def _at(self, t_s: float) -> WarpState:
        dt = t_s - self._t_a
        if dt <= 0:
            return WarpState(self._tau_a, self._r0 if dt < 0 else self._r0, 0.0)
        r0, r1, T = self._r0, self._r1, self._ramp_s
        if T > 0 and dt < T:
            k = (r1 - r0) / T
            return WarpState(self._tau_a + r0 * dt + 0.5 * k * dt * dt, r0 + k * dt, k)
        ramp_tau = 0.5 * (r0 + r1) * T if T > 0 else 0.0
        return WarpState(self._tau_a + ramp_tau + r1 * (dt - max(T, 0.0)), r1, 0.0)

    def state(self, t_s: float) -> WarpState:
        return self._at(t_s)

    def ramp_to(self, t_s: float, rate: float, ramp_s: float) -> None:
        """From ``t_s`` on, move the rate to ``rate`` linearly over ``ramp_s``."""
        now = self._at(t_s)
        self._t_a, self._tau_a = t_s, now.tau_s
        self._r0, self._r1, self._ramp_s = now.rate, rate, max(0.0, ramp_s)

    def stopped(self, t_s: float) -> bool:
        s = self._at(t_s)
        return s.rate == 0.0 and s.rate_dot_1_s == 0.0

    def restart(self, t_s: float) -> None:
        """A new trajectory: τ = 0 at ``t_s``, full rate."""
        self._t_a, self._tau_a = t_s, 0.0
        self._r0 = self._r1 = 1.0
        self._ramp_s = 0.0
