"""Hosts for multi-host tests: Linux network namespaces on one LAN, made and always removed.

`lan(hosts)` makes one namespace per host name, `cpsnav-mh<pid>-<host>`: the first is the
hub, with a bridge; each other one has a veth pair whose far end is on that bridge. Addresses
(10.77.0.0/24, the hub .1, the others .2, .3, ...) exist only inside the namespaces, and
nothing is made in the caller's namespace (both veth ends are created inside namespaces).
On the way out, also when the body fails, every process still in the namespaces is killed
and the namespaces are deleted (which deletes their veths and bridge). Namespaces of an
earlier test process that crashed (its pid in the name is gone) are removed first.
Needs root and iproute2's `ip`: `require()` fails loudly naming what is missing.
"""

import os
import re
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager

PREFIX = "cpsnav-mh"
SUBNET = "10.77.0"
_NAME = re.compile(rf"^{PREFIX}(\d+)-\w+$")


def require() -> None:
    """AssertionError with the reason unless this process is root and has `ip` with netns."""
    problems = []
    if os.geteuid() != 0:
        problems.append(f"not root (euid {os.geteuid()}): network namespaces need root")
    if shutil.which("ip") is None:
        problems.append("no `ip` (iproute2) on PATH")
    assert not problems, "multi-host test cannot run: " + "; ".join(problems)


def ip(*args: str) -> str:
    """Run `ip ARGS`; its stdout. AssertionError with its stderr if it fails."""
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, f"ip {' '.join(args)}: {done.stderr.strip()}"
    return done.stdout


def namespaces() -> list[str]:
    """Every namespace of this kind on the machine (any test process's)."""
    return [line.split()[0] for line in ip("netns", "list").splitlines()
            if line.startswith(PREFIX)]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove(name: str) -> None:
    """Kill every process left in namespace `name` (started in it by a test), delete it."""
    for _ in range(50):
        pids = [int(p) for p in ip("netns", "pids", name).split()]
        if not pids:
            break
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)
    ip("netns", "delete", name)


def remove_leftovers() -> list[str]:
    """Remove the namespaces of earlier test processes that are gone; their names."""
    gone = [n for n in namespaces()
            if (m := _NAME.match(n)) and not _pid_alive(int(m.group(1)))]
    for name in gone:
        remove(name)
    return gone


def address(index: int) -> str:
    """The address of the index-th host (0: the hub)."""
    return f"{SUBNET}.{index + 1}"


@contextmanager
def lan(hosts: list[str]) -> Iterator[dict[str, str]]:
    """Namespaces for `hosts` (the first is the hub) on one bridged LAN: {host: namespace}."""
    require()
    remove_leftovers()
    names = {h: f"{PREFIX}{os.getpid()}-{h}" for h in hosts}
    made: list[str] = []
    try:
        for ns in names.values():
            ip("netns", "add", ns)
            made.append(ns)
            ip("-n", ns, "link", "set", "lo", "up")
        hub = names[hosts[0]]
        ip("-n", hub, "link", "add", "br0", "type", "bridge")
        ip("-n", hub, "addr", "add", f"{address(0)}/24", "dev", "br0")
        ip("-n", hub, "link", "set", "br0", "up")
        for i, host in enumerate(hosts[1:], start=1):
            ns, far = names[host], f"v{i}"
            ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", far,
               "netns", hub)
            ip("-n", hub, "link", "set", far, "master", "br0")
            ip("-n", hub, "link", "set", far, "up")
            ip("-n", ns, "addr", "add", f"{address(i)}/24", "dev", "eth0")
            ip("-n", ns, "link", "set", "eth0", "up")
        yield names
    finally:
        errors = []
        for ns in reversed(made):
            try:
                remove(ns)
            except AssertionError as e:
                errors.append(str(e))
        assert not errors, "; ".join(errors)
