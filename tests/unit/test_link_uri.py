"""One link URI grammar and one LinkError for the four link layers (SITL ports, companion
transports, GCS links, fault proxy)."""

from __future__ import annotations

import socket

import pytest

from companion.link import open_transport
from ecoswarm.faultproxy import FaultProxy
from ecoswarm_common.link_uri import LinkError, LinkUri, parse_host_port, parse_link_uri
from firmware_sitl.transport import open_port
from gcs.telemetry.link import MavLink

pytestmark = pytest.mark.unit
ALL = ("tcp", "tcpout", "udp", "udpout", "udpin", "serial", "loop")


@pytest.mark.parametrize(("uri", "parsed"), [
    ("tcp:127.0.0.1:5760", LinkUri("tcp", "127.0.0.1", 5760)),
    ("tcpout:localhost:0", LinkUri("tcpout", "localhost", 0)),
    ("udp::14550", LinkUri("udp", "127.0.0.1", 14550)),
    ("udpin:0.0.0.0:14550", LinkUri("udpin", "0.0.0.0", 14550)),
    ("serial:/dev/ttyUSB0:921600", LinkUri("serial", device="/dev/ttyUSB0", baud=921600)),
    ("serial:/dev/ttyACM0", LinkUri("serial", device="/dev/ttyACM0")),
    ("loop:veh1", LinkUri("loop", device="veh1")),
])
def test_the_grammar(uri: str, parsed: LinkUri) -> None:
    assert parse_link_uri(uri, ALL) == parsed


@pytest.mark.parametrize(("uri", "words"), [
    ("nonsense", "expected SCHEME:ADDRESS"), ("ftp:x", "unknown scheme 'ftp'"),
    ("tcp:127.0.0.1", "expected HOST:PORT"), ("udp:host:notaport", "expected HOST:PORT"),
    ("udpin:host:70000", "expected HOST:PORT"),
])
def test_bad_uris_name_themselves(uri: str, words: str) -> None:
    with pytest.raises(LinkError, match=words) as caught:
        parse_link_uri(uri, ALL)
    assert uri in str(caught.value)


def test_a_layer_opens_only_its_schemes() -> None:
    with pytest.raises(LinkError, match="unknown scheme 'loop'"):
        parse_link_uri("loop:x", ("tcp", "udpin"))
    with pytest.raises(LinkError, match="--target 'x'"):
        parse_host_port("x", "--target 'x'")


@pytest.mark.parametrize("uri", ["nonsense", "tcp:127.0.0.1", "udpin:h:port", "ftp:h:1"])
def test_every_layer_raises_the_one_link_error(uri: str) -> None:
    for open_link in (open_port, open_transport,
                      lambda u: MavLink(u, 255, 190, lambda *_: None)):
        with pytest.raises(LinkError):
            open_link(uri)


def test_every_listener_reports_a_taken_port_alike() -> None:
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    udp_busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp_busy.bind(("127.0.0.1", 0))
    host, port = busy.getsockname()
    udp_port = udp_busy.getsockname()[1]
    try:
        attempts = [(lambda: open_port(f"tcp:{host}:{port}"), f"tcp:{host}:{port}"),
                    (lambda: FaultProxy.tcp((host, 1), listen=(host, port)), f"tcp:{host}:{port}"),
                    (lambda: FaultProxy.udp((host, 1), listen=(host, udp_port)),
                     f"udp:{host}:{udp_port}")]
        for attempt, uri in attempts:
            with pytest.raises(LinkError, match=f"{uri}: cannot listen"):
                attempt()
    finally:
        busy.close()
        udp_busy.close()
