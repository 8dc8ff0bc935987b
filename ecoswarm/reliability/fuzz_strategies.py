"""Hypothesis strategies for hostile input, shared by tests/unit/test_fuzz_*.py and the bench.

Two MAVLink generators:

- structure-aware (:func:`mavlink_frames`): a random message class of pymavlink's
  ardupilotmega dialect, every field a value of its wire type (extremes, NaN and infinities
  for floats, odd target ids), packed with a valid CRC as MAVLink 2 (optionally signed with
  :data:`FUZZ_KEY`) or MAVLink 1. This is what reaches the message handlers.
- byte-level (:func:`byte_streams`): random bytes, truncated and bit-flipped valid frames,
  frames with a wrong length byte, v1/v2 start bytes swapped, all concatenated.

JSON generators (:func:`mutated_json`, :func:`json_values`) mutate real documents (delete a
key, swap a value for NaN, ±inf, 1e308, a 400-digit integer, a wrong type, unicode, ...)
and optionally truncate or corrupt the serialised text.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from firmware_sitl.mavlink.signing import configure_outgoing

M = mavlink2
FUZZ_KEY = bytes(range(32))  # the key a signed-rig vehicle and the signed generator share
# a random SETUP_SIGNING would give the vehicle a key no probe knows (tested by the signing
# bullet); everything else in the dialect is generated
EXCLUDED_IDS = frozenset({M.MAVLINK_MSG_ID_SETUP_SIGNING})
MESSAGE_CLASSES = tuple(cls for mid, cls in sorted(M.mavlink_map.items())
                        if mid not in EXCLUDED_IDS)
TARGET_FIELDS = frozenset({"target_system", "target_component", "target"})
INT_RANGES = {"int8_t": (-(1 << 7), (1 << 7) - 1), "uint8_t": (0, 255),
              "uint8_t_mavlink_version": (0, 255), "int16_t": (-(1 << 15), (1 << 15) - 1),
              "uint16_t": (0, (1 << 16) - 1), "int32_t": (-(1 << 31), (1 << 31) - 1),
              "uint32_t": (0, (1 << 32) - 1), "int64_t": (-(1 << 63), (1 << 63) - 1),
              "uint64_t": (0, (1 << 64) - 1)}
HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 0.0, -0.0, 1e-45)


# -- MAVLink: structure-aware ---------------------------------------------------------------------
def _int_field(lo: int, hi: int) -> st.SearchStrategy[int]:
    return st.one_of(st.sampled_from(sorted({lo, hi, 0, 1, hi - 1})), st.integers(lo, hi))


def _param_names() -> tuple[bytes, ...]:
    from firmware_sitl.params import ParameterStore

    return tuple(n.encode() for n in ParameterStore().names())


# fields whose meaningful values are a tiny part of their range: drawn from the real values
# half of the time, so that handlers get past their first check
MEANINGFUL: dict[str, st.SearchStrategy[Any]] = {
    "command": st.sampled_from(sorted(M.enums["MAV_CMD"])),
    "frame": st.sampled_from(sorted(M.enums["MAV_FRAME"])),
    "mission_type": st.sampled_from([0, 1, 2, 255]),
    "custom_mode": st.integers(0, 30),
    "param_id": st.sampled_from(_param_names()),
    "req_stream_id": st.integers(0, 12),
}


def _field(ftype: str, name: str, length: int) -> st.SearchStrategy[Any]:
    if name in MEANINGFUL and not length:
        return st.one_of(MEANINGFUL[name], _field(ftype, "", 0))
    if name == "param_id":
        return st.one_of(MEANINGFUL[name], st.binary(max_size=length))
    if ftype == "char":
        return st.binary(max_size=max(length, 1))
    if ftype in ("float", "double"):
        one: st.SearchStrategy[Any] = st.one_of(
            st.sampled_from(HOSTILE_FLOATS),
            st.floats(width=32 if ftype == "float" else 64, allow_nan=True, allow_infinity=True))
    elif name in TARGET_FIELDS:
        one = st.one_of(st.sampled_from([0, 1, 2, 191, 255]), st.integers(0, 255))
    else:
        one = _int_field(*INT_RANGES[ftype])
    return st.lists(one, min_size=length, max_size=length) if length else one


def message_of(cls: type) -> st.SearchStrategy[mavlink2.MAVLink_message]:
    """An instance of one message class with a value of the right wire type in every field."""
    parts = [_field(ftype, name, cls.array_lengths[cls.ordered_fieldnames.index(name)])
             for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True)]
    return st.tuples(*parts).map(lambda args: cls(*args))


def mavlink_messages(classes: tuple[type, ...] = MESSAGE_CLASSES
                     ) -> st.SearchStrategy[mavlink2.MAVLink_message]:
    return st.sampled_from(classes).flatmap(message_of)


def pack(msg: mavlink2.MAVLink_message, src_system: int, src_component: int, seq: int,
         signed: bool = False, mavlink1: bool = False, key: bytes = FUZZ_KEY) -> bytes:
    """One frame with a valid CRC (and signature when ``signed``)."""
    mav = M.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.seq = seq
    if signed and not mavlink1:
        configure_outgoing(mav, key, 0)
    return msg.pack(mav, force_mavlink1=mavlink1)


@st.composite
def mavlink_frames(draw: st.DrawFn, classes: tuple[type, ...] = MESSAGE_CLASSES,
                   signed: bool | None = None) -> bytes:
    """A valid frame of a random message (MAVLink 2, signed or not, or MAVLink 1)."""
    msg = draw(mavlink_messages(classes))
    src = draw(st.one_of(st.sampled_from([1, 2, 255, 0]), st.integers(0, 255)))
    comp = draw(st.one_of(st.sampled_from([1, 190, 191, 0]), st.integers(0, 255)))
    v1 = msg.get_msgId() < 256 and draw(st.integers(0, 9)) == 0
    sign = draw(st.booleans()) if signed is None else signed
    return pack(msg, src, comp, draw(st.integers(0, 255)), signed=sign, mavlink1=v1)


# -- MAVLink: byte-level -------------------------------------------------------------------------
@st.composite
def _mutated_frame(draw: st.DrawFn) -> bytes:
    frame = bytearray(draw(mavlink_frames()))
    how = draw(st.sampled_from(["truncate", "flip", "length", "stx", "extend"]))
    if how == "truncate":
        del frame[draw(st.integers(1, len(frame) - 1)):]
    elif how == "flip":
        for _ in range(draw(st.integers(1, 3))):
            i = draw(st.integers(0, len(frame) - 1))
            frame[i] ^= 1 << draw(st.integers(0, 7))
    elif how == "length":
        frame[1] = draw(st.integers(0, 255))
    elif how == "stx":
        frame[0] = 0xFE if frame[0] == 0xFD else 0xFD
    else:
        frame += draw(st.binary(min_size=1, max_size=40))
    return bytes(frame)


def _start_byte_junk() -> st.SearchStrategy[bytes]:
    """Bytes dense in start bytes and plausible headers (the splitter's hard cases)."""
    return st.lists(st.sampled_from([0xFD, 0xFE, 0x00, 0xFF, 0x01, 0x09]),
                    max_size=40).map(bytes)


def byte_chunks() -> st.SearchStrategy[bytes]:
    return st.one_of(st.binary(max_size=300), _mutated_frame(), mavlink_frames(),
                     _start_byte_junk())


def byte_streams(max_chunks: int = 6) -> st.SearchStrategy[bytes]:
    """Random bytes, mutated frames and valid frames, concatenated into one read."""
    return st.lists(byte_chunks(), min_size=1, max_size=max_chunks).map(b"".join)


def classes_named(names: tuple[str, ...]) -> tuple[type, ...]:
    """Message classes by MAVLink name (e.g. the ones a reader handles)."""
    by_name = {cls.msgname: cls for cls in MESSAGE_CLASSES}
    return tuple(by_name[n] for n in names)


def focused_frames(focus: tuple[str, ...] = ()) -> st.SearchStrategy[bytes]:
    """Valid frames, half of them of the messages the reader handles (``focus``)."""
    if not focus:
        return mavlink_frames()
    return st.one_of(mavlink_frames(classes_named(focus)), mavlink_frames())


def mavlink_inputs(focus: tuple[str, ...] = (), max_chunks: int = 6
                   ) -> st.SearchStrategy[list[bytes]]:
    """What a peer writes: a few reads, each structure-aware frames or a byte-level stream."""
    frames = st.lists(focused_frames(focus), min_size=1, max_size=4).map(b"".join)
    return st.lists(st.one_of(frames, frames, byte_streams(max_chunks)), min_size=1,
                    max_size=4)


# -- JSON ------------------------------------------------------------------------------------------
HUGE_INT = 10 ** 400  # valid JSON; float() of it overflows
HOSTILE_JSON: tuple[Any, ...] = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, HUGE_INT,
                                 -HUGE_INT, 0, -1, 2 ** 63, True, False, None, "", "☃\u0000\ud7ff",
                                 "1e3", [], {}, [0.0, 0.0], {"kind": None})


