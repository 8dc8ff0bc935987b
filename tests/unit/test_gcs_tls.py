"""The GCS's TLS files (gcs/tls.py) with real certificates and keys from `cryptography`: the
self-signed pair is made once (key 0600, the names a LAN client uses), reused on restart and
made anew, with the reason, when it is expired, unreadable, exposed, mismatched or lacks a name;
a given pair is checked and a bad one named; clashing options and bad files are typed errors
from `ecoswarm gcs` (exit 2, no traceback); HSTS only over https; /health shows the
fingerprint."""

from __future__ import annotations

import hashlib
import socket
import ssl
import stat
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec
from fastapi.testclient import TestClient

from gcs import cli as gcs_cli
from gcs.app import create_app
from gcs.core.config import Settings
from gcs.tls import (
    RENEW_BEFORE_DAYS,
    TlsError,
    ensure_self_signed,
    load_given,
    resolve_tls,
    server_names,
)

pytestmark = pytest.mark.unit
NAMES = server_names("127.0.0.1", ["gcs.field.lan", "192.168.1.10"])


def der_fingerprint(cert_path: Path) -> str:
    der = ssl.PEM_cert_to_DER_cert(cert_path.read_text())
    return ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())


def san(cert_path: Path) -> set[str]:
    cert = x509.load_pem_x509_certificate(cert_path.read_bytes())
    ext = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    return set(ext.get_values_for_type(x509.DNSName)) | {
        str(a) for a in ext.get_values_for_type(x509.IPAddress)}


def test_self_signed_pair_is_made_once_with_a_private_key_and_the_lan_names(tmp_path: Path):
    made = ensure_self_signed(tmp_path / "tls", NAMES)
    assert made.note == "made a new self-signed certificate" and made.self_signed
    assert stat.S_IMODE(made.key_path.stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "tls").stat().st_mode) == 0o700
    assert made.fingerprint_sha256 == der_fingerprint(made.cert_path)
    assert len(made.fingerprint_sha256) == 32 * 3 - 1
    assert {"localhost", "127.0.0.1", "::1", socket.gethostname().lower(), "gcs.field.lan",
            "192.168.1.10"} <= san(made.cert_path)
    days = (made.not_after_utc - datetime.now(UTC)) / timedelta(days=1)
    assert 364 < days <= 365
    again = ensure_self_signed(tmp_path / "tls", NAMES)  # a restart: the pinned one stays
    assert again.note == "reused" and again.fingerprint_sha256 == made.fingerprint_sha256
    # OpenSSL serves it: the pair loads into a server context, the certificate verifies
    ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(made.cert_path,
                                                                         made.key_path)
    ssl.create_default_context(cafile=made.cert_path)


@pytest.mark.parametrize("age_days, reason", [
    (400, "expired on"),  # made 400 days ago with 365 days' validity
    (365 - RENEW_BEFORE_DAYS + 1, "expires on"),  # within the renewal margin
])
def test_an_expired_or_expiring_pair_is_made_anew_with_the_reason(tmp_path: Path, age_days,
                                                                   reason):  # noqa: ANN001
    old = ensure_self_signed(tmp_path, NAMES, now=datetime.now(UTC) - timedelta(days=age_days))
    new = ensure_self_signed(tmp_path, NAMES)
    assert new.fingerprint_sha256 != old.fingerprint_sha256
    assert reason in new.note and "must pin the new one" in new.note
    assert new.not_after_utc > datetime.now(UTC) + timedelta(days=300)


def _garble_cert(d: Path) -> None:
    (d / "cert.pem").write_text("not a certificate\n")


def _expose_key(d: Path) -> None:
    (d / "key.pem").chmod(0o644)


def _other_key(d: Path) -> None:
    other = ec.generate_private_key(ec.SECP256R1()).private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption())
    (d / "key.pem").write_bytes(other)


def _lose_key(d: Path) -> None:
    (d / "key.pem").unlink()


@pytest.mark.parametrize("damage, reason", [
    (_garble_cert, "not a PEM certificate"), (_expose_key, "readable by others (mode 644)"),
    (_other_key, "does not belong to the certificate"), (_lose_key, "No such file"),
])
def test_a_bad_kept_pair_is_made_anew_naming_the_cause(tmp_path: Path, damage, reason):  # noqa: ANN001
    old = ensure_self_signed(tmp_path, NAMES)
    damage(tmp_path)
    new = ensure_self_signed(tmp_path, NAMES)
    assert reason in new.note, new.note
    assert new.fingerprint_sha256 != old.fingerprint_sha256
    assert stat.S_IMODE(new.key_path.stat().st_mode) == 0o600
    assert ensure_self_signed(tmp_path, NAMES).note == "reused"


