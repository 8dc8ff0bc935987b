"""Signing across roles without processes: the key store and `ecoswarm keys`, the companion
router's signing gate, the GCS link's per-vehicle signing and verification."""

from __future__ import annotations

import asyncio
import stat

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from companion.link import Frame, FrameSplitter, Link
from companion.router import Router
from companion.signing_gate import SigningGate
from companion.testing import LoopTransport
from ecoswarm_common import keys as keys_cli
from ecoswarm_common.keys import KeyStore, KeyStoreError
from ecoswarm_common.signing import (
    SignatureChecker,
    configure_outgoing,
    fingerprint,
    now_timestamp,
    refresh_timestamp,
    signature_valid,
)
from gcs.telemetry.hub import TelemetryHub

pytestmark = pytest.mark.unit
K1, K2, WRONG = b"\x01" * 32, b"\x02" * 32, b"\x09" * 32


def sender(sysid: int, comp: int, key: bytes | None, link_id: int = 0) -> m.MAVLink:
    mav = m.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    if key is not None:
        configure_outgoing(mav, key, link_id)
    return mav


def pack(mav: m.MAVLink, msg: m.MAVLink_message) -> bytes:
    refresh_timestamp(mav)
    raw = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return raw


def arm(target: int) -> m.MAVLink_message:
    return m.MAVLink_command_long_message(target, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


def heartbeat(kind: int = 6) -> m.MAVLink_message:
    return m.MAVLink_heartbeat_message(kind, 8, 0, 0, 4, 3)


# -- key store and CLI ---------------------------------------------------------------------
def test_key_store_generate_rotate_list_and_bad_files(tmp_path, capsys) -> None:  # noqa: ANN001
    store = KeyStore(tmp_path / "keys")
    fp1 = store.generate(1)
    path = store.path(1)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    key = store.load(1)
    assert key is not None and len(key) == 32 and fingerprint(key) == fp1 == store.fingerprint(1)
    with pytest.raises(KeyStoreError, match="exists"):
        store.generate(1)
    fp2 = store.rotate(1)
    assert fp2 != fp1 and store.load(1) != key
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]  # no leftovers
    assert store.load(2) is None
    with pytest.raises(KeyStoreError, match="outside"):
        store.path(255)
    (path.parent / "sysid3.key").write_text("not hex")
    with pytest.raises(KeyStoreError, match="sysid3.key: expected 64 hex"):
        store.load_all()
    with pytest.raises(KeyStoreError, match="no such key directory"):
        KeyStore(tmp_path / "absent").load_all()

    d = str(tmp_path / "cli")
    assert keys_cli.main(["new", "--dir", d, "--sysid", "1", "2"]) == 0
    assert keys_cli.main(["list", "--dir", d]) == 0
    out = capsys.readouterr().out
    stored = KeyStore(tmp_path / "cli").load_all()
    assert sorted(stored) == [1, 2]
    for sysid, k in stored.items():
        assert f"sysid {sysid}: {fingerprint(k)}" in out
        assert k.hex() not in out  # never the key itself
    assert keys_cli.main(["new", "--dir", d, "--sysid", "1"]) == 2
    assert "use rotate" in capsys.readouterr().err


def test_refreshed_timestamp_keeps_a_long_lived_sender_acceptable() -> None:
    mav = sender(255, 190, K1)
    mav.signing.timestamp = now_timestamp() - 10 * 6_000_000  # fell 10 min behind
    raw = pack(mav, arm(1))
    assert SignatureChecker(K1).accept(raw, 76, True)  # a new stream, yet not "too old"


# -- companion router ----------------------------------------------------------------------


