"""Build the cpsnav image, offline when needed: `python docker/build.py [--base IMAGE]`.

Run it with the project's interpreter (`.venv/bin/python`): the image's Python packages are
pinned to the versions that interpreter has (`pip freeze`), so a lockstep run in a container
hashes as it does on the host. Steps, each reused when its inputs did not change (under
`.cache/docker/`, which git ignores):

1. an engine: `docker version` answers, or `dockerd` is started in the background (log in
   `.cache/docker/dockerd.log`) and stopped again when the build ends (`--keep-engine`
   leaves it running);
2. a base image: BASE (default python:3.11-slim) if the engine has it or can pull it;
   otherwise (or with `--base debootstrap`) a Debian bookworm root file system made by
   `debootstrap` and `docker import`ed, its tarball kept in the cache;
3. a wheelhouse: `pip wheel` of cpsnav's dependencies on the host, constrained to the host's
   versions (pip inside a container cannot verify the package index's certificate here);
4. `docker build -f docker/Dockerfile --build-arg BASE=... --build-arg WHEELHOUSE=...`.

Standard library only: the test (tests/test_docker.py) imports this file by its path.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / ".cache" / "docker"
WHEELHOUSE = CACHE / "wheelhouse"  # the one path .dockerignore lets into the build context
NO_WHEELS = "docker/no-wheels"  # the Dockerfile's default WHEELHOUSE: install online
DEFAULT_BASE = "python:3.11-slim"
DEBOOTSTRAP = "debootstrap"  # --base value that skips the pull
DEFAULT_IMAGE = "cpsnav"
SUITE = "bookworm"  # the host's Debian: the same CPython minor and the same libm
BASE_PACKAGES = ("python3", "python3-venv")
IMAGE_EXTRAS = ("deploy",)  # `cpsnav certs` in a container too (the Dockerfile's [deploy])
DEPS_STAGE = "deps"  # the Dockerfile's first stage, tagged IMAGE-deps to keep its cache
BUILD_LABEL = "org.cpsnav.build=1"  # on both stages: prune only our superseded builds
PULL_TIMEOUT_S = 60.0
# A dockerd started here changes nothing in the host's network: no iptables rules, no
# forwarding, no docker0 (its FORWARD policy DROP and ip_forward=1 would outlive it). Its
# containers get --network none or a user-defined (compose) network; nothing needs more.
DOCKERD_FLAGS = ("--iptables=false", "--ip-forward=false", "--bridge=none")
ENGINE_START_TIMEOUT_S = 60.0
ENGINE_STOP_TIMEOUT_S = 30.0


class BuildError(RuntimeError):
    """A step of the build failed; the message says which and why."""


def log(line: str) -> None:
    print(f"[docker/build] {line}", file=sys.stderr, flush=True)


def docker(*args: str, timeout: float | None = None, check: bool = True,
           env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """`docker ARGS` (with `env` added to the environment), output captured; BuildError with
    its output when it fails and `check`."""
    try:
        done = subprocess.run(["docker", *args], text=True, timeout=timeout,
                              capture_output=True, check=False,
                              env=None if env is None else {**os.environ, **env})
    except FileNotFoundError as e:
        raise BuildError("no `docker` command: install Debian's docker.io "
                         "(apt-get install docker.io)") from e
    except subprocess.TimeoutExpired as e:
        raise BuildError(f"docker {' '.join(args)}: no answer within {timeout} s") from e
    if check and done.returncode != 0:
        out = ((done.stdout or "") + (done.stderr or "")).strip()
        raise BuildError(f"docker {' '.join(args)} exited {done.returncode}: {out[-3000:]}")
    return done


# --- the engine --------------------------------------------------------------------------------


@dataclass
class Engine:
    """A docker engine that answers; `process` is the dockerd this build started, if any."""

    process: subprocess.Popen | None = None

    @property
    def started_here(self) -> bool:
        return self.process is not None

    def stop(self) -> None:
        """Stop the dockerd started here (SIGTERM, then SIGKILL after a timeout); a no-op for an
        engine that was already running."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(ENGINE_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        log(f"stopped the dockerd started here (pid {self.process.pid})")


def engine_answers() -> bool:
    try:
        return docker("version", "--format", "{{.Server.Version}}", timeout=20,
                      check=False).returncode == 0
    except BuildError:
        return False