def test_a_name_asked_for_later_makes_a_new_pair(tmp_path: Path) -> None:
    ensure_self_signed(tmp_path, NAMES)
    new = ensure_self_signed(tmp_path, [*NAMES, "10.0.0.7"])
    assert "does not name 10.0.0.7" in new.note and "10.0.0.7" in san(new.cert_path)


def test_a_given_pair_is_checked_and_a_bad_one_named(tmp_path: Path) -> None:
    made = ensure_self_signed(tmp_path / "mine", NAMES)
    given = load_given(made.cert_path, made.key_path)
    assert given.note == "given" and given.fingerprint_sha256 == made.fingerprint_sha256
    with pytest.raises(TlsError, match=r"--tls-cert .*nope\.pem: No such file"):
        load_given(tmp_path / "nope.pem", made.key_path)
    with pytest.raises(TlsError, match=r"--tls-key .*cert\.pem: not a PEM private key"):
        load_given(made.cert_path, made.cert_path)
    other = ensure_self_signed(tmp_path / "other", NAMES)
    with pytest.raises(TlsError, match="does not belong to the certificate"):
        load_given(made.cert_path, other.key_path)
    key = serialization.load_pem_private_key(made.key_path.read_bytes(), None)
    locked = tmp_path / "locked.pem"
    locked.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                         serialization.PrivateFormat.PKCS8,
                                         serialization.BestAvailableEncryption(b"secret")))
    with pytest.raises(TlsError, match="the key is encrypted"):
        load_given(made.cert_path, locked)
    with pytest.raises(TlsError, match="expired on"):
        load_given(made.cert_path, made.key_path, now=datetime.now(UTC) + timedelta(days=400))


@pytest.mark.parametrize("settings, message", [
    ({"tls_self_signed": True, "tls_cert_file": "c.pem", "tls_key_file": "k.pem"},
     "are both given: choose one"),
    ({"tls_cert_file": "c.pem"}, "--tls-cert c.pem needs --tls-key"),
    ({"tls_key_file": "k.pem"}, "--tls-key k.pem needs --tls-cert"),
])
def test_options_that_do_not_go_together(tmp_path: Path, settings: dict, message: str) -> None:
    with pytest.raises(TlsError, match=message):
        resolve_tls(Settings(state_dir=tmp_path, **settings))
    assert resolve_tls(Settings(state_dir=tmp_path)) is None


@pytest.mark.parametrize("argv, message", [
    (["--tls-cert", "{d}/c.pem"], "needs --tls-key"),
    (["--tls-self-signed", "--tls-cert", "{d}/c.pem", "--tls-key", "{d}/k.pem"],
     "choose one"),
    (["--tls-cert", "{d}/c.pem", "--tls-key", "{d}/k.pem"], "c.pem: No such file"),
])
def test_gcs_cli_refuses_bad_tls_input_with_the_cause(tmp_path: Path, capsys, argv: list[str],
                                                      message: str) -> None:  # noqa: ANN001
    argv = [a.format(d=tmp_path) for a in argv]
    assert gcs_cli.main([*argv, "--state-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ecoswarm gcs: ") and message in err and "Traceback" not in err


def test_hsts_only_over_https_and_health_shows_the_fingerprint(tmp_path: Path) -> None:
    app = create_app(Settings(state_dir=tmp_path, links=[], tile_url="", tls_self_signed=True,
                              hsts_max_age_s=86400))
    with TestClient(app, base_url="https://testserver") as c:
        for path in ("/", "/api/v1/health", "/api/v1/vehicles"):
            assert c.get(path).headers["strict-transport-security"] == "max-age=86400", path
        tls = c.get("/api/v1/health").json()["tls"]
    assert tls["fingerprint_sha256"] == der_fingerprint(tmp_path / "tls" / "cert.pem")
    assert tls["self_signed"] is True
    with TestClient(create_app(Settings(state_dir=tmp_path / "plain", links=[],
                                        tile_url=""))) as c:
        r = c.get("/api/v1/health")
        assert "strict-transport-security" not in r.headers and r.json()["tls"] is None



def test_demo_tls_flag_reaches_the_gcs_only() -> None:
    from ecoswarm.demo import parts

    args = {p.name: p.args for p in parts(2, 1.0, 8000, tls=True)}
    assert args["gcs"][-1] == "--tls-self-signed"
    assert all("--tls-self-signed" not in a for name, a in args.items() if name != "gcs")
    assert all("--tls-self-signed" not in p.args for p in parts(2, 1.0, 8000))
