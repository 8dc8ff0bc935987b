"""The signing key store shared by GCS, companion and SITL, and `ecoswarm keys`.

A directory with one file per vehicle, ``sysid<N>.key``: 64 hex digits (a 32-byte MAVLink 2
signing key), mode 0600, written atomically (temporary file, fsync, rename). Keys are named
by their fingerprint (first 8 hex of SHA-256 of the key); nothing here prints a key.

    ecoswarm keys new --dir D --sysid 1 2     # refuses to overwrite an existing key
    ecoswarm keys rotate --dir D --sysid 1    # a fresh key replaces the old one
    ecoswarm keys list --dir D                # sysid and fingerprint per key
    ecoswarm keys passphrase --dir D --sysid 1 < file   # key = SHA-256(passphrase), as
                                              # MAVProxy's `signing key PASSPHRASE`
"""

from __future__ import annotations

import argparse
import re
import secrets
import sys
from dataclasses import dataclass
from pathlib import Path

from ecoswarm_common.durable import write_durably
from ecoswarm_common.signing import SigningError, fingerprint, passphrase_key

KEY_FILE = re.compile(r"^sysid(\d{1,3})\.key$")
KEY_MODE = 0o600


class KeyStoreError(SigningError):
    """A key store or key file that cannot be used; the message names the file and why."""


@dataclass(frozen=True, slots=True)
class KeyInfo:
    """One stored key, by fingerprint only."""

    sysid: int
    fingerprint: str
    path: Path


def _check_sysid(sysid: int) -> int:
    if not 1 <= sysid <= 254:
        raise KeyStoreError(f"sysid {sysid}: outside 1..254")
    return sysid


class KeyStore:
    """The directory ``root`` of ``sysid<N>.key`` files."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def path(self, sysid: int) -> Path:
        return self.root / f"sysid{_check_sysid(sysid)}.key"

    def load(self, sysid: int) -> bytes | None:
        """The key of ``sysid``, None if it has none; KeyStoreError if its file is bad."""
        path = self.path(sysid)
        try:
            text = path.read_text().strip()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise KeyStoreError(f"{path}: cannot read: {exc.strerror}") from exc
        if not re.fullmatch(r"[0-9a-fA-F]{64}", text):
            raise KeyStoreError(f"{path}: expected 64 hex digits (a 32-byte key)")
        return bytes.fromhex(text)

    def load_all(self) -> dict[int, bytes]:
        """Every key in the store by sysid (an empty dict for an empty store)."""
        if not self.root.is_dir():
            raise KeyStoreError(f"{self.root}: no such key directory "
                                "(create one with `ecoswarm keys new --dir DIR --sysid N`)")
        keys = {}
        for entry in sorted(self.root.iterdir()):
            m = KEY_FILE.match(entry.name)
            if m and 1 <= int(m.group(1)) <= 254:
                key = self.load(int(m.group(1)))
                if key is not None:
                    keys[int(m.group(1))] = key
        return keys

    def list(self) -> list[KeyInfo]:
        return [KeyInfo(s, fingerprint(k), self.path(s)) for s, k in self.load_all().items()]

    def fingerprint(self, sysid: int) -> str | None:
        key = self.load(sysid)
        return None if key is None else fingerprint(key)

    def generate(self, sysid: int) -> str:
        """A new random key for ``sysid``; KeyStoreError if it already has one."""
        if self.path(sysid).exists():
            raise KeyStoreError(f"{self.path(sysid)}: exists (use rotate to replace it)")
        return self._write(sysid, secrets.token_bytes(32))

    def rotate(self, sysid: int) -> str:
        """Replace the key of ``sysid`` (or create it) with a new random one."""
        return self._write(sysid, secrets.token_bytes(32))

    def set_passphrase(self, sysid: int, passphrase: str) -> str:
        """Store SHA-256(passphrase) as the key of ``sysid`` (for MAVProxy users)."""
        if not passphrase.strip():
            raise KeyStoreError("empty passphrase")
        return self._write(sysid, passphrase_key(passphrase.strip()))

    def _write(self, sysid: int, key: bytes) -> str:
        self.root.mkdir(parents=True, exist_ok=True, mode=0o700)
        write_durably(self.path(sysid), (key.hex() + "\n").encode(), KEY_MODE)
        return fingerprint(key)


def ensure_keys(root: Path, sysids: list[int]) -> dict[int, str]:
    """Generate the keys that are missing; the fingerprint of each (for `ecoswarm demo`)."""
    store = KeyStore(root)
    return {s: store.fingerprint(s) or store.generate(s) for s in sysids}


# -- `ecoswarm keys` --------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ecoswarm keys", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="action", required=True)
    for name, text in (("new", "generate keys (never overwrites)"),
                       ("rotate", "replace keys with new ones"),
                       ("passphrase", "key = SHA-256 of a passphrase read from stdin"),
                       ("list", "sysid and fingerprint of every key")):
        s = sub.add_parser(name, help=text)
        s.add_argument("--dir", type=Path, required=True, help="the key directory")
        if name != "list":
            s.add_argument("--sysid", type=int, nargs="+", required=True, metavar="N")
    return p


def _read_passphrase() -> str:
    """From the terminal without echo, else the first line of stdin (never from argv)."""
    if sys.stdin.isatty():
        import getpass

        return getpass.getpass("passphrase: ")
    return sys.stdin.readline().rstrip("\n")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    store = KeyStore(args.dir)
    try:
        if args.action == "list":
            for info in store.list():
                print(f"sysid {info.sysid}: {info.fingerprint}")
            return 0
        passphrase = _read_passphrase() if args.action == "passphrase" else ""
        for sysid in args.sysid:
            if args.action == "passphrase":
                fp = store.set_passphrase(sysid, passphrase)
            else:
                fp = store.generate(sysid) if args.action == "new" else store.rotate(sysid)
            print(f"sysid {sysid}: {fp}  ({store.path(sysid)})")
    except (KeyStoreError, OSError) as exc:
        print(f"ecoswarm keys: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