def hostile_json() -> st.SearchStrategy[Any]:
    """One of HOSTILE_JSON, copied (the lists and dicts in it get mutated later)."""
    return st.sampled_from(HOSTILE_JSON).map(copy.deepcopy)


def json_values(max_leaves: int = 20) -> st.SearchStrategy[Any]:
    """Any JSON-ish value, hostile leaves included (NaN, huge numbers, odd unicode)."""
    leaves = st.one_of(hostile_json(), st.none(), st.booleans(),
                       st.integers(), st.floats(), st.text(max_size=12))
    return st.recursive(leaves, lambda kids: st.one_of(
        st.lists(kids, max_size=5), st.dictionaries(st.text(max_size=10), kids, max_size=5)),
        max_leaves=max_leaves)


def _paths(doc: Any, prefix: tuple = ()) -> Iterator[tuple]:
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


@st.composite
def _mutate_once(draw: st.DrawFn, doc: Any) -> Any:
    paths = list(_paths(doc))
    path = draw(st.sampled_from(paths))
    op = draw(st.sampled_from(["replace", "replace", "hostile", "delete", "duplicate", "wrap",
                               "stringify", "scale"]))
    if not path:
        return draw(json_values()) if op == "replace" else doc
    parent, key = _get(doc, path[:-1]), path[-1]
    value = parent[key]
    if op == "hostile":
        parent[key] = draw(hostile_json())
    elif op == "replace":
        parent[key] = draw(json_values(max_leaves=4))
    elif op == "delete":
        del parent[key]
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, copy.deepcopy(value))
    elif op == "wrap":
        parent[key] = [value]
    elif op == "stringify":
        parent[key] = json.dumps(value, allow_nan=True)
    elif op == "scale" and isinstance(value, int | float) and not isinstance(value, bool):
        factor = draw(st.sampled_from([-1, 0, 1e-9, 1e9, 1e300, 10 ** 30]))
        try:
            parent[key] = value * factor
        except OverflowError:  # a 400-digit integer times a float
            parent[key] = HUGE_INT
    return doc


