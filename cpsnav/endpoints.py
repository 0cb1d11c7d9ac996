"""Zenoh endpoints: loopback ones (nothing leaves this machine) and, for runs over several
hosts, the form of a router's (whether a link may leave loopback is
cpsnav.deploy.tls.check_secure's rule)."""

import re

_ENDPOINT = re.compile(r"^(tcp|udp)/127\.0\.0\.1:(\d{1,5})$")
# `proto/host:port`: an IPv4 address, a [bracketed] IPv6 address or a DNS name
_NETWORK = re.compile(r"^(tcp|tls)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]{0,252})):"
                      r"(\d{1,5})$")
NETWORK_FORM = "'tcp/HOST:PORT' or 'tls/HOST:PORT'"


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def check_endpoint(text: str, allow_port_zero: bool) -> str:
    """A loopback Zenoh endpoint 'tcp/127.0.0.1:PORT'; ValueError otherwise."""
    m = _ENDPOINT.match(text)
    low = 0 if allow_port_zero else 1
    if not m or not low <= int(m.group(2)) <= 65535:
        raise ValueError(f"expected 'tcp/127.0.0.1:PORT' with PORT in [{low}, 65535], got {text!r}")
    return text


def parse_network_endpoint(text: str) -> tuple[str, str, int]:
    """(protocol, host, port) of an endpoint `tcp/HOST:PORT` or `tls/HOST:PORT` (PORT 1 to
    65535; an IPv6 host in brackets); ValueError otherwise."""
    m = _NETWORK.match(text)
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ValueError(f"expected {NETWORK_FORM} with PORT in [1, 65535], got {text!r}")
    return m.group(1), m.group(2).strip("[]"), int(m.group(3))
