"""docker/compose.yaml: Fig. 20 over seven containers (a router, one agent per node, the
launcher with its recorder) hashes as an in-process run on the host.

Needs the router/agent commands (`cpsnav router`, `cpsnav agent`, `cpsnav run --connect`) and
Debian's docker-compose; without them it fails with the reason (never skips). The compose
project is taken down (containers and network removed) also when the run fails.
"""

import json
import os
import shutil
import subprocess
import sys

import pytest
from docker_image import FIG20, ROOT, image_fixture, run  # noqa: F401 - fixture `image`

from cpsnav import api

COMPOSE = ROOT / "docker" / "compose.yaml"


@pytest.fixture(scope="module")
def compose() -> list[str]:
    """The docker-compose command of a project of this module's own; its prerequisites are
    checked before the image is built (the test asks for this fixture first)."""
    if shutil.which("docker-compose") is None:
        pytest.fail("no `docker-compose`: install Debian's docker-compose")
    has_router = subprocess.run([sys.executable, "-m", "cpsnav.cli", "router", "--help"],
                                capture_output=True, check=False).returncode == 0
    if not has_router:
        pytest.fail("cpsnav has no `router` command: docker/compose.yaml needs the router "
                    "and agent commands")
    return ["docker-compose", "-p", f"cpsnavtest{os.getpid()}", "-f", str(COMPOSE)]


def test_fig20_over_compose_has_the_content_hash_of_the_host_in_process(compose, image,
                                                                        tmp_path):
    volume = tmp_path / "volume"
    volume.mkdir()
    env = {**os.environ, "CPSNAV_IMAGE": image, "CPSNAV_OUT": str(volume),
           "RUN_ID": f"compose-test-{os.getpid()}"}
    done = run([*compose, "run", "--rm", "launcher"],
               cleanup=[*compose, "down", "--remove-orphans", "--timeout", "10"], env=env)
    project = compose[2]
    left = subprocess.run(["docker", "ps", "-aq", "--filter",
                           f"label=com.docker.compose.project={project}"],
                          capture_output=True, text=True, check=True).stdout.split()
    assert not left, f"containers of {project} left after `down`: {left}"
    assert done.returncode == 0, done.stdout + done.stderr
    inside = json.loads((volume / "fig20" / "summary.json").read_text())
    assert (inside["status"], inside["mode"], inside["transport"]) == (
        "completed", "lockstep", "zenoh")
    assert (volume / "fig20" / "run.mcap").stat().st_size > 0

    host = api.run(api.load_scenario(ROOT / FIG20, run={"transport": "inproc"}),
                   tmp_path / "host")
    print(f"content_hash compose {inside['content_hash']}  host {host.content_hash}",
          file=sys.stderr)
    assert inside["content_hash"] == host.content_hash
