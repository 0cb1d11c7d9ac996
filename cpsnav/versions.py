"""The versions a run's content hash depends on: Python and the distributions that compute
it (cpsnav, numpy, pymunk, opencv, xxhash). Recorded in run.mcap and summary.json; `cpsnav
verify` warns when the current environment differs."""

import functools
import platform
from importlib import metadata

HASHED = ("cpsnav", "numpy", "pymunk", "opencv-python-headless", "xxhash")


def versions(distributions: tuple[str, ...] = HASHED) -> dict[str, str]:
    """{"python": ..., distribution: version or "not installed"}."""
    return {"python": platform.python_version(), **{d: version(d) for d in distributions}}


@functools.cache  # read once per process (~0.3 ms each): a sweep asks per run
def version(distribution: str) -> str:
    """The installed version of `distribution`, or "not installed"."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "not installed"
