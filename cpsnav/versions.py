"""The versions a run's content hash depends on: Python and the distributions that compute
it (cpsnav, numpy, pymunk, opencv). Recorded in run.mcap and summary.json; `cpsnav verify`
warns when the current environment differs."""

import platform
from importlib import metadata

HASHED = ("cpsnav", "numpy", "pymunk", "opencv-python-headless")


def versions(distributions: tuple[str, ...] = HASHED) -> dict[str, str]:
    """{"python": ..., distribution: version or "not installed"}."""
    out = {"python": platform.python_version()}
    for dist in distributions:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out
