"""Replanning in flight: stop the formation smoothly, plan from where it is, restart it.

Mixed into ``companion.executor.MissionRun`` (uses its plan, spec, store, warp and monitors).
The stop is a pause of the common time warp; the plan runs in a worker thread while the
stream holds the vehicles; the new plan starts every vehicle at one new common time.
"""

from __future__ import annotations

import numpy as np

from companion.mission_types import MissionFailure
from companion.planner import MissionPlan, plan_figures, replan_from
from companion.planning.errors import PlanningError


class ReplanMixin:
    def _ramp_s(self, now: float, warp: object) -> float:
        w = warp.state(now)  # type: ignore[attr-defined]
        speed = max(float(np.linalg.norm(self.plan.vehicle(s).reference.sample(
            w.tau_s).velocity_m_s)) for s in self.aps)
        return max(0.5, 1.5 * speed / self.spec.a_max_m_s2)

    # -- replanning ----------------------------------------------------------------------------
    def _start_replan(self, now: float, warp: object, reason: str) -> None:
        rec = self.store.get(self.mission_id)
        if rec.replans >= self.cfg.max_replans:
            raise MissionFailure(f"{reason}, but {rec.replans} replans already made")
        self._replan_reason = reason
        warp.ramp_to(now, 0.0, self._ramp_s(now, warp))  # type: ignore[attr-defined]
        self._update(event=f"replanning: {reason}", phase="replanning", replans=rec.replans + 1)
        self._replan = self._pool.submit(lambda: None)  # placeholder until stopped

    def _poll_replan(self, now: float, warp: object) -> None:
        fut = self._replan
        assert fut is not None
        if getattr(fut, "_ecoswarm_planning", False) is False:
            if not warp.stopped(now):  # type: ignore[attr-defined]
                return
            tau = warp.state(now).tau_s  # type: ignore[attr-defined]
            here = self._current_positions()
            fut = self._pool.submit(self._plan_from, here, tau)
            fut._ecoswarm_planning = True  # type: ignore[attr-defined]
            self._replan = fut
            return
        if not fut.done():
            return
        self._replan = None
        try:
            plan = fut.result()
        except PlanningError as exc:
            raise MissionFailure(f"replanning ({self._replan_reason}) failed: "
                                 f"{exc.message}") from exc
        self.plan = plan
        self._replan_reason = ""
        self._deviating.clear()
        for mon in self.monitors.values():
            mon.reset_log()
        warp.restart(now)  # type: ignore[attr-defined]
        if self._paused_by_operator:
            warp.ramp_to(now, 0.0, 0.0)  # type: ignore[attr-defined]
        self._update(event=f"replanned: {plan.duration_s:.1f} s to go", phase="tracking",
                     vehicles=tuple(plan_figures(plan)))

    def _plan_from(self, here: dict[int, np.ndarray], tau_s: float) -> MissionPlan:
        return replan_from(self.spec, self.plan, here, tau_s, self.obstacles)

