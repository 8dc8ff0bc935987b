"""TLS for the GCS: the operator's certificate and key (``--tls-cert``/``--tls-key``), or a
self-signed pair made once in ``<state_dir>/tls`` and kept (``--tls-self-signed``).

Either is checked here before uvicorn gets the files, so a bad one is a ``TlsError`` naming the
file and the cause instead of an OpenSSL traceback. The self-signed pair (ECDSA P-256, SHA-256,
``VALIDITY_DAYS``) names localhost, 127.0.0.1, ::1, the host's name, the listen address and
``tls_names``; it is reused on restart — its SHA-256 fingerprint stays the one clients pinned —
and made anew, with the reason, when it is unreadable, its key is readable by others or does
not match, it expires within ``RENEW_BEFORE_DAYS``, or it lacks a name now asked for.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import ipaddress
import os
import socket
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import UnsupportedAlgorithm
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.asymmetric.types import PrivateKeyTypes
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from ecoswarm_common.durable import write_durably
from gcs.core.config import Settings

CERT_NAME = "cert.pem"
KEY_NAME = "key.pem"
KEY_MODE = 0o600
VALIDITY_DAYS = 365
RENEW_BEFORE_DAYS = 7  # a GCS started for a field week does not see its certificate expire
WILDCARD_HOSTS = frozenset({"", "0.0.0.0", "::"})


class TlsError(ValueError):
    """A certificate or key that cannot be served, or TLS options that do not go together;
    the message names the file or the options and why."""


@dataclass(frozen=True)
class TlsFiles:
    """What uvicorn serves and what clients can pin."""

    cert_path: Path
    key_path: Path
    fingerprint_sha256: str  # of the DER certificate, "AB:CD:…" (openssl x509 -fingerprint)
    not_after_utc: datetime
    self_signed: bool
    note: str  # how it came to be: given, made, reused, or made anew and why


def fingerprint_sha256(cert_der: bytes) -> str:
    return ":".join(f"{b:02X}" for b in hashlib.sha256(cert_der).digest())


def resolve_tls(settings: Settings) -> TlsFiles | None:
    """The TLS files the settings ask for (making the self-signed pair if needed), or None
    for plain HTTP."""
    cert, key = settings.tls_cert_file, settings.tls_key_file
    if settings.tls_self_signed and (cert or key):
        raise TlsError("--tls-self-signed and --tls-cert/--tls-key (tls_self_signed, "
                       "tls_cert_file, tls_key_file) are both given: choose one")
    if cert and not key:
        raise TlsError(f"--tls-cert {cert} needs --tls-key (tls_key_file): its private key")
    if key and not cert:
        raise TlsError(f"--tls-key {key} needs --tls-cert (tls_cert_file): its certificate")
    if settings.tls_self_signed:
        return ensure_self_signed(settings.tls_dir, server_names(settings.host,
                                                                 settings.tls_names))
    if cert and key:
        return load_given(cert, key)
    return None


def server_names(host: str, extra: list[str]) -> list[str]:
    """The names a self-signed certificate carries, in order, without repeats."""
    names = ["localhost", "127.0.0.1", "::1", socket.gethostname()]
    if host not in WILDCARD_HOSTS:
        names.append(host)
    return list(dict.fromkeys(_canonical(n) for n in [*names, *extra] if n.strip()))


def _canonical(name: str) -> str:
    try:
        return str(ipaddress.ip_address(name.strip()))
    except ValueError:
        return name.strip().lower()


def load_given(cert_path: Path, key_path: Path, now: datetime | None = None) -> TlsFiles:
    cert = _read_cert(cert_path, "--tls-cert")
    _check_key(_read_key(key_path, "--tls-key"), cert, key_path, cert_path)
    _check_dates(cert, cert_path, now or datetime.now(UTC), timedelta(0))
    return _files(cert, cert_path, key_path, self_signed=cert.issuer == cert.subject,
                  note="given")


def ensure_self_signed(tls_dir: Path, names: list[str], now: datetime | None = None,
                       valid_days: int = VALIDITY_DAYS) -> TlsFiles:
    """The pair in ``tls_dir``: reused when still good for ``names``, else made (anew)."""
    now = now or datetime.now(UTC)
    tls_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    cert_path, key_path = tls_dir / CERT_NAME, tls_dir / KEY_NAME
    with _locked(tls_dir):  # two GCSs sharing a state dir start at once: one pair, not two
        if not cert_path.exists() and not key_path.exists():
            return _make(cert_path, key_path, names, now, valid_days,
                         "made a new self-signed certificate")
        try:
            return _reuse(cert_path, key_path, names, now)
        except TlsError as exc:
            return _make(cert_path, key_path, names, now, valid_days,
                         f"made a new self-signed certificate ({exc}); clients that pinned "
                         "the old fingerprint must pin the new one")


def _reuse(cert_path: Path, key_path: Path, names: list[str], now: datetime) -> TlsFiles:
    cert = _read_cert(cert_path, "the kept certificate")
    try:
        mode = stat.S_IMODE(key_path.stat().st_mode)
    except OSError as exc:
        raise TlsError(f"the kept key {key_path}: {exc.strerror}") from exc
    if mode & 0o077:
        raise TlsError(f"the kept key {key_path} was readable by others (mode {mode:o})")
    _check_key(_read_key(key_path, "the kept key"), cert, key_path, cert_path)
    _check_dates(cert, cert_path, now, timedelta(days=RENEW_BEFORE_DAYS))
    missing = [n for n in names if n not in _san_names(cert)]
    if missing:
        raise TlsError(f"the kept certificate {cert_path} does not name {', '.join(missing)}")
    return _files(cert, cert_path, key_path, self_signed=True, note="reused")


def _make(cert_path: Path, key_path: Path, names: list[str], now: datetime, valid_days: int,
          note: str) -> TlsFiles:
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME,
                                            f"ecoswarm GCS {socket.gethostname()}"[:64])])
    cert = (x509.CertificateBuilder()
            .subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - timedelta(minutes=5))  # a client clock slightly behind
            .not_valid_after(now + timedelta(days=valid_days))
            .add_extension(x509.SubjectAlternativeName([_general_name(n) for n in names]),
                           critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, key_cert_sign=False,
                                         crl_sign=False, encipher_only=False,
                                         decipher_only=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]),
                           critical=False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    write_durably(key_path, key.private_bytes(serialization.Encoding.PEM,
                                             serialization.PrivateFormat.PKCS8,
                                             serialization.NoEncryption()), KEY_MODE)
    write_durably(cert_path, cert.public_bytes(serialization.Encoding.PEM), 0o644)
    return _files(cert, cert_path, key_path, self_signed=True, note=note)


def _files(cert: x509.Certificate, cert_path: Path, key_path: Path, *, self_signed: bool,
           note: str) -> TlsFiles:
    der = cert.public_bytes(serialization.Encoding.DER)
    return TlsFiles(cert_path, key_path, fingerprint_sha256(der), cert.not_valid_after_utc,
                    self_signed, note)


def _read(path: Path, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise TlsError(f"{what} {path}: {exc.strerror}") from exc


def _read_cert(path: Path, what: str) -> x509.Certificate:
    data = _read(path, what)
    try:
        return x509.load_pem_x509_certificates(data)[0]  # the leaf of a chain
    except ValueError as exc:
        raise TlsError(f"{what} {path}: not a PEM certificate") from exc


def _read_key(path: Path, what: str) -> PrivateKeyTypes:
    data = _read(path, what)
    try:
        return serialization.load_pem_private_key(data, password=None)
    except TypeError as exc:  # "Password was not given but private key is encrypted"
        raise TlsError(f"{what} {path}: the key is encrypted; give it unencrypted "
                       "(readable by the GCS's user only)") from exc
    except (ValueError, UnsupportedAlgorithm) as exc:
        raise TlsError(f"{what} {path}: not a PEM private key") from exc


def _check_key(key: PrivateKeyTypes, cert: x509.Certificate, key_path: Path,
               cert_path: Path) -> None:
    spki = (serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo)
    if key.public_key().public_bytes(*spki) != cert.public_key().public_bytes(*spki):
        raise TlsError(f"the key {key_path} does not belong to the certificate {cert_path}")


def _check_dates(cert: x509.Certificate, path: Path, now: datetime, margin: timedelta) -> None:
    if now < cert.not_valid_before_utc:
        raise TlsError(f"the certificate {path} is not valid before "
                       f"{cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC")
    if now + margin >= cert.not_valid_after_utc:
        verb = "expired" if now >= cert.not_valid_after_utc else "expires"
        raise TlsError(f"the certificate {path} {verb} on "
                       f"{cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC")


def _general_name(name: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(name))
    except ValueError:
        return x509.DNSName(name)


def _san_names(cert: x509.Certificate) -> set[str]:
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return set()
    return ({n.lower() for n in san.get_values_for_type(x509.DNSName)}
            | {str(ip) for ip in san.get_values_for_type(x509.IPAddress)})


@contextlib.contextmanager
def _locked(directory: Path) -> Iterator[None]:
    fd = os.open(directory / ".lock", os.O_WRONLY | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)
