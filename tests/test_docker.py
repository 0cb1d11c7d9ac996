"""The image (docker/Dockerfile, built by docker/build.py) reproduces the host bit for bit.

Real Docker (tests/docker_image.py): the image is built on a debootstrap base when
python:3.11-slim cannot be pulled, from a host-built wheelhouse. Fig. 20 runs in full (30 s,
lockstep, one Zenoh process per node) in a container whose only network is its loopback,
run.mcap on a volume; its content hash must equal an in-process run's on the host.
"""

import json
import os
import sys

from docker_image import FIG20, ROOT, build, image_fixture, run  # noqa: F401 - fixture `image`

from cpsnav import api
from cpsnav.record.read import read_run

# Zenoh maps a 16 MiB segment per process; Docker's default /dev/shm (64 MiB) is enough for
# Fig. 20's seven (pages are taken as used) but leaves little room for bigger graphs
SHM_SIZE = "512m"


def test_the_image_has_the_hosts_python_minor_and_package_versions(image):
    inside = build.image_versions(image)
    assert inside["python"].rsplit(".", 1)[0] == build.python_minor(), inside
    host = {build.canonical(name): version
            for name, version in (pin.split("==") for pin in build.host_pins())}
    ours = {name: version for name, version in inside.items()
            if name not in ("python", "pip", "setuptools", "cpsnav")}
    assert {"numpy", "eclipse-zenoh", "cryptography"} <= set(ours), ours
    differ = {name: (version, host.get(name)) for name, version in ours.items()
              if host.get(name) != version}
    assert not differ, f"(image, host) versions differ: {differ}"


def test_fig20_in_a_container_has_the_content_hash_of_the_host_in_process(image, tmp_path):
    volume = tmp_path / "volume"
    volume.mkdir()
    name = f"cpsnav-test-{os.getpid()}"
    done = run(["docker", "run", "--rm", "--name", name, "--network", "none",
                "--shm-size", SHM_SIZE, "--user", f"{os.getuid()}:{os.getgid()}",
                "-v", f"{volume}:/out", image, "run", FIG20, "--out", "/out/fig20"],
               cleanup=["docker", "rm", "-f", name])
    assert done.returncode == 0, done.stdout + done.stderr
    inside = json.loads((volume / "fig20" / "summary.json").read_text())
    assert (inside["status"], inside["mode"], inside["transport"], inside["sim_time_s"]) == (
        "completed", "lockstep", "zenoh", 30.0)
    recording = read_run(volume / "fig20" / "run.mcap")
    assert recording.complete and recording.count > 0

    host = api.run(api.load_scenario(ROOT / FIG20, run={"transport": "inproc"}),
                   tmp_path / "host")
    print(f"content_hash container {inside['content_hash']}  host {host.content_hash}",
          file=sys.stderr)
    assert inside["content_hash"] == host.content_hash
