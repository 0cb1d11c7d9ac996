"""A certificate authority and one certificate per name, for Zenoh's mutual TLS.

`make_certs(folder, names, sans)` writes `ca.pem` and `ca.key` (the authority; the key stays
on the machine that signs, it is never needed by a session) and `<name>.pem` / `<name>.key`
for every name: ECDSA P-256, the name as the subject's common name (what an access-control
subject matches, `cert_common_names`) and as a DNS subject alternative name, with the extra
SANs of `sans[name]` (IP addresses or DNS names: the router's certificate needs the address
or host name its clients connect to, since they verify it). Keys are 0600, every file is
written atomically, and an existing authority is kept (new names are signed with it) unless
`overwrite`; an existing certificate is replaced only with `overwrite` too.
"""

import datetime
import ipaddress
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import NamedTuple

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from cpsnav.atomic import write_bytes_atomic
from cpsnav.errors import ConfigError

CA = "ca"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,62}$")  # a file name and a DNS label


class CertPaths(NamedTuple):
    """The certificate and private key files of one name in a certificate folder."""

    cert: Path
    key: Path


def cert_paths(folder: str | os.PathLike, name: str) -> CertPaths:
    folder = Path(folder)
    return CertPaths(folder / f"{name}.pem", folder / f"{name}.key")


def check_name(name: str) -> str:
    """A name fit for a file name, a common name and a DNS label; ConfigError otherwise."""
    if not _NAME.match(name) or name == CA:
        raise ConfigError(f"certificate name {name!r}: expected letters, digits, '_' or '-' "
                          f"(at most 63, not {CA!r})")
    return name


def _san(text: str) -> x509.GeneralName:
    """An IP address SAN if `text` is one, else a DNS name SAN."""
    try:
        return x509.IPAddress(ipaddress.ip_address(text))
    except ValueError:
        pass
    if not re.match(r"^[A-Za-z0-9*]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$", text):
        raise ConfigError(f"subject alternative name {text!r}: not an IP address or DNS name")
    return x509.DNSName(text)


def _write_key(path: Path, key: ec.EllipticCurvePrivateKey) -> None:
    """The key as unencrypted PKCS #8 PEM, mode 0600 from the start, written atomically."""
    write_bytes_atomic(path, key.private_bytes(serialization.Encoding.PEM,
                                               serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()), mode=0o600)


def _subject(name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])


def _builder(subject: x509.Name, issuer: x509.Name, public_key,
             days: int) -> x509.CertificateBuilder:
    now = datetime.datetime.now(datetime.UTC)
    return (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer)
            .public_key(public_key).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days)))


def _key_usage(ca: bool) -> x509.KeyUsage:
    """Signatures only; an authority's also signs certificates and revocation lists."""
    return x509.KeyUsage(digital_signature=True, key_cert_sign=ca, crl_sign=ca,
                         content_commitment=False, key_encipherment=False,
                         data_encipherment=False, key_agreement=False, encipher_only=False,
                         decipher_only=False)


def _write_pair(folder: Path, name: str, key, cert: x509.Certificate) -> None:
    """Write `name`'s key (0600) and certificate (PEM) into `folder`."""
    paths = cert_paths(folder, name)
    _write_key(paths.key, key)
    write_bytes_atomic(paths.cert, cert.public_bytes(serialization.Encoding.PEM))


def _new_ca(folder: Path, days: int) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "cpsnav deployment CA")])
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (_builder(name, name, key.public_key(), days)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(_key_usage(ca=True), critical=True)
            .add_extension(ski, critical=False)
            .sign(key, hashes.SHA256()))
    _write_pair(folder, CA, key, cert)
    return key, cert


def _load_ca(folder: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    paths = cert_paths(folder, CA)
    try:
        key = serialization.load_pem_private_key(paths.key.read_bytes(), None)
        cert = x509.load_pem_x509_certificate(paths.cert.read_bytes())
    except (OSError, ValueError) as e:
        raise ConfigError(f"{folder}: cannot read the authority ({CA}.pem, {CA}.key): {e}") from e
    return key, cert


def _sign(folder: Path, name: str, sans: Iterable[str], ca_key, ca_cert: x509.Certificate,
          days: int) -> None:
    key = ec.generate_private_key(ec.SECP256R1())
    names = [x509.DNSName(name), *(_san(s) for s in sans)]
    cert = (_builder(_subject(name), ca_cert.subject, key.public_key(), days)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_key_usage(ca=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.SubjectAlternativeName(list(dict.fromkeys(names))),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    _write_pair(folder, name, key, cert)


def make_certs(folder: str | os.PathLike, names: Iterable[str],
               sans: Mapping[str, Iterable[str]] | None = None, overwrite: bool = False,
               days: int = 365) -> list[Path]:
    """Write the authority (kept if it exists, unless `overwrite`) and a certificate and key
    per name into `folder` (created 0700); the files written. ConfigError, before anything
    is written, for a bad name or SAN, or a certificate that exists without `overwrite`."""
    folder = Path(folder)
    names = [check_name(n) for n in dict.fromkeys(names)]
    sans = {n: list(s) for n, s in (sans or {}).items()}
    if unknown := sorted(set(sans) - set(names)):
        raise ConfigError(f"subject alternative names for {unknown}, which get no certificate")
    for text in (s for values in sans.values() for s in values):
        _san(text)
    if not 1 <= days <= 3650:
        raise ConfigError(f"--days {days}: expected 1 to 3650")
    existing = [p for n in names for p in cert_paths(folder, n) if p.exists()]
    if existing and not overwrite:
        raise ConfigError(f"{existing[0]} exists: pass --overwrite to replace certificates")
    ca = cert_paths(folder, CA)
    if ca.key.exists() != ca.cert.exists() and not overwrite:
        raise ConfigError(f"{folder}: only one of {CA}.pem and {CA}.key exists: pass "
                          f"--overwrite to make a new authority")
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    if ca.key.exists() and ca.cert.exists() and not overwrite:
        ca_key, ca_cert = _load_ca(folder)
        written = []
    else:
        ca_key, ca_cert = _new_ca(folder, days)
        written = [ca.cert, ca.key]
    for name in names:
        _sign(folder, name, sans.get(name, ()), ca_key, ca_cert, days)
        written += cert_paths(folder, name)
    return written
