"""A link's listening socket, set up one way for every layer that listens (the SITL's TCP and
UDP ports, the companion's ``udpin:``, the fault proxy)."""

from __future__ import annotations

import socket

from ecoswarm_common.link_uri import LinkError

LISTEN_BACKLOG = 8


def listening_socket(uri: str, host: str, port: int, *, stream: bool,
                     reuse_address: bool = True, blocking: bool = False) -> socket.socket:
    """An IPv4 socket bound to ``host:port``, listening if ``stream`` (TCP), else UDP;
    ``LinkError("URI: cannot listen: why")`` when the address cannot be had."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM if stream else socket.SOCK_DGRAM)
    if reuse_address:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        if stream:
            sock.listen(LISTEN_BACKLOG)
    except OSError as exc:
        sock.close()
        raise LinkError(f"{uri}: cannot listen: {exc.strerror or exc}") from exc
    sock.setblocking(blocking)
    return sock
