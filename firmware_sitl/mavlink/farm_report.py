"""Which farm sensors to report, and when: NAMED_VALUE_FLOAT at a modest rate.

Per vehicle (its endpoint calls :meth:`FarmReporter.due` after every service tick, in
simulation time), broadcast on every channel:

- round robin: every ``ROUND_ROBIN_S`` the next ``ROUND_ROBIN_SENSORS`` sensors, each as
  ``SD_i`` (data), ``SC_i`` (collected in total) and ``SV_i`` (by this vehicle): 200 sensors go
  round in 40 s, 15 messages (~0.5 kB) a second;
- on change: every ``CHANGE_S`` the sensors whose total moved since their last report (those
  in some vehicle's range: a few), ``SC_i`` and ``SV_i`` (and ``SD_i`` if not said yet); a
  completed sensor is reported at the next change check, so a client sees the final volume
  within ``CHANGE_S``.

Names and their fold: ``ecoswarm_common.sensor_report``.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ecoswarm_common.sensor_report import report_name
from firmware_sitl.farm_world import FarmCollector
from firmware_sitl.mavlink.framing import Packed

ROUND_ROBIN_S = 1.0
ROUND_ROBIN_SENSORS = 5
CHANGE_S = 0.5
MAX_CHANGED = 20  # sensors reported per change check at most (the rest wait for the next)
_NVF = mavlink2.MAVLink_named_value_float_message
_PACK = _NVF.unpacker.pack  # time_boot_ms, value, name[10]


def named_value_float(time_s: float, name: str, value: float) -> Packed:
    return Packed(_NVF.id, _NVF.crc_extra,
                  _PACK(int(time_s * 1000) & 0xFFFFFFFF, value, name.encode("ascii")),
                  "NAMED_VALUE_FLOAT")


class FarmReporter:
    """Chooses the NAMED_VALUE_FLOAT reports of one vehicle's collector."""

    def __init__(self, collector: FarmCollector) -> None:
        self.collector = collector
        n = len(collector.world.progress)
        self._said_kb = [0.0] * n  # total collected at the last report
        self._data_said = [False] * n
        self._next_rr = 0
        self._rr_due_s = 0.0
        self._change_due_s = 0.0

    def _values(self, i: int, with_data: bool) -> list[tuple[str, float]]:
        p = self.collector.world.progress[i]
        mine = (p.by_sysid_kb or {}).get(self.collector.sysid, 0.0)
        self._said_kb[i] = p.collected_kb
        out = [(report_name("C", i), p.collected_kb), (report_name("V", i), mine)]
        if with_data or not self._data_said[i]:
            self._data_said[i] = True
            out.insert(0, (report_name("D", i), p.sensor.data_kb))
        return out

    def due(self, now_s: float) -> list[Packed]:
        """The messages due at simulation time ``now_s``."""
        values: list[tuple[str, float]] = []
        progress = self.collector.world.progress
        if now_s >= self._change_due_s:
            self._change_due_s = (math.floor(now_s / CHANGE_S) + 1) * CHANGE_S
            changed = [i for i, p in enumerate(progress) if p.collected_kb != self._said_kb[i]]
            for i in changed[:MAX_CHANGED]:
                values += self._values(i, False)
        if now_s >= self._rr_due_s:
            self._rr_due_s = (math.floor(now_s / ROUND_ROBIN_S) + 1) * ROUND_ROBIN_S
            n = len(progress)
            for k in range(min(ROUND_ROBIN_SENSORS, n)):
                values += self._values((self._next_rr + k) % n, True)
            self._next_rr = (self._next_rr + ROUND_ROBIN_SENSORS) % n
        return [named_value_float(now_s, name, v) for name, v in values]
