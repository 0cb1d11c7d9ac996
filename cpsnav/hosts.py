"""How a run over several hosts is joined (cpsnav.Hosts): the launcher's side of a scenario's
`deployment:` section (cpsnav.launch)."""

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Hosts:
    """How a run over several hosts (a scenario with a deployment) is joined: the router's
    endpoint (None: the deployment's), the run id every process of the run is given (None: a
    new one), the credentials file every session presents (None: none), whether plain TCP
    off loopback is allowed, and the certificate folder (`cpsnav certs DIR`) whose
    `launcher` certificate the hub and the recorder and whose node certificates the local
    agents present in mutual TLS (None: no TLS; a tls/ router needs it)."""

    connect: str | None = None
    run_id: str | None = None
    auth: Path | None = None
    insecure: bool = False
    certs: Path | None = None
