"""What the vehicle was told, what it did, and whether every change was one it was told.

``CommandTap`` is a ``FaultProxy(tap=...)`` callback that keeps the mode and arm commands the
vehicle actually received; ``VehicleWatch`` listens (sends nothing) on its own direct TCP
connection to the SITL and records HEARTBEAT changes, STATUSTEXT and positions; ``audit``
explains each change as commanded (a matching command between SLACK_S before the last old
HEARTBEAT and the new one) or as a failsafe / auto-disarm the vehicle announced, counts the
rest as uncommanded and checks positions against the planned corridor. Times are wall
seconds (``time.monotonic``); the corridor is checked while armed, in metres north/east of
its origin (the vehicle's HOME_POSITION unless given).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.autopilot import MODE_NAMES
from companion.link import FrameSplitter
from ecoswarm.faultproxy import TO_TARGET, msg_id_of

EARTH_R_M = 6_378_137.0
MODE_MSG_IDS = {M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT,
                M.MAVLINK_MSG_ID_SET_MODE}
SLACK_S = 1.0  # a command may reach the vehicle this long before the last old heartbeat


# -- what the vehicle was told (the proxy's tap) -------------------------------------------------
@dataclass(frozen=True, slots=True)
class Told:
    """A command the vehicle received: ``kind`` is "mode" (value = mode name) or "arm"."""

    t_s: float
    kind: str
    value: str | bool


class CommandTap:
    """``FaultProxy(tap=...)`` callback: keeps the mode and arm commands sent to the vehicle."""

    def __init__(self) -> None:
        self.told: list[Told] = []

    def __call__(self, direction: str, raw: bytes) -> None:
        if direction != TO_TARGET or msg_id_of(raw) not in MODE_MSG_IDS:
            return
        frames = FrameSplitter().feed(raw)
        msg = frames[0].msg if frames else None
        if msg is None:
            return
        now = time.monotonic()
        kind = msg.get_type()
        if kind == "SET_MODE":
            self.told.append(Told(now, "mode", MODE_NAMES.get(msg.custom_mode, "?")))
            return
        cmd = msg.command
        if cmd == M.MAV_CMD_DO_SET_MODE:
            self.told.append(Told(now, "mode", MODE_NAMES.get(int(msg.param2), "?")))
        elif cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.told.append(Told(now, "arm", msg.param1 >= 0.5))
        elif cmd == M.MAV_CMD_NAV_LAND:
            self.told.append(Told(now, "mode", "LAND"))
        elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.told.append(Told(now, "mode", "RTL"))
        elif cmd == M.MAV_CMD_DO_REPOSITION and int(msg.param2) & 1:
            self.told.append(Told(now, "mode", "GUIDED"))


# -- what the vehicle did (its own direct connection) -------------------------------------------
@dataclass(frozen=True, slots=True)
class Change:
    """A HEARTBEAT that differs from the one before: received at ``t_s``, previous at
    ``t_prev_s``."""

    t_prev_s: float
    t_s: float
    mode_from: str
    mode_to: str
    armed_from: bool
    armed_to: bool


class VehicleWatch:
    """Listens (sends nothing) on a direct TCP connection to the SITL; a reader thread."""

    def __init__(self, url: str) -> None:
        from firmware_sitl.testing import connect

        self.conn = connect(url, source_system=254)
        self.changes: list[Change] = []
        self.texts: list[tuple[float, int, str]] = []
        # t, lat deg, lon deg, altitude above home m, armed (by the latest HEARTBEAT)
        self.positions: list[tuple[float, float, float, float, bool]] = []
        self.home: tuple[float, float] | None = None  # lat, lon degrees (first fix)
        self.vehicle_home: tuple[float, float] | None = None  # its HOME_POSITION (newest)
        self.prearm_ok = False
        self.mode = "?"
        self.armed = False
        self._last: tuple[float, str, bool] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="vehicle watch", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
            except OSError:
                return
            if msg is None:
                continue
            now = time.monotonic()
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and \
                    msg.autopilot != M.MAV_AUTOPILOT_INVALID:
                mode = MODE_NAMES.get(msg.custom_mode, str(msg.custom_mode))
                armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                if self._last is not None and (mode, armed) != self._last[1:]:
                    self.changes.append(Change(self._last[0], now, self._last[1], mode,
                                               self._last[2], armed))
                self._last = (now, mode, armed)
                self.mode, self.armed = mode, armed
            elif kind == "STATUSTEXT":
                self.texts.append((now, msg.severity, msg.text))
            elif kind == "GLOBAL_POSITION_INT":
                lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
                if self.home is None and lat:
                    self.home = (lat, lon)
                self.positions.append((now, lat, lon, msg.relative_alt * 1e-3, self.armed))
            elif kind == "HOME_POSITION":
                self.vehicle_home = (msg.latitude * 1e-7, msg.longitude * 1e-7)
            elif kind == "SYS_STATUS":
                self.prearm_ok = bool(msg.onboard_control_sensors_health & 0x10000000)

    def wait(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"vehicle watch: {what} not seen in {timeout_s:.0f} s "
                                   f"(mode {self.mode}, armed {self.armed})")
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()


# -- the audit -------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Corridor:
    """Planned path as NE points (m from ``origin``) with a horizontal margin and a ceiling
    (m above home). ``origin`` (lat, lon degrees) None: the vehicle's own HOME_POSITION."""

    path_ne_m: tuple[tuple[float, float], ...]
    margin_m: float
    ceiling_m: float
    origin: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class Audit:
    """Counts over one run: HEARTBEAT changes, how each was explained, what was not."""

    changes: int
    commanded: int
    failsafes: int
    uncommanded: tuple[str, ...]
    uncommanded_arms: int
    samples: int
    max_outside_m: float  # how far the vehicle got outside corridor + margin (0 = never)
    failsafe_texts: tuple[str, ...] = field(default=())


