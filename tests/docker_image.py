"""The Docker tests' shared parts: docker/build.py loaded by its path, and the `image` fixture
(import `image_fixture`).

The fixture builds the image (cached steps reused), starting `dockerd` when no engine
answers and stopping it after the module; when Docker cannot be started it raises the
reason, so the tests fail: they never skip.
"""

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FIG20 = "configs/paper/fig20_burst_loss.yaml"
IMAGE = os.environ.get("CPSNAV_IMAGE", "cpsnav")  # the tag the tests build
RUN_TIMEOUT_S = 600


def _load_build():
    spec = importlib.util.spec_from_file_location("cpsnav_docker_build",
                                                  ROOT / "docker" / "build.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


build = _load_build()


def docker_marks() -> dict[str, object]:
    """What a dockerd can leave in the host's network after it stops: bridges (docker0,
    br-*), iptables rules of its chains, forwarding."""
    iptables = shutil.which("iptables")
    rules = [line for table in ("filter", "nat") if iptables
             for line in subprocess.run([iptables, "-t", table, "-S"], capture_output=True,
                                        text=True, check=False).stdout.splitlines()
             if "DOCKER" in line or line.startswith("-P FORWARD")]
    return {"links": sorted(n for n in os.listdir("/sys/class/net")
                            if n == "docker0" or n.startswith("br-")),
            "iptables": rules,
            "ip_forward": Path("/proc/sys/net/ipv4/ip_forward").read_text().strip()}


@pytest.fixture(scope="module", name="image")
def image_fixture():
    """The image's tag, freshly built; the engine it needed, stopped after the module when the
    module started it, and then the host's network as it was before."""
    before = docker_marks()
    with build.engine_running() as engine:
        yield build.build_image(IMAGE)
    if engine.started_here:
        assert docker_marks() == before, "the dockerd started here changed the host's network"


def run(argv: list[str], cleanup: list[str], **kwargs) -> subprocess.CompletedProcess:
    """`argv` (output captured, RUN_TIMEOUT_S); then `cleanup`, also on a timeout."""
    try:
        return subprocess.run(argv, capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
                              check=False, **kwargs)
    finally:
        subprocess.run(cleanup, capture_output=True, check=False, **kwargs)
