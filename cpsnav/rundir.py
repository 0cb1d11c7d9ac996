"""A run's folder, written whole or not at all.

A run writes into `<DIR>.partial-<run id>` beside DIR (so on the same file system) and is
renamed to DIR once its summary is written: config.json, run.mcap and summary.json always
belong to one run, and a run killed mid-way leaves DIR as it was (its partial folder stays,
named so; a later run into DIR removes the partials no live run holds, each locked by its
run). A DIR that holds a run is replaced only with `overwrite`, and only by a finished run:
the old folder is renamed to `<DIR>.replaced-<run id>`, the new one into place, the old
removed.
"""

import fcntl
import glob
import os
import shutil
from pathlib import Path

from cpsnav.errors import ConfigError

CONFIG_NAME, MCAP_NAME, SUMMARY_NAME = "config.json", "run.mcap", "summary.json"
OUTCOME_NAME = "outcome.json"  # a sweep's run: how its task ended (cpsnav.sweep.worker)
RUN_FILES = (CONFIG_NAME, MCAP_NAME, SUMMARY_NAME)
PARTIAL = ".partial-"
REPLACED = ".replaced-"


def holds_run(path: Path) -> bool:
    """Whether `path` holds one of a run's files."""
    return any((path / name).exists() for name in RUN_FILES)


def check_free(out_dir: Path, overwrite: bool) -> bool:
    """ConfigError unless `out_dir` is absent, empty or, with `overwrite`, a run's folder;
    True in that last case (a run to replace)."""
    if not out_dir.exists():
        return False
    if not out_dir.is_dir():
        raise ConfigError(f"{out_dir}: exists and is not a folder")
    if not any(out_dir.iterdir()):
        return False
    if not holds_run(out_dir):
        raise ConfigError(f"{out_dir}: exists and holds no run; not replaced "
                          f"(give another --out)")
    if not overwrite:
        raise ConfigError(f"{out_dir}: holds a run already; pass --overwrite "
                          f"(overwrite=True) to replace it once the new run is written")
    return True


def _locked(path: Path) -> int:
    """An open descriptor of the folder `path`, exclusively locked (OSError if held)."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise
    return fd


class Staging:
    """The partial folder of one run into `out_dir`: `path` while it runs, `commit()` at
    the end; a context manager that removes stale partials first and holds the lock."""

    def __init__(self, out_dir: Path, run_id: str):
        self.out_dir = Path(os.path.abspath(out_dir))
        self.run_id = run_id
        self.path = self.out_dir.with_name(f"{self.out_dir.name}{PARTIAL}{run_id}")
        self._fd: int | None = None

    def __enter__(self) -> "Staging":
        self.remove_stale()
        self.path.mkdir(parents=True)
        self._fd = _locked(self.path)
        return self

    def __exit__(self, *exc) -> None:
        os.close(self._fd)

    def remove_stale(self) -> None:
        """Remove the partial folders of `out_dir` that no live run holds."""
        pattern = f"{glob.escape(self.out_dir.name)}{PARTIAL}*"
        for partial in self.out_dir.parent.glob(pattern):
            try:
                fd = _locked(partial)
            except OSError:  # a live run's, or gone
                continue
            try:
                shutil.rmtree(partial, ignore_errors=True)
            finally:
                os.close(fd)

    def commit(self, overwrite: bool) -> None:
        """Move the finished run into place (ConfigError if `out_dir` was taken meanwhile
        and `overwrite` is not given)."""
        if not check_free(self.out_dir, overwrite):
            os.replace(self.path, self.out_dir)
            return
        old = self.out_dir.with_name(f"{self.out_dir.name}{REPLACED}{self.run_id}")
        os.rename(self.out_dir, old)
        os.rename(self.path, self.out_dir)
        shutil.rmtree(old, ignore_errors=True)
