"""The MAVLink parameter protocol over a :class:`~firmware_sitl.params.ParameterStore`.

PARAM_REQUEST_LIST streams every PARAM_VALUE with index and count; PARAM_REQUEST_READ by
name or index; PARAM_SET answers with PARAM_VALUE (the new value to every channel, or the
unchanged value plus a STATUSTEXT reason to the sender). Integer parameters are announced as
MAV_PARAM_TYPE_INT32 with the value C-cast into the float field (PARAM_ENCODE_C_CAST).
Also here: the MAVFTP NAK that makes MAVProxy fall back to this protocol quickly.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.params import ParamError, ParameterStore

M = mavlink2
Message = mavlink2.MAVLink_message

FTP_OP_NAK = 129
FTP_ERR_FAIL = 1
FTP_ERR_UNKNOWN_COMMAND = 7  # numbering as MAVProxy's mavproxy_ftp and ArduPilot
FTP_ERR_FILE_NOT_FOUND = 10
FTP_OPEN_RO = 4


def _name(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0].strip()


class ParamService:
    """Answers parameter messages for one vehicle."""

    def __init__(self, store: ParameterStore, say: Callable[[object, str], None]) -> None:
        self.store = store
        self._say = say

    def value_message(self, name: str) -> Message:
        spec = self.store.spec(name)
        ptype = M.MAV_PARAM_TYPE_INT32 if spec.integer else M.MAV_PARAM_TYPE_REAL32
        return M.MAVLink_param_value_message(
            name.encode("ascii"), float(self.store[name]), ptype, len(self.store),
            self.store.index_of(name),
        )

    def handle(self, channel: object, msg: Message, reply: Callable[[Message], None],
               broadcast: Callable[[Message], None]) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in self.store.names():
                reply(self.value_message(name))
        elif kind == "PARAM_REQUEST_READ":
            names = self.store.names()
            if msg.param_index >= 0:
                if msg.param_index < len(names):
                    reply(self.value_message(names[msg.param_index]))
                return
            name = _name(msg.param_id)
            if name in self.store:
                reply(self.value_message(name))
        elif kind == "PARAM_SET":
            name = _name(msg.param_id)
            if name not in self.store:
                self._say(channel, f"PARAM_SET refused: unknown parameter {name!r}")
                return
            try:
                self.store.set(name, msg.param_value)
            except ParamError as exc:
                self._say(channel, f"PARAM_SET refused: {exc}")
                reply(self.value_message(name))
                return
            broadcast(self.value_message(name))


def ftp_nak(msg: Message) -> Message | None:
    """A NAK for any MAVFTP request (we offer no files; clients fall back to PARAM_*)."""
    payload = bytes(msg.payload)
    if len(payload) < 12:
        return None
    seq, session, opcode = struct.unpack_from("<HBB", payload)
    if opcode >= 128:  # an ACK/NAK, not a request
        return None
    error = FTP_ERR_FILE_NOT_FOUND if opcode == FTP_OPEN_RO else FTP_ERR_FAIL
    header = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_OP_NAK, 1, opcode, 0, 0, 0)
    body = header + bytes([error])
    body += bytes(251 - len(body))
    return M.MAVLink_file_transfer_protocol_message(
        0, msg.get_srcSystem(), msg.get_srcComponent(), list(body)
    )