def ensure_engine() -> Engine:
    """An engine that answers: the running one, or a dockerd started now (BuildError with the
    reason and the log's tail if it cannot be started)."""
    if engine_answers():
        return Engine()
    dockerd = shutil.which("dockerd")
    if dockerd is None:
        raise BuildError("no docker engine answers and there is no `dockerd` to start: "
                         "install Debian's docker.io (apt-get install docker.io)")
    CACHE.mkdir(parents=True, exist_ok=True)
    log_path = CACHE / "dockerd.log"
    with open(log_path, "ab") as log_file:
        process = subprocess.Popen([dockerd, *DOCKERD_FLAGS], stdout=log_file,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
    engine = Engine(process)
    deadline = time.monotonic() + ENGINE_START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            break
        if engine_answers():
            log(f"started dockerd (pid {process.pid}, log {log_path})")
            return engine
        time.sleep(0.5)
    engine.stop()
    tail = log_path.read_text(errors="replace").splitlines()[-15:]
    raise BuildError(f"dockerd did not answer within {ENGINE_START_TIMEOUT_S:.0f} s "
                     f"(exit status {process.returncode}); {log_path} ends:\n"
                     + "\n".join(tail))


@contextlib.contextmanager
def engine_running(keep: bool = False) -> Iterator[Engine]:
    """An engine for the block; the dockerd started for it is stopped after it unless `keep`."""
    engine = ensure_engine()
    try:
        yield engine
    finally:
        if keep and engine.started_here:
            log(f"dockerd keeps running (pid {engine.process.pid}); stop it with "
                f"kill {engine.process.pid}")
        else:
            engine.stop()


def image_exists(name: str) -> bool:
    return docker("image", "inspect", name, timeout=30, check=False).returncode == 0


# --- the base image ----------------------------------------------------------------------------


def python_minor() -> str:
    """This interpreter's CPython minor, e.g. 3.11: the image must have the same."""
    return f"{sys.version_info.major}.{sys.version_info.minor}"


def _key(*parts: str) -> str:
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:16]


def debootstrap_base() -> str:
    """A bookworm image with Python 3, `docker import`ed from a root file system that
    debootstrap made (its tarball is cached; the image is reused while the engine has it)."""
    mirror = os.environ.get("CPSNAV_DEBIAN_MIRROR", "")  # empty: debootstrap's default
    key = _key(SUITE, "minbase", ",".join(BASE_PACKAGES), mirror)
    name = f"cpsnav-base:{SUITE}-{key}"
    if image_exists(name):
        log(f"base image {name}: in the engine")
        return name
    tarball = CACHE / f"rootfs-{SUITE}-{key}.tar"
    if not tarball.exists():
        _debootstrap_tarball(tarball, mirror)
    log(f"base image {name}: docker import {tarball.name}")
    docker("import", str(tarball), name, timeout=600)
    return name


def _debootstrap_tarball(tarball: Path, mirror: str) -> None:
    if shutil.which("debootstrap") is None:
        raise BuildError("BASE cannot be pulled and there is no `debootstrap` to build one: "
                         "install it (apt-get install debootstrap)")
    tarball.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    log(f"debootstrap {SUITE} (minbase, {', '.join(BASE_PACKAGES)}): takes minutes")
    with tempfile.TemporaryDirectory(dir=CACHE, prefix="rootfs-") as tmp:
        rootfs = Path(tmp) / "rootfs"
        command = ["debootstrap", "--variant=minbase", f"--include={','.join(BASE_PACKAGES)}",
                   SUITE, str(rootfs), *([mirror] if mirror else [])]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise BuildError(f"debootstrap exited {done.returncode}: "
                             f"{(done.stdout + done.stderr)[-2000:]}")
        for cached in (rootfs / "var/cache/apt/archives").glob("*.deb"):
            cached.unlink()  # the downloaded packages, already unpacked
        partial = Path(tmp) / "rootfs.tar"
        subprocess.run(["tar", "-C", str(rootfs), "--numeric-owner", "-cf", str(partial), "."],
                       check=True)
        os.replace(partial, tarball)
    log(f"rootfs {tarball.name}: {tarball.stat().st_size / 1e6:.0f} MB in "
        f"{time.monotonic() - start:.0f} s")


def base_image(base: str) -> str:
    """`base` if the engine has it or pulls it; a debootstrap image otherwise."""
    if base == DEBOOTSTRAP:
        return debootstrap_base()
    if image_exists(base):
        log(f"base image {base}: in the engine")
        return base
    try:
        docker("pull", base, timeout=PULL_TIMEOUT_S)
        return base
    except BuildError as e:
        log(f"cannot pull {base} ({str(e).splitlines()[-1][-200:]}): building a "
            f"debootstrap base instead")
    return debootstrap_base()


# --- the wheelhouse ----------------------------------------------------------------------------


def canonical(name: str) -> str:
    """A distribution's name as PEP 503 compares them: PyYAML, pydantic_core -> pyyaml,
    pydantic-core."""
    return re.sub(r"[-_.]+", "-", name).lower()


def host_pins() -> list[str]:
    """`name==version` of every distribution this interpreter has (cpsnav itself left out)."""
    done = subprocess.run([sys.executable, "-m", "pip", "freeze", "--exclude-editable"],
                          capture_output=True, text=True, check=True)
    return sorted(line for line in done.stdout.splitlines()
                  if "==" in line and not line.startswith(("#", "-", "cpsnav==")))


