"""Zenoh endpoints: loopback ones (nothing leaves this machine) and, for runs over several
hosts, network ones, which are refused without TLS unless the user says `--insecure`."""

import ipaddress
import re

from cpsnav.errors import InsecureEndpoint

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


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and `localhost`; a name is taken as leaving the machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_exposure(endpoints: list[str], insecure: bool, tls: bool = False) -> None:
    """Refuse (InsecureEndpoint, one line) a `tcp/` endpoint off loopback unless `insecure`,
    and a `tls/` endpoint unless `tls` (the session has TLS settings). ValueError for an
    endpoint that is no network endpoint."""
    for text in endpoints:
        proto, host, _ = parse_network_endpoint(text)
        if proto == "tls" and not tls:
            raise InsecureEndpoint(f"{text}: a tls/ endpoint needs TLS settings, which this "
                                   f"build cannot add yet; use tcp/ with --insecure")
        if proto == "tcp" and not is_loopback(host) and not insecure:
            raise InsecureEndpoint(f"{text} leaves this machine without TLS: refused (give "
                                   f"--insecure to allow plain TCP on a network you trust)")
