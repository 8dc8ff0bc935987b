"""One SITL vehicle in the bench's own process, behind its real TCP MAVLink server.

The vehicle, its ``VehicleEndpoint`` and the ``SitlServer`` loop are the ones ``ecoswarm
sitl`` runs; the server runs in a thread here so that the bench reads the truth directly: the
battery's integrated energy (``vehicle.battery.state.energy_used_wh``, not BATTERY_STATUS'
hJ / mAh, which are 0.028 Wh and 1 mAh coarse), the true NED state ``vehicle.x`` and the
reference the PD cascade is tracking. ``Recorder`` wraps the vehicle's ``step`` so it sees the
state after every service tick (5 steps = 20 ms simulated), in the server's thread, without
sockets or a second thread racing the physics.

The battery integrates every 5 steps, so at a tick boundary its energy covers every step so
far exactly.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass

from firmware_sitl.mavlink.endpoint import VehicleEndpoint
from firmware_sitl.mavlink.server import SitlServer
from firmware_sitl.navigation import StreamGoal
from firmware_sitl.testing import THESIS_HOME
from firmware_sitl.transport import open_port
from firmware_sitl.types import FlightMode, GeoPoint
from firmware_sitl.vehicle import Vehicle, VehicleConfig


@dataclass(frozen=True, slots=True)
class Sample:
    """The vehicle after one service tick (true state, NED metres from the EKF origin)."""

    t_s: float  # simulated time
    north_m: float
    east_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    energy_wh: float  # battery energy drawn since boot
    armed: bool
    contact: bool  # the true ground contact
    landed: bool  # the vehicle's land detector
    mode: int
    ref_ned_m: tuple[float, float, float] | None  # streamed GUIDED reference, if any
    est_north_m: float = math.nan  # the vehicle's own estimate (GPS-fused), NED
    est_east_m: float = math.nan
    est_down_m: float = math.nan


class Recorder:
    """Keeps one ``Sample`` per service tick (from boot: the few seconds before arming are
    the baseline the arming tick is compared with)."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.samples: list[Sample] = []
        self.armed_once = threading.Event()
        self.disarmed_after_flight = threading.Event()
        self._airborne = False
        self._inner = vehicle.step
        vehicle.step = self._step  # type: ignore[method-assign]

    def _step(self, n: int = 1) -> None:
        self._inner(n)
        v = self.vehicle
        x = v.x
        ref = None
        goal = v.modes.goal
        if v.modes.mode == FlightMode.GUIDED and isinstance(goal, StreamGoal):
            ref = goal.target(v.time_s, v.est).position_ned_m
        est = v.est.position_ned_m
        self.samples.append(Sample(v.time_s, x[0], x[1], x[2], x[3], x[4], x[5],
                                   v.battery.state.energy_used_wh, v.armed, v.contact,
                                   v.landed, int(v.modes.mode), ref, *est))
        if v.armed:
            self.armed_once.set()
            if not v.landed:
                self._airborne = True
        elif self._airborne:
            self.disarmed_after_flight.set()


class InProcessSitl:
    """A fresh vehicle on a free TCP port, its server running in a daemon thread."""

    def __init__(self, speedup: float, params: Mapping[str, float], seed: int = 0,
                 home: GeoPoint = THESIS_HOME, noise: bool = True, gps: str | None = None) -> None:
        self.vehicle = Vehicle(VehicleConfig(sysid=1, home=home, seed=seed, noise=noise,
                                             gps_receiver=gps))
        self.unknown_params: list[str] = []
        for name, value in params.items():
            if name in self.vehicle.params:
                self.vehicle.params.set(name, value, persist=False)
            else:
                self.unknown_params.append(name)
        self.recorder = Recorder(self.vehicle)
        port = open_port("tcp:127.0.0.1:0")
        self.url = port.uri  # tcp:127.0.0.1:PORT
        self.endpoint = VehicleEndpoint(self.vehicle, 1, [port])
        self.server = SitlServer([self.endpoint], speedup=speedup)
        self.error: BaseException | None = None  # what stopped the server thread, if any
        self._thread = threading.Thread(target=self._run, name="sitl", daemon=True)

    def _run(self) -> None:
        try:
            self.server.run()
        except BaseException as exc:  # noqa: BLE001 - handed to the bench, which reports it
            self.error = exc

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def __enter__(self) -> InProcessSitl:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.server.stop()
        self._thread.join(10)
        self.server.close()

    @property
    def time_s(self) -> float:
        return self.vehicle.time_s