def dependencies() -> list[str]:
    """cpsnav's run-time requirements (pyproject.toml), those of the IMAGE_EXTRAS and its
    build backend."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    extras = pyproject["project"]["optional-dependencies"]
    return [*pyproject["project"]["dependencies"],
            *(req for extra in IMAGE_EXTRAS for req in extras[extra]),
            *pyproject["build-system"]["requires"]]


def wheelhouse() -> Path:
    """WHEELHOUSE holding wheels of cpsnav's dependencies at the host's versions (rebuilt when
    the pins, the requirements or the Python minor change)."""
    pins, requirements = host_pins(), dependencies()
    key = _key(python_minor(), *pins, "|", *requirements)
    if (WHEELHOUSE / "KEY").is_file() and (WHEELHOUSE / "KEY").read_text().strip() == key:
        log(f"wheelhouse {WHEELHOUSE.relative_to(ROOT)}: up to date")
        return WHEELHOUSE
    start = time.monotonic()
    log(f"wheelhouse: pip wheel of {len(requirements)} requirements at the host's versions")
    CACHE.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(dir=CACHE, prefix="wheelhouse-"))
    try:
        (partial / "constraints.txt").write_text("\n".join(pins) + "\n")
        done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "-w",
                               str(partial), "-c", str(partial / "constraints.txt"),
                               *requirements], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise BuildError(f"pip wheel exited {done.returncode}: {done.stderr[-2000:]}")
        (partial / "KEY").write_text(key + "\n")
        shutil.rmtree(WHEELHOUSE, ignore_errors=True)
        os.replace(partial, WHEELHOUSE)
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    count = len(list(WHEELHOUSE.glob("*.whl")))
    log(f"wheelhouse: {count} wheels in {time.monotonic() - start:.0f} s")
    return WHEELHOUSE


# --- the image ---------------------------------------------------------------------------------


def build_image(image: str = DEFAULT_IMAGE, base: str | None = None,
                offline: bool = True) -> str:
    """Build `image` from docker/Dockerfile on `base` (default $BASE or DEFAULT_BASE; see
    base_image); with `offline`, its packages come from the wheelhouse. The engine must
    answer (ensure_engine)."""
    start = time.monotonic()
    base_name = base_image(base or os.environ.get("BASE", DEFAULT_BASE))
    wheels = str(wheelhouse().relative_to(ROOT)) if offline else NO_WHEELS
    log(f"docker build -t {image} (BASE={base_name}, WHEELHOUSE={wheels})")
    args = ["--build-arg", f"BASE={base_name}", "--build-arg", f"WHEELHOUSE={wheels}",
            "--build-arg", f"PYTHON_MINOR={python_minor()}", str(ROOT)]
    if offline:
        args = ["--network", "none", *args]  # the build reads no network
    _docker_build("--target", DEPS_STAGE, "-t", f"{image}-{DEPS_STAGE}", *args)
    _docker_build("-t", image, *args)
    # the superseded builds of both stages (dangling, ours by the label); the tagged stages
    # keep the layer cache
    docker("image", "prune", "--force", "--filter", f"label={BUILD_LABEL}", timeout=300)
    log(f"image {image} built in {time.monotonic() - start:.0f} s")
    return image


def _docker_build(*args: str) -> None:
    """`docker build -f docker/Dockerfile ARGS` with the legacy builder (Debian's docker.io
    has no buildx)."""
    docker("build", "-f", str(ROOT / "docker" / "Dockerfile"), *args,
           env={"DOCKER_BUILDKIT": "0"})


def image_versions(image: str) -> dict[str, str]:
    """The Python version and every installed distribution's version in `image` (names as
    `canonical` makes them)."""
    script = ("import importlib.metadata as m, json, platform; print(json.dumps("
              "{'python': platform.python_version(), **{d.metadata['Name']: d.version"
              " for d in m.distributions()}}))")
    done = docker("run", "--rm", "--network", "none", "--entrypoint", "python", image,
                  "-c", script, timeout=120)
    return {canonical(name): version for name, version in json.loads(done.stdout).items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python docker/build.py", description=__doc__.split(
        "\n")[0])
    parser.add_argument("--image", default=DEFAULT_IMAGE, help="tag of the image built")
    parser.add_argument("--base",
                        help=f"base image (default $BASE or {DEFAULT_BASE}); "
                             f"'{DEBOOTSTRAP}' builds a Debian {SUITE} base without pulling")
    parser.add_argument("--online", action="store_true",
                        help="pip install from the package index inside the build instead of "
                             "the host-built wheelhouse")
    parser.add_argument("--keep-engine", action="store_true",
                        help="leave a dockerd started by this build running")
    args = parser.parse_args(argv)
    try:
        with engine_running(keep=args.keep_engine):
            build_image(args.image, args.base, offline=not args.online)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
