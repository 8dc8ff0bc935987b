"""The link URI grammar of every MAVLink link layer, and the one error they raise.

    tcp:HOST:PORT            TCP: the SITL serves (PORT 0: any free port), clients connect
    tcpout:HOST:PORT         TCP, connecting out (the companion's spelling, as MAVProxy's)
    udp:HOST:PORT            UDP to HOST:PORT (``udpout:`` is the same); replies are read
    udpin:HOST:PORT          UDP, listening; replies go to the peers heard
    serial:DEVICE[:BAUD]     a serial device (no BAUD: the layer's default)
    loop:NAME                an in-memory pipe (the SITL's, for tests)

An empty HOST is 127.0.0.1. Which schemes a layer opens, and how (polled ports, reader
threads, asyncio tasks), is the layer's: it names them when it parses.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

HOST_PORT_SCHEMES = ("tcp", "tcpout", "udp", "udpout", "udpin")
DEFAULT_HOST = "127.0.0.1"


class LinkError(OSError):
    """A link URI or address that cannot be parsed or opened; the message names it."""


@dataclass(frozen=True, slots=True)
class LinkUri:
    """A parsed link URI. ``scheme`` as written (``udpout`` stays ``udpout``)."""

    scheme: str
    host: str = ""  # tcp, tcpout, udp, udpout, udpin
    port: int = 0
    device: str = ""  # serial: the device path; loop: the pipe's name
    baud: int | None = None  # serial; None: not given

    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port


def parse_host_port(text: str, what: str) -> tuple[str, int]:
    """``HOST:PORT`` (``:PORT`` for 127.0.0.1) as a tuple; LinkError naming ``what``."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or int(port) > 65535:
        raise LinkError(f"{what}: expected HOST:PORT")
    return host or DEFAULT_HOST, int(port)


def parse_link_uri(uri: str, schemes: Collection[str]) -> LinkUri:
    """Parse ``uri`` (module docstring) for a layer that opens ``schemes``; LinkError if it
    is malformed or names a scheme the layer does not open."""
    scheme, sep, rest = uri.partition(":")
    known = ", ".join(f"{s}:" for s in schemes)
    if not sep:
        raise LinkError(f"{uri!r}: expected SCHEME:ADDRESS ({known})")
    if scheme not in schemes:
        raise LinkError(f"{uri!r}: unknown scheme {scheme!r} ({known})")
    if scheme in HOST_PORT_SCHEMES:
        host, port = parse_host_port(rest, uri)
        return LinkUri(scheme, host, port)
    if scheme == "serial":
        device, sep, baud = rest.rpartition(":")
        if not sep or not baud.isdigit():
            return LinkUri(scheme, device=rest)
        return LinkUri(scheme, device=device, baud=int(baud))
    if scheme == "loop":
        return LinkUri(scheme, device=rest)
    raise LinkError(f"{uri!r}: scheme {scheme!r} is not in the link grammar")
