"""The image (docker/Dockerfile, built by docker/build.py) reproduces the host bit for bit.

Real Docker: the module builds the image, starting `dockerd` when no engine answers and
stopping it afterwards, on a debootstrap base when python:3.11-slim cannot be pulled, from a
host-built wheelhouse. Without docker.io (or debootstrap, when the base must be built) the
tests fail with the reason: they never skip. Fig. 20 runs in full (30 s, lockstep, one Zenoh
process per node) in a container whose only network is its loopback, run.mcap on a volume;
its content hash must equal an in-process run's on the host.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cpsnav import api
from cpsnav.record.read import read_run

ROOT = Path(__file__).resolve().parent.parent
FIG20 = "configs/paper/fig20_burst_loss.yaml"
IMAGE = "cpsnav"
RUN_TIMEOUT_S = 600
SHM_SIZE = "512m"  # Zenoh maps 16 MiB of /dev/shm per process; Docker's default is 64 MiB


def _load_build():
    spec = importlib.util.spec_from_file_location("cpsnav_docker_build",
                                                  ROOT / "docker" / "build.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


build = _load_build()


@pytest.fixture(scope="module")
def image():
    """The image, freshly built (cached steps reused); the engine it needed, stopped after
    when this module started it."""
    with build.engine_running():
        yield build.build_image(IMAGE)


def _docker_run(name: str, *args: str) -> subprocess.CompletedProcess:
    """`docker run --rm --name NAME ARGS`; the container is removed even on a timeout."""
    try:
        return subprocess.run(["docker", "run", "--rm", "--name", name, *args],
                              capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                              check=False)
    finally:
        subprocess.run(["docker", "rm", "-f", name], capture_output=True, check=False)


def test_the_image_has_the_hosts_python_minor_and_package_versions(image):
    inside = build.image_versions(image)
    assert inside["python"].rsplit(".", 1)[0] == build.python_minor(), inside
    host = dict(pin.lower().split("==") for pin in build.host_pins())
    ours = {name: version for name, version in inside.items()
            if name not in ("python", "pip", "setuptools", "cpsnav")}
    assert "numpy" in ours and "eclipse-zenoh" in ours, ours
    differ = {name: (version, host.get(name)) for name, version in ours.items()
              if host.get(name) != version}
    assert not differ, f"(image, host) versions differ: {differ}"


def test_fig20_in_a_container_has_the_content_hash_of_the_host_in_process(image, tmp_path):
    volume = tmp_path / "volume"
    volume.mkdir()
    done = _docker_run(f"cpsnav-test-{os.getpid()}", "--network", "none",
                       "--shm-size", SHM_SIZE, "--user", f"{os.getuid()}:{os.getgid()}",
                       "-v", f"{volume}:/out", image, "run", FIG20, "--out", "/out/fig20")
    assert done.returncode == 0, done.stdout + done.stderr
    inside = json.loads((volume / "fig20" / "summary.json").read_text())
    assert (inside["status"], inside["mode"], inside["transport"], inside["sim_time_s"]) == (
        "completed", "lockstep", "zenoh", 30.0)
    recording = read_run(volume / "fig20" / "run.mcap")
    assert recording.complete and recording.count > 0

    host = api.run(api.load_scenario(ROOT / FIG20, run={"transport": "inproc"}),
                   tmp_path / "host")
    print(f"content_hash container {inside['content_hash']}  host {host.content_hash}")
    assert inside["content_hash"] == host.content_hash
