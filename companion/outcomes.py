"""How a mission ends: link faults, a vehicle taken over, GCS loss, the finish, the figures.

Mixed into ``companion.executor.MissionRun`` (uses its autopilots, monitors, plan, store).
"""

from __future__ import annotations

import contextlib

import numpy as np

from companion.autopilot import Autopilot, AutopilotError
from companion.monitor import formation_stats


class OutcomeMixin:
    # -- faults --------------------------------------------------------------------------------
    def _link_lost(self, sysid: int) -> str:
        others = [s for s, ap in self.aps.items() if s != sysid and ap.connected]
        for s in others:
            with contextlib.suppress(AutopilotError):
                self.aps[s].set_mode("LOITER")
        self._measure_end()
        reason = (f"autopilot link to sysid {sysid} lost: its setpoint stream stopped (the "
                  "vehicle's GUIDED timeout puts it in LOITER)"
                  + (f"; sysid {others} commanded to LOITER" if others else ""))
        self._update(event=reason, state="failed", reason=reason)
        return "failed"

    def _left_guided(self, sysid: int, ap: Autopilot) -> str:
        """Someone else (a pilot, the GCS, a failsafe) took the vehicle: do not fight it."""
        said = ap.recent_text(5.0)
        for s, other in self.aps.items():
            if s != sysid and other.connected:
                with contextlib.suppress(AutopilotError):
                    other.set_mode("LOITER")
        self._measure_end()
        reason = (f"sysid {sysid} left GUIDED for {ap.mode}"
                  + (f" (vehicle said: {said!r})" if said else "")
                  + "; streaming stopped" + ("; the others in LOITER" if len(self.aps) > 1
                                             else ""))
        self._update(event=reason, state="failed", reason=reason)
        return "failed"

    def _gcs_lost(self, now: float) -> str | None:
        if self.cfg.gcs_loss_action == "continue":
            rec = self.store.get(self.mission_id)
            if not any("GCS link lost" in e for e in rec.events[-5:]):
                self._update(event="GCS link lost: continuing (gcs_loss_action=continue)")
            return None
        self._safe_mode("RTL")
        self._measure_end()
        reason = "GCS link lost: returning home (gcs_loss_action=rtl, as the thesis does)"
        self._update(event=reason, state="aborted", reason=reason)
        return "aborted"

    # -- bookkeeping ---------------------------------------------------------------------------
    def _stats(self) -> dict:
        return formation_stats(self.monitors.values(), self.min_sep, self.min_clear)

    def _persist_progress(self, now: float, tau_s: float) -> None:
        persist = now - self._last_persist >= 1.0
        if persist:
            self._last_persist = now
        progress = min(1.0, max(0.0, tau_s / self.plan.duration_s)) if \
            self.plan.duration_s > 0 else 1.0
        self.store.update(self.mission_id, persist=persist, progress=progress, **self._stats())

    def _measure_end(self) -> None:
        """Energy (from the autopilot's battery, since arming or since the companion took a
        flying vehicle over), duration and tracking figures, per vehicle."""
        measured = {}
        for s, ap in self.aps.items():
            vt = ap.vehicle_time_s() or self.clock.now_s()
            e0, i0, t0 = self.energy_start.get(s, (None, 0.0, vt))
            e1 = ap.energy_wh
            st = self.monitors[s].stats
            e_path = self.energy_path.get(s)
            measured[str(s)] = {
                "energy_wh": (e1 - e0) if e0 is not None and e1 is not None else None,
                "energy_path_wh": (e_path - e0) if e0 is not None and e_path is not None
                else None,
                "energy_integrated_wh": ap.energy_integrated_wh - i0,
                "duration_s": vt - t0,  # vehicle time
                "tracking_rms_m": st.rms_m, "tracking_max_m": st.max_m or None,
                "tracking_rms_unstalled_m": self.monitors[s].unstalled.rms_m,
                "streamer_stalls": self.monitors[s].stalls, "samples": st.count}
        loop = getattr(self, "loop", None)
        if loop is not None and loop.late_s:
            late = np.array(loop.late_s) * 1e3
            measured["stream"] = {
                "rate_hz": 1.0 / loop.period_s, "ticks": len(late), "skipped": loop.skipped,
                "late_p50_ms": float(np.percentile(late, 50)),
                "late_p99_ms": float(np.percentile(late, 99)),
                "note": "wake-up lateness of the setpoint loop, vehicle-time ms"}
        self._update(measured=measured, **self._stats())

    def _finish(self) -> None:
        """The finish action, then (land, RTL) wait until every vehicle is on the ground and
        disarmed: a mission is done when it has landed, and its measured energy covers the
        whole flight, arming to touchdown."""
        self._update(phase="finishing", progress=1.0)
        finish = self.spec.finish
        if finish == "hold":
            for s, ap in self.aps.items():
                end = self.plan.vehicle(s).reference.sample(self.plan.duration_s + 1)
                ap.hold_position(int(self.clock.now_s() * 1000),
                                 self.frames[s].to_ned(end.position_m), self.yaw_ned[s])
            self._measure_end()
            self._update(event="done: hold", state="done", phase=None)
            return
        # minenergy flies the way home itself and ends low over the landing point: LAND there
        mode = self.plan.info.get("finish_action") or ("LAND" if finish == "land" else "RTL")
        self._safe_mode(mode)
        self._update(event=f"finish: {mode}, waiting for touchdown",
                     phase="landing" if mode == "LAND" else "returning")
        deadline = self.clock.now_s() + self.cfg.landing_timeout_s
        while True:
            flying = [s for s, ap in self.aps.items() if ap.armed or ap.landed is not True]
            if not flying:
                break
            lost = [s for s in flying if not self.aps[s].connected]
            if lost:
                self._measure_end()
                reason = f"{mode}: autopilot link to sysid {lost} lost before touchdown"
                self._update(event=reason, state="failed", reason=reason, phase=None)
                return
            if self.clock.now_s() > deadline:
                self._measure_end()
                reason = (f"{mode}: sysid {flying} not landed and disarmed "
                          f"{self.cfg.landing_timeout_s:.0f} s after the trajectory's end")
                self._update(event=reason, state="failed", reason=reason, phase=None)
                return
            self.clock.sleep(0.2)
        self._measure_end()
        self._update(event=f"done: {finish}, landed and disarmed", state="done", phase=None)
