"""The versions a run's content hash depends on: Python, the C library (its math functions,
cpsnav.numerics) and the distributions that compute it (cpsnav, numpy, pymunk, opencv,
xxhash). Recorded in run.mcap and summary.json; `cpsnav verify` warns when the current
environment differs."""

import functools
import platform
from importlib import metadata

HASHED = ("cpsnav", "numpy", "pymunk", "opencv-python-headless", "xxhash")
PLATFORM = ("python", "libc")  # the entries of `versions` that are no distribution


def versions(distributions: tuple[str, ...] = HASHED) -> dict[str, str]:
    """{"python": ..., "libc": e.g. "glibc 2.36", distribution: version or "not
    installed"}."""
    return {"python": platform.python_version(), "libc": libc(),
            **{d: version(d) for d in distributions}}


@functools.cache
def libc() -> str:
    """The C library this Python runs on, as "name version" ("unknown" if not found)."""
    name, release = platform.libc_ver()
    return f"{name} {release}" if name else "unknown"


@functools.cache  # read once per process (~0.3 ms each): a sweep asks per run
def version(distribution: str) -> str:
    """The installed version of `distribution`, or "not installed"."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"
