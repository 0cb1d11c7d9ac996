"""Zenoh mutual TLS from a certificate folder (cpsnav.deploy.certs), the access-control
policy on a router's config, and the rule for links that leave loopback.

- `tls_settings(cert_dir, name)`: the `transport/link/tls/*` settings of a session that
  presents `<name>.pem` on its listeners and its connections, trusts only `ca.pem`, demands
  a certificate of the same authority from the other side (`enable_mtls`) and checks the
  router's name or address against its certificate's SANs (`verify_name_on_connect`).
  They apply to `tls/` endpoints only: a `tcp/` link of the same session stays plain.
- `apply_acl(config, policy)`: a router's access control (a `cpsnav deploy acl` file).
The whole configs are cpsnav.zenoh_session's (`session_config`, `client_config`,
`router_config`). Agents are Zenoh clients: everything they send and receive passes the
router, so its access control sees all of it (peers would link to each other directly).
Certificate names: a node's is its name, the launcher's hub and recorder share LAUNCHER,
the router's is ROUTER.
- `check_secure(endpoints, tls, insecure)`: a non-loopback `tcp/` or `udp/` endpoint (or any
  other plain link) is refused unless `insecure`; a `tls/` or `quic/` one needs certificates.
"""

import ipaddress
import json
import os
from collections.abc import Iterable
from pathlib import Path

import zenoh

from cpsnav.errors import ConfigError

LAUNCHER = "launcher"  # the certificate of the launcher's hub and its recorder
ROUTER = "router"  # the router's certificate
SECURE_PROTOCOLS = ("tls", "quic")  # links Zenoh encrypts with transport/link/tls/*
LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe")  # never leave the host


def _files(cert_dir: str | os.PathLike, name: str) -> dict[str, Path]:
    folder = Path(cert_dir)
    files = {"ca": folder / "ca.pem", "cert": folder / f"{name}.pem", "key": folder / f"{name}.key"}
    for path in files.values():
        if not path.is_file():
            raise ConfigError(f"--certs {cert_dir}: no {path.name} (make it with "
                              f"`cpsnav certs {cert_dir} --names {name}`)")
    return files


def tls_settings(cert_dir: str | os.PathLike, name: str,
                 verify_name: bool = True) -> list[tuple[str, str]]:
    """(config key, JSON5 value) pairs: mutual TLS as `name` of the folder's authority;
    ConfigError if a file is missing."""
    f = _files(cert_dir, name)
    values = {"root_ca_certificate": f["ca"], "listen_certificate": f["cert"],
              "listen_private_key": f["key"], "connect_certificate": f["cert"],
              "connect_private_key": f["key"], "enable_mtls": True,
              "verify_name_on_connect": verify_name, "close_link_on_expiration": True}
    return [(f"transport/link/tls/{k}", json.dumps(str(v) if isinstance(v, Path) else v))
            for k, v in values.items()]


def apply_tls(config: zenoh.Config, cert_dir: str | os.PathLike, name: str,
              verify_name: bool = True) -> zenoh.Config:
    """Insert `tls_settings` into `config`; returns it."""
    for key, value in tls_settings(cert_dir, name, verify_name):
        config.insert_json5(key, value)
    return config


def load_policy(path: str | os.PathLike) -> dict:
    """The `access_control` object of a policy file written by `cpsnav deploy acl` (a JSON
    file `{"access_control": {...}}`, itself a valid Zenoh config); ConfigError if not."""
    try:
        policy = json.loads(Path(path).read_text())["access_control"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(f"{path}: not an access-control policy file: {e!r}") from e
    if not isinstance(policy, dict) or policy.get("enabled") is not True:
        raise ConfigError(f"{path}: access_control is not an enabled policy")
    return policy


def apply_acl(config: zenoh.Config, policy: dict | str | os.PathLike) -> zenoh.Config:
    """Insert the access-control `policy` (the object, or a policy file) into `config`."""
    if not isinstance(policy, dict):
        policy = load_policy(policy)
    config.insert_json5("access_control", json.dumps(policy))
    return config


def _split(endpoint: str) -> tuple[str, str]:
    """(protocol, host) of a Zenoh endpoint `proto/host:port[?meta][#config]`."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or not proto:
        raise ConfigError(f"endpoint {endpoint!r}: expected PROTOCOL/ADDRESS, e.g. "
                          f"tls/192.168.1.10:7447")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    host = address.rpartition(":")[0] if ":" in address else address
    return proto, host.removeprefix("[").removesuffix("]")


def is_loopback(endpoint: str) -> bool:
    """True if the endpoint stays on this host: 127.0.0.0/8, ::1, localhost, a unix socket."""
    proto, host = _split(endpoint)
    if proto in LOCAL_PROTOCOLS:
        return True
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may be anywhere


def check_secure(endpoints: Iterable[str], tls: bool, insecure: bool) -> None:
    """Refuse (ConfigError, one line) a plain link off loopback unless `insecure`, and a
    `tls/` or `quic/` endpoint without certificates (`tls` False)."""
    for ep in endpoints:
        proto = _split(ep)[0]
        if proto in SECURE_PROTOCOLS:
            if not tls:
                raise ConfigError(f"endpoint {ep}: {proto} needs certificates (--certs DIR, "
                                  f"made by `cpsnav certs DIR`)")
        elif not is_loopback(ep) and not insecure:
            host = ep.partition("/")[2]
            raise ConfigError(f"endpoint {ep}: refusing a plain {proto} link off loopback; "
                              f"use tls/{host} with --certs DIR, or pass --insecure")
