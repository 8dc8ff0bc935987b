"""Replanning in flight: stop the formation smoothly, plan from where it is, restart it.

``Replanner`` is a small state machine owned by ``companion.executor.MissionRun``: idle →
stopping (the common time warp ramps to rest along the paths) → planning (a worker thread plans
from the vehicles' positions while the stream holds them) → idle with a new plan, which the
run starts for every vehicle at one new common time. It is given what it needs — the settings,
the mission's log, a planning function and a way to read positions — and nothing else.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from companion.mission_store import MissionLog
from companion.mission_types import ExecutorSettings, MissionFailure
from companion.planner import MissionPlan
from companion.planning.errors import PlanningError
from companion.timewarp import TimeWarp

PlanFrom = Callable[[dict[int, np.ndarray], float], MissionPlan]  # (positions, τ) -> plan


class Replanner:
    def __init__(self, cfg: ExecutorSettings, mission: MissionLog, plan_from: PlanFrom,
                 positions: Callable[[], dict[int, np.ndarray]]) -> None:
        self._cfg, self._mission = cfg, mission
        self._plan_from, self._positions = plan_from, positions
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan")
        self._future: Future[MissionPlan] | None = None
        self._stopping = False
        self.reason = ""  # of the replan under way
        self.pending = ""  # a replan asked for, started on the next tick
        self._deviating: dict[int, tuple[float, int]] = {}  # since (vehicle s), samples

    @property
    def busy(self) -> bool:
        """Stopping or planning: tracking figures and deviation checks pause meanwhile."""
        return self._stopping or self._future is not None

    def request(self, reason: str) -> None:
        self.pending = reason

    def check_deviation(self, sysid: int, err_m: float, measured_s: float,
                        tau_s: float) -> None:
        """Samples farther than ``replan_deviation_m`` from the reference, three or more in a
        row over ``replan_after_s`` of vehicle time (a transient the PD takes back, e.g.
        after the host held the stream, is not worth a stop): ask for a replan."""
        if err_m <= self._cfg.replan_deviation_m:
            self._deviating.pop(sysid, None)
            return
        since, count = self._deviating.get(sysid, (measured_s, 0))
        self._deviating[sysid] = (since, count + 1)
        if count + 1 >= 3 and measured_s - since >= self._cfg.replan_after_s and \
                not self.busy and not self.pending:
            self.pending = (f"sysid {sysid} deviates {err_m:.2f} m from its trajectory "
                            f"at τ={tau_s:.1f} s")

    def start(self, now: float, warp: TimeWarp, ramp_s: float) -> None:
        """Begin the pending replan: ramp the time warp to rest over ``ramp_s``."""
        reason, self.pending = self.pending, ""
        replans = self._mission.record.replans
        if replans >= self._cfg.max_replans:
            raise MissionFailure(f"{reason}, but {replans} replans already made")
        self.reason, self._stopping = reason, True
        warp.ramp_to(now, 0.0, ramp_s)
        self._mission.update(event=f"replanning: {reason}", phase="replanning",
                             replans=replans + 1)

    def poll(self, now: float, warp: TimeWarp) -> MissionPlan | None:
        """Advance the replan; the new plan once it is ready (the caller starts it)."""
        if self._stopping:
            if warp.stopped(now):
                self._stopping = False
                self._future = self._pool.submit(self._plan_from, self._positions(),
                                                 warp.state(now).tau_s)
            return None
        if self._future is None or not self._future.done():
            return None
        fut, self._future = self._future, None
        try:
            plan = fut.result()
        except PlanningError as exc:
            raise MissionFailure(f"replanning ({self.reason}) failed: {exc.message}") from exc
        self.reason = ""
        self._deviating.clear()
        return plan

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
