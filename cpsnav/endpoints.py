"""Loopback Zenoh endpoints: nothing leaves this machine."""

import re

_ENDPOINT = re.compile(r"^(tcp|udp)/127\.0\.0\.1:(\d{1,5})$")


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def check_endpoint(text: str, allow_port_zero: bool) -> str:
    """A loopback Zenoh endpoint 'tcp/127.0.0.1:PORT'; ValueError otherwise."""
    m = _ENDPOINT.match(text)
    low = 0 if allow_port_zero else 1
    if not m or not low <= int(m.group(2)) <= 65535:
        raise ValueError(f"expected 'tcp/127.0.0.1:PORT' with PORT in [{low}, 65535], got {text!r}")
    return text