@st.composite
def mutated_json(draw: st.DrawFn, bases: tuple[Any, ...]) -> Any:
    """One of ``bases`` with 1..4 structural mutations (the document, not its text)."""
    doc = copy.deepcopy(draw(st.sampled_from(bases)))
    for _ in range(draw(st.integers(1, 4))):
        doc = draw(_mutate_once(doc))
    return doc


@st.composite
def mutated_text(draw: st.DrawFn, texts: tuple[str, ...]) -> str:
    """A text with a truncation, a deleted/duplicated slice, or replaced characters."""
    text = draw(st.sampled_from(texts))
    if not text:
        return text
    i = draw(st.integers(0, len(text) - 1))
    j = draw(st.integers(i, min(len(text), i + 64)))
    how = draw(st.sampled_from(["truncate", "delete", "duplicate", "replace", "insert"]))
    if how == "truncate":
        return text[:i]
    if how == "delete":
        return text[:i] + text[j:]
    if how == "duplicate":
        return text[:j] + text[i:j] + text[j:]
    junk = draw(st.one_of(st.text(max_size=8), st.sampled_from(
        ["NaN", "Infinity", "-1e999", "\t", "\x00", "\n", "1" * 400, '"', "}", "]", "nan",
         "[" * 50_000, "\udcff"])))
    return text[:i] + junk + (text[j:] if how == "replace" else text[i:])


def json_documents(bases: tuple[Any, ...]) -> st.SearchStrategy[Any]:
    """Mutated real documents, mostly, and some generated from scratch."""
    return st.one_of(mutated_json(bases), mutated_json(bases), json_values())


def json_texts(bases: tuple[Any, ...]) -> st.SearchStrategy[str]:
    """Serialised (NaN allowed, as Python writes it) mutated documents, some of them cut."""
    dumped = json_documents(bases).map(lambda d: json.dumps(d, allow_nan=True))
    return st.one_of(dumped, mutated_text(tuple(json.dumps(b, indent=2) for b in bases)))


# -- seed documents --------------------------------------------------------------------------------
REPO = Path(__file__).resolve().parents[2]
SHARED_MISSIONS = next((p / "testdata" / "missions" for p in (REPO.parent / "shared",
                                                              Path("/work/shared"))
                        if (p / "testdata" / "missions").is_dir()), None)


def seed_files(pattern: str) -> tuple[Path, ...]:
    """Real files to start from: ``examples/`` and shared/testdata/missions (if present)."""
    found = sorted((REPO / "examples").glob(pattern))
    if SHARED_MISSIONS is not None:
        found += sorted(SHARED_MISSIONS.glob(pattern))
    return tuple(found)
