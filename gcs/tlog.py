"""Telemetry logs in the standard .tlog format: (8-byte big-endian µs UNIX time + raw MAVLink
frame) repeated, as MAVProxy and QGroundControl write them.

One log per flight and vehicle, frames in both directions (the recorder, with its rotation
and retention, is gcs.recorder). ``read_track`` turns a log into a replayable track.

Crash safety: the recorder flushes to the OS at least every FLUSH_PERIOD_S (0.1 s) of frames,
so a killed GCS loses at most that much of the log; the last record may then be torn (cut
short), and the readers here ignore a torn last record. ``scan_tlog`` counts complete records
without decoding them (start-up recovery closes a flight left open from that).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import BinaryIO

from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.telemetry.state import VehicleState

STAMP = struct.Struct(">Q")


def write_frame(f: BinaryIO, raw: bytes, t_s: float | None = None) -> None:
    f.write(STAMP.pack(int((time.time() if t_s is None else t_s) * 1e6)) + raw)


FLUSH_PERIOD_S = 0.1  # wall seconds of frames at most in the write buffer


@dataclass(frozen=True, slots=True)
class TlogExtent:
    """What a .tlog holds: complete records, their first and last UNIX times (s), and the bytes
    after the last complete record (a torn record left by a crash; 0 in a clean log)."""

    frames: int
    first_t_s: float | None
    last_t_s: float | None
    torn_bytes: int


def iter_records(data: bytes) -> Iterator[tuple[int, bytes, int]]:
    """(t_us, raw frame, offset after it) of each complete record; bytes that start no record
    are skipped one at a time (resync); a record cut short at the end is ignored."""
    i, end = 0, len(data)
    while i + 9 < end:
        magic = data[i + 8]
        if magic == 0xFD:
            if i + 10 >= end:
                return  # torn header
            n = 12 + data[i + 9] + (13 if data[i + 10] & 0x01 else 0)
        elif magic == 0xFE:
            n = 8 + data[i + 9]
        else:
            i += 1  # lost sync: try the next byte as a timestamp start
            continue
        if i + 8 + n > end:
            return  # torn last record
        yield STAMP.unpack_from(data, i)[0], data[i + 8:i + 8 + n], i + 8 + n
        i += 8 + n


def scan_tlog(data: bytes) -> TlogExtent:
    """Count the records of a .tlog without decoding them (~1 µs per record)."""
    frames, first, last, used = 0, None, None, 0
    for t_us, _, after in iter_records(data):
        frames += 1
        first = t_us if first is None else first
        last, used = t_us, after
    return TlogExtent(frames, first / 1e6 if first is not None else None,
                      last / 1e6 if last is not None else None, len(data) - used)


def iter_tlog(data: bytes) -> Iterator[tuple[float, M.MAVLink_message]]:
    """Yield (t_s, message) from .tlog bytes; frames that do not decode are skipped, a torn
    last record (a GCS killed while writing) is ignored."""
    mav = _parser()
    for t_us, frame, _ in iter_records(data):
        try:
            msgs = mav.parse_buffer(frame) or []
        except Exception:  # noqa: BLE001 - a corrupt frame is skipped, not fatal
            mav = _parser()  # drop whatever it buffered
            continue
        for m in msgs:
            if m.get_type() != "BAD_DATA":
                yield t_us / 1e6, m


def _parser() -> M.MAVLink:
    mav = M.MAVLink(None)
    mav.robust_parsing = True
    return mav


def read_track(data: bytes, sysid: int | None = None, max_points: int = 5000) -> list[dict]:
    """Positions (GLOBAL_POSITION_INT) with mode and armed state, for replay on the map."""
    pts: list[dict] = []
    mode, armed = "UNKNOWN", False
    state = VehicleState(sysid or 0, "tlog")
    t0 = None
    for t, m in iter_tlog(data):
        if sysid is not None and m.get_srcSystem() != sysid:
            continue
        if m.get_srcComponent() != 1:
            continue
        state.apply(m, t)
        kind = m.get_type()
        if kind == "HEARTBEAT":
            mode, armed = state.mode, state.armed
        elif kind == "GLOBAL_POSITION_INT":
            t0 = t if t0 is None else t0
            pts.append({"t_s": round(t - t0, 3), "lat": state.lat, "lon": state.lon,
                        "alt_m": state.relative_alt_m, "heading_deg": state.heading_deg,
                        "speed_m_s": state.ground_speed_m_s, "mode": mode, "armed": armed})
    step = max(1, len(pts) // max_points)
    return pts[::step]