def test_router_forwards_only_what_each_vehicle_key_verifies() -> None:
    local: list[Frame] = []
    gate = SigningGate({1: K1, 2: K2})
    r = Router(on_local=lambda link, f: local.append(f), gate=gate)
    ap1, ap2 = (Link(n, "autopilot", LoopTransport(n), r.handle) for n in ("ap1", "ap2"))
    g = Link("g", "gcs", LoopTransport("g"), r.handle)
    for ln in (ap1, ap2, g):
        r.add(ln)
    s = FrameSplitter()

    def deliver(link: Link, raw: bytes) -> None:
        for f in s.feed(raw):
            r.handle(link, f)

    def written() -> tuple[int, int, int]:
        out = tuple(len(ln.transport.written) for ln in (ap1, ap2, g))
        for ln in (ap1, ap2, g):
            ln.transport.written.clear()
        return out  # type: ignore[return-value]

    v1, v2 = sender(1, 1, K1), sender(2, 1, K2)
    deliver(ap1, pack(v1, heartbeat(2)))
    deliver(ap2, pack(v2, heartbeat(2)))
    deliver(ap1, pack(sender(1, 1, None), heartbeat(2)))  # unsigned "vehicle 1": dropped
    assert written() == (0, 0, 2)
    gcs1, gcs2, plain = sender(255, 190, K1), sender(255, 190, K2), sender(255, 190, None)
    deliver(g, pack(gcs1, heartbeat()))  # signed with key 1: only vehicle 1 gets it
    deliver(g, pack(gcs2, heartbeat()))
    assert written() == (1, 1, 0)
    raw = pack(gcs1, arm(1))
    deliver(g, raw)
    assert ap1.transport.written == [raw]  # byte for byte, signature included
    assert written() == (1, 0, 0)
    n_local = len(local)
    deliver(g, raw)  # replayed
    deliver(g, pack(plain, arm(1)))  # unsigned
    deliver(g, pack(sender(255, 190, WRONG), arm(2)))  # wrong key
    deliver(g, pack(gcs2, arm(1)))  # key 2 for vehicle 1
    deliver(g, pack(plain, heartbeat()))  # unsigned broadcast
    deliver(g, pack(sender(1, 1, None), heartbeat(2)))  # spoofed vehicle 1 from the GCS side
    assert written() == (0, 0, 0) and len(local) == n_local
    view = gate.view()
    assert view["1"]["fingerprint"] == fingerprint(K1)
    # unsigned broadcasts count against every keyed vehicle they were withheld from
    assert view["1"]["rejected"] == {"unsigned": 4, "bad_signature": 1, "replay": 1}
    assert view["2"]["rejected"] == {"unsigned": 2, "bad_signature": 1, "replay": 0}


def test_router_without_keys_still_forwards_unsigned() -> None:
    r = Router()
    ap = Link("ap", "autopilot", LoopTransport("ap"), r.handle)
    g = Link("g", "gcs", LoopTransport("g"), r.handle)
    r.add(ap)
    r.add(g)
    for f in FrameSplitter().feed(pack(sender(1, 1, None), heartbeat(2))):
        r.handle(ap, f)
    for f in FrameSplitter().feed(pack(sender(255, 190, None), arm(1))):
        r.handle(g, f)
    assert len(ap.transport.written) == 1 and len(g.transport.written) == 1


