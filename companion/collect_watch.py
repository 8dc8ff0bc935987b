"""A collect mission in flight: who must go home early, which sensor was left incomplete.

Owned by ``companion.executor.MissionRun`` for a mission of kind "collect". One companion
service drives every member of the formation (docs/companion.md, "Collect missions"), so the
members share the farm's progress here: every vehicle's latest sensor reports
(``Autopilot.sensors``, NAMED_VALUE_FLOAT from the SITL, ``ecoswarm_common.sensor_report``)
folded into one remaining volume per sensor, those of a vehicle that has left the flight
included.

- ``returning``: a member leaves the flight when its link is lost (its own GCS failsafe takes
  it home), when it left GUIDED (a battery or fence failsafe of the autopilot), or when its
  battery is at the operator's reserve (the run sends it RTL). Its sensors are not lost: the
  run replans the others over everything still incomplete (``companion.mission.collect.
  replan_collection``) — the handoff.
- ``incomplete``: a sensor the plan passes whose data are not all in ``LEAVE_GRACE_S`` after
  the vehicle left its pass point and the stretch around it the plan counts on
  (``Visit.done_s``: a slow pass is credited for its whole slowed stretch; the reports arrive
  within the SITL's 0.5 s change period) asks for a replan, once per sensor and plan.

One companion per vehicle (the mission's ``member_sensors``, ``gcs/members.py``): the watch
flies only its assignment — every other sensor counts as done for its replans — and the
farm's progress is the fold of its own vehicle's reports and the GCS's (``share``: the
GCS pushes ``/farm/progress``'s remaining volumes), so a sensor another member completed is
skipped. ``assign`` replaces the assignment (the GCS's handoff); the run then replans.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from companion.autopilot import Autopilot
from companion.mission.collect import complete, replan_collection
from companion.planner import MissionPlan, MissionSpec
from ecoswarm_common.sensor_report import farm_progress

LEAVE_GRACE_S = 3.0  # trajectory s after leaving a pass point before its sensor is judged
RESERVE_MARGIN_PCT = 0.0  # go home when the battery shows reserve + this (percent points)


class CollectWatch:
    def __init__(self, spec: MissionSpec, all_autopilots: Mapping[int, Autopilot]) -> None:
        self.spec = spec
        self.aps = dict(all_autopilots)  # every member, flying or not
        self.reserve_pct = 100.0 * spec.reserve_fraction
        self._judged: set[tuple[int, int]] = set()  # (plan id, sensor index)
        # a member's sensors (farm indices); None: every sensor (one companion, all vehicles)
        self.assigned: frozenset[int] | None = (
            frozenset(spec.member_sensors) if spec.member_layer is not None else None)
        self.shared_kb: dict[int, float] = {}  # the GCS's view (share), by farm index
        # spawned (not forked: this process has threads), its imports paid now, in take-off
        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
        self._pool.submit(_warm)

    def remaining_kb(self) -> dict[int, float]:
        """kB each sensor still holds (by farm index): the largest total any member reported;
        a sensor nobody reported yet holds all its data."""
        rows = farm_progress({s: ap.sensors for s, ap in self.aps.items()})["sensors"]
        seen = {r["index"]: r for r in rows}
        out = {}
        for i, s in enumerate(self.spec.sensors):
            r = seen.get(i)
            got = r["collected_kb"] if r and r["collected_kb"] is not None else 0.0
            out[i] = max(s.data_kb - got, 0.0)
            if i in self.shared_kb:
                out[i] = min(out[i], self.shared_kb[i])
            if self.assigned is not None and i not in self.assigned:
                out[i] = 0.0  # another member's: not ours to collect
        return out

    def share(self, remaining_kb: Mapping[int, float]) -> None:
        """The farm's progress as the GCS folds every member's reports (kB left by index)."""
        self.shared_kb = {int(i): max(float(kb), 0.0) for i, kb in remaining_kb.items()}

    def assign(self, sensors: tuple[int, ...]) -> None:
        """A new assignment from the GCS (farm indices); the caller asks for the replan."""
        self.assigned = frozenset(sensors)

    def all_collected(self) -> bool:
        return all(complete(self.spec.sensors[i].data_kb, kb)
                   for i, kb in self.remaining_kb().items())

    def returning(self, flying: Mapping[int, Autopilot]) -> list[tuple[int, str, bool]]:
        """(sysid, why, send it RTL) of each flying member that must leave the flight."""
        out = []
        for s, ap in flying.items():
            if not ap.connected:
                out.append((s, "link lost: its failsafe takes it home", False))
            elif ap.mode != "GUIDED":
                out.append((s, f"left GUIDED for {ap.mode} "
                            f"({ap.recent_text(5.0) or 'its failsafe'})", False))
            else:
                pct = ap.summary().get("battery_pct")
                if pct is not None and 0 <= pct <= self.reserve_pct + RESERVE_MARGIN_PCT:
                    out.append((s, f"battery at {pct}% ≤ the reserve {self.reserve_pct:g}%: "
                                "RTL", True))
        return out

    def incomplete(self, plan: MissionPlan, tau_s: float) -> str | None:
        """Why to replan: the first sensor whose counted stretch (``Visit.done_s``: past its
        pass point, out of the ball a slow pass is credited for) ended ``LEAVE_GRACE_S`` ago
        and that is not complete."""
        left = None
        for sysid, visits in plan.info.get("visits", {}).items():
            for v in visits:
                key = (id(plan), v.sensor_index)
                if key in self._judged or tau_s < v.done_s + LEAVE_GRACE_S:
                    continue
                self._judged.add(key)
                left = self.remaining_kb() if left is None else left
                kb = left[v.sensor_index]
                if not complete(self.spec.sensors[v.sensor_index].data_kb, kb):
                    return (f"sensor {v.sensor!r}: {kb:.1f} kB left after sysid {sysid}'s "
                            "pass")
        return None

    def energy_left_wh(self, plan: MissionPlan, flying: Mapping[int, Autopilot]) -> dict:
        """Each flying member's battery energy now (Wh): its battery × the remaining %."""
        problem = plan.info["problem"]
        out = {}
        for v in problem.vehicles:
            ap = flying.get(v.sysid)
            pct = ap.summary().get("battery_pct") if ap is not None else None
            if pct is not None and 0 <= pct <= 100:
                out[v.sysid] = v.battery_wh * pct / 100.0
        return out

    def replan(self, plan: MissionPlan, here: Mapping[int, np.ndarray],
               flying: Mapping[int, Autopilot]) -> MissionPlan:
        """The flying members' new plan over what is left (blocking: the replan thread). The
        planner runs in a process of its own: OR-Tools and cvxpy hold the GIL for seconds,
        which starved the setpoint loop past the autopilots' GUIDED timeout (seen: both
        remaining vehicles in LOITER during a handoff replan)."""
        return self._pool.submit(replan_collection, plan, dict(here), self.remaining_kb(),
                                 self.energy_left_wh(plan, flying)).result()

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def _warm() -> None:
    import companion.mission.collect  # noqa: F401  the solvers' imports, before they are needed