def _near(times: list[float], lo: float, hi: float) -> bool:
    return any(lo <= t <= hi for t in times)


def audit(watch: VehicleWatch, tap: CommandTap, corridor: Corridor | None) -> Audit:
    """Every change commanded (a matching command in its window) or a failsafe that said so:
    a "Failsafe"/critical STATUSTEXT naming the new mode (or "disarm" for a disarm)."""
    fs = [(t, s) for t, sev, s in watch.texts if "failsafe" in s.lower() or
          (sev <= M.MAV_SEVERITY_CRITICAL)]
    auto_disarm = [t for t, _, s in watch.texts if "disarm" in s.lower()]
    commanded = failsafes = bad_arms = 0
    bad: list[str] = []
    for c in watch.changes:
        lo, hi = c.t_prev_s - SLACK_S, c.t_s + 0.2
        said = [s for t, s in fs if lo <= t <= c.t_s + SLACK_S]
        if c.mode_to != c.mode_from:
            told = [t.t_s for t in tap.told if t.kind == "mode" and t.value == c.mode_to]
            if _near(told, lo, hi):
                commanded += 1
            elif any(c.mode_to in s for s in said):
                failsafes += 1
            else:
                bad.append(f"mode {c.mode_from}->{c.mode_to} at +{c.t_s:.1f} s")
        if c.armed_to != c.armed_from:
            told = [t.t_s for t in tap.told if t.kind == "arm" and t.value == c.armed_to]
            if _near(told, lo, hi):
                commanded += 1
            elif not c.armed_to and (any("disarm" in s.lower() for s in said)
                                     or _near(auto_disarm, lo, c.t_s + SLACK_S)):
                failsafes += 1
            else:
                bad.append(f"{'arm' if c.armed_to else 'disarm'} at +{c.t_s:.1f} s")
                bad_arms += c.armed_to
    outside = 0.0
    origin = None if corridor is None else (corridor.origin or watch.vehicle_home or watch.home)
    if corridor is not None and origin is not None:
        lat0, lon0 = origin
        for _, lat, lon, alt, armed in watch.positions:
            if not armed:  # on the ground, disarmed: nothing to keep in a corridor
                continue
            n = math.radians(lat - lat0) * EARTH_R_M
            e = math.radians(lon - lon0) * EARTH_R_M * math.cos(math.radians(lat0))
            d = _distance_to_path((n, e), corridor.path_ne_m)
            outside = max(outside, d - corridor.margin_m, alt - corridor.ceiling_m)
    return Audit(len(watch.changes), commanded, failsafes, tuple(bad), bad_arms,
                 len(watch.positions), max(outside, 0.0), tuple(s for _, s in fs))


def _distance_to_path(p: tuple[float, float], path: tuple[tuple[float, float], ...]) -> float:
    if len(path) == 1:
        return math.dist(p, path[0])
    best = math.inf
    for a, b in zip(path, path[1:], strict=False):
        ab = (b[0] - a[0], b[1] - a[1])
        L2 = ab[0] ** 2 + ab[1] ** 2
        u = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ab[0] +
                                                    (p[1] - a[1]) * ab[1]) / L2))
        best = min(best, math.dist(p, (a[0] + u * ab[0], a[1] + u * ab[1])))
    return best