# -- GCS link ------------------------------------------------------------------------------
def test_gcs_signs_per_vehicle_and_drops_what_does_not_verify() -> None:
    async def run() -> None:
        hub = TelemetryHub(["udpin:127.0.0.1:9"], request_rate_hz=0, signing_keys={1: K1})
        await hub.start()  # binds nothing yet that matters: frames are fed directly
        link = hub.links[0]
        sent: list[bytes] = []
        link._write = sent.append  # type: ignore[method-assign]
        try:
            link.send_heartbeats()
            assert sent == []  # keys, but no vehicle heard on this link yet
            link.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            link.mav.command_long_send(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            assert signature_valid(K1, sent[0]) and not sent[1][2] & 1  # 3 has no key

            vehicle = sender(1, 1, K1)
            genuine = pack(vehicle, heartbeat(2))
            link.feed(genuine)
            assert 1 in hub.vehicles
            sent.clear()
            link.send_heartbeats()
            assert len(sent) == 1 and signature_valid(K1, sent[0])  # only vehicle 1's copy
            link.feed(genuine)  # replay
            link.feed(pack(sender(1, 1, None), heartbeat(2)))  # spoofed, unsigned
            link.feed(pack(sender(1, 1, WRONG), heartbeat(2)))
            link.feed(pack(sender(3, 1, None), heartbeat(2)))  # unkeyed vehicle: as before
            assert 3 in hub.vehicles
            view = hub.vehicles[1].snapshot()["signing"]
            assert view == {"enabled": True, "fingerprint": fingerprint(K1),
                            "rejected": {"unsigned": 1, "bad_signature": 1, "replay": 1}}
            assert hub.vehicles[3].snapshot()["signing"]["enabled"] is False
            sent.clear()
            link.send_heartbeats()  # now an unkeyed vehicle is known: plus one unsigned
            assert len(sent) == 2 and signature_valid(K1, sent[0]) and not sent[1][2] & 1
        finally:
            await hub.stop()

    asyncio.run(run())


# -- the three CLIs read the same store ----------------------------------------------------
def test_sitl_reads_its_key_from_the_store_and_bad_stores_exit_2(tmp_path, capsys) -> None:  # noqa: ANN001
    from firmware_sitl import cli as sitl_cli

    store = KeyStore(tmp_path / "keys")
    store.generate(2)
    base = ["--no-tcp", "--uri", "loop:signing-store", "--state-dir", str(tmp_path / "s"),
            "--sysid-base", "2", "--signing-keys", str(store.root)]
    endpoints = sitl_cli._build(sitl_cli.build_parser().parse_args(base))
    try:
        assert endpoints[0]._checker is not None and endpoints[0]._checker.key == store.load(2)
    finally:
        for ep in endpoints:
            ep.close()
    assert sitl_cli.main([*base[:-4], "--signing-keys", str(store.root)]) == 2  # sysid 1
    assert "no key for sysid 1" in capsys.readouterr().err
    assert sitl_cli.main([*base, "--signing-key", "passphrase"]) == 2
    assert "give one of them" in capsys.readouterr().err


def test_companion_and_gcs_refuse_a_missing_store(tmp_path, capsys) -> None:  # noqa: ANN001
    from companion import cli as companion_cli
    from gcs import cli as gcs_cli

    missing = str(tmp_path / "nowhere")
    assert companion_cli.main(["--signing-keys", missing, "--state-dir", str(tmp_path)]) == 2
    assert "no such key directory" in capsys.readouterr().err
    assert gcs_cli.main(["--signing-keys", missing, "--state-dir", str(tmp_path)]) == 2
    assert "no such key directory" in capsys.readouterr().err


def test_demo_passes_one_store_to_all_three(tmp_path) -> None:  # noqa: ANN001
    from ecoswarm.demo import parts

    for part in parts(2, 1.0, 8000, tmp_path):
        assert part.args[-2:] == ("--signing-keys", str(tmp_path))
    assert all("--signing-keys" not in p.args for p in parts(2, 1.0, 8000))


def test_passphrase_key_from_stdin_matches_mavproxy(tmp_path, monkeypatch, capsys) -> None:  # noqa: ANN001
    import hashlib
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO("correct horse\n"))
    assert keys_cli.main(["passphrase", "--dir", str(tmp_path), "--sysid", "4"]) == 0
    assert KeyStore(tmp_path).load(4) == hashlib.sha256(b"correct horse").digest()
    assert "correct horse" not in capsys.readouterr().out
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))
    assert keys_cli.main(["passphrase", "--dir", str(tmp_path), "--sysid", "5"]) == 2


def test_report_section_says_plainly_when_a_goal_is_missed() -> None:
    from ecoswarm.reliability.signing import render, signing_cost_us
    from ecoswarm.reliability.signing_scenario import AttackResult, ScenarioResult

    cost = signing_cost_us(2)
    good = ScenarioResult({"arm": True}, {"sitl": 0, "companion": 0, "gcs": 0},
                          (AttackResult("sitl", "unsigned arm", 5, 5, False),), True, ())
    md, goals, figures = render(good, cost)
    assert goals and "Goal missed" not in md and figures["foreign_frames_rejected"] == 5
    bad = ScenarioResult({"arm": True}, {"sitl": 0, "companion": 0, "gcs": 0},
                         (AttackResult("companion", "replay", 5, 3, True),), True, ())
    md, goals, figures = render(bad, cost)
    assert not goals and "companion/replay: 3 of 5 rejected" in md
    assert figures["attacks_with_effect"] == 1 and figures["verify_us_median"] > 0
