"""Removing a Zenoh run's shared-memory segments once the run is over.

Zenoh (1.x, shared memory on by default) gives every sending session a pool, a file
`/dev/shm/<number>.zenoh` (16 MiB), plus small metadata segments, and a process that ends
without Zenoh's destructors running (an agent stopped by a signal, a launcher that exits)
leaves them behind: ~34 MB a realtime run. Shared memory stays on (off costs ~35 % RTF).

What is removed: only segments that this run's own processes mapped (`SegmentLog.record`
reads `/proc/<pid>/maps` of every agent and the recorder while they are alive, and of the
launcher itself, whose segments count only if they appeared during the run), and of those
only the ones that, after the run (`SegmentLog.remove`), are
- still the same regular file, owned by this user (effective uid), and
- held by no live process: Zenoh takes a shared `flock` on every segment it maps, in the
  process that created it and in every one that reads from it (seen in /proc/locks), and the
  kernel drops it when the process dies; so `flock(LOCK_EX | LOCK_NB)` succeeds only when no
  live process uses the segment. The lock is kept while the file is unlinked. One
  exception: Zenoh keeps the segments a closed session received from mapped and locked
  until the process exits, so a segment the run's children mapped may also be held by the
  launcher itself, and by nobody else (per /proc/locks); it is unlinked too (that frees its
  name; its memory goes when the launcher unmaps it, at the latest when it exits).

Every other process with a session (an agent, the recorder, a router, an agent started on
another host) removes at its exit the segments it then maps that no other live process
holds (`remove_mapped_at_exit`, the same rule; such processes open their sessions with
`open_cleaned_at_exit`), which covers those no launcher sees.

Why that is safe: nothing is deleted by pattern, so the segments of other runs, tests and
users sharing the machine are never candidates; a candidate still in use (by anyone, even a
process outside the run that mapped it meanwhile) is locked and skipped; a file replaced
under the same name is skipped (inode check). The launcher's own pool is not a candidate
while the launcher lives, as its open session (or Zenoh's process-wide state) holds it: it
is removed at interpreter exit (`remove_at_exit`), if no other live process holds it.
"""

import atexit
import fcntl
import os
import re
import stat
from collections.abc import Iterable
from pathlib import Path

SHM_DIR = Path("/dev/shm")
_SEGMENT = re.compile(r"\s(/dev/shm/[^/\s]+\.zenoh)$")  # a "(deleted)" one is gone


def mapped_segments(pid: int) -> set[Path]:
    """The Zenoh segments (`/dev/shm/*.zenoh`) process `pid` maps now; none if it is gone or
    its maps are unreadable."""
    try:
        with open(f"/proc/{pid}/maps") as f:
            lines = f.read().splitlines()
    except OSError:
        return set()
    found = set()
    for line in lines:
        m = _SEGMENT.search(line)
        if m:
            found.add(Path(m.group(1)))
    return found


def lock_holders(dev: int, ino: int) -> set[int]:
    """The processes that hold a lock (or wait for one) on the file (dev, ino), from
    /proc/locks."""
    want = f"{os.major(dev):02x}:{os.minor(dev):02x}:{ino}"
    pids = set()
    try:
        with open("/proc/locks") as f:
            lines = f.read().splitlines()
    except OSError:
        return pids
    for line in lines:
        fields = [x for x in line.split() if x != "->"]
        if len(fields) >= 6 and fields[5] == want and fields[4].isdigit():
            pids.add(int(fields[4]))
    return pids


def remove_unheld(paths: Iterable[Path], held_here_ok: Iterable[Path] = ()) -> list[Path]:
    """Unlink every segment in `paths` that is a regular file in SHM_DIR owned by this user
    and held by no live process; the ones removed. "Held by none": an exclusive non-blocking
    flock succeeds (and is held while unlinking). A segment in `held_here_ok` may also be
    held by this process itself and nobody else (per /proc/locks): Zenoh keeps the segments
    a closed session received from mapped and locked until the process exits; unlinking
    them only frees their name (the memory goes when this process unmaps them)."""
    removed = []
    uid, me = os.geteuid(), os.getpid()
    here_ok = {Path(p) for p in held_here_ok}
    for path in sorted({Path(p) for p in paths}):
        if path.parent != SHM_DIR or not path.name.endswith(".zenoh"):
            continue
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK)
        except OSError:
            continue  # gone already, or not ours to open
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or st.st_uid != uid:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holders = lock_holders(st.st_dev, st.st_ino)
                if path not in here_ok or holders - {me}:
                    continue  # a live process (another than this one) holds it
                if not holders:
                    continue  # not even this one: a lock we cannot read; leave it
            try:
                now = os.lstat(path)
            except OSError:
                continue
            if (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
                continue  # replaced under the same name
            try:
                os.unlink(path)
            except OSError:
                continue
            removed.append(path)
        finally:
            os.close(fd)  # releases the lock
    return removed


class SegmentLog:
    """The segments one run's processes mapped; `record(pids)` while they live (at start-up
    once all are alive, and again just before stopping them), `remove()` after the run.

    The launcher's own segments (this process's) count only if they were not mapped when
    the log was made, i.e. appeared during the run."""

    def __init__(self) -> None:
        self._own_before = mapped_segments(os.getpid())
        self.children: set[Path] = set()  # mapped by the run's child processes
        self.own: set[Path] = set()  # mapped by this process, new during the run

    @property
    def segments(self) -> set[Path]:
        return self.children | self.own

    def record(self, pids: Iterable[int]) -> None:
        for pid in pids:
            self.children |= mapped_segments(pid)
        self.own |= mapped_segments(os.getpid()) - self._own_before

    def remove(self) -> list[Path]:
        """Unlink the recorded segments no live process holds (`remove_unheld`); those the
        run's children mapped also if only this process still holds them (call it once the
        run's own session is closed)."""
        removed = remove_unheld(self.segments, held_here_ok=self.children)
        remove_at_exit(p for p in self.own if p.exists())
        return removed


_at_exit: set[Path] = set()
_mapped_at_exit = False
_registered = False


def _remove_at_exit() -> None:
    paths = _at_exit | (mapped_segments(os.getpid()) if _mapped_at_exit else set())
    remove_unheld(paths, held_here_ok=paths)


def _register() -> None:
    global _registered
    if not _registered:
        atexit.register(_remove_at_exit)
        _registered = True


def remove_at_exit(paths: Iterable[Path]) -> None:
    """At interpreter exit, unlink the segments in `paths` that no other live process holds
    (this process's own pools: Zenoh keeps them mapped after their session closed, and a
    pool still in use must keep its name, as a reader opens it by name)."""
    _register()
    _at_exit.update(paths)


def remove_mapped_at_exit() -> None:
    """At interpreter exit, unlink every segment this process maps then that no other live
    process holds: its own pools, and those it received from processes gone already. For a
    process with a Zenoh session that does not launch the run it takes part in (an agent,
    the recorder, a router; on another host too), which otherwise leaves them behind at any
    exit (a launcher's SegmentLog can remove only what its own children mapped, and nothing
    of a process started elsewhere). A process killed by a signal it does not handle runs
    no exit handler: its segments stay."""
    global _mapped_at_exit
    _register()
    _mapped_at_exit = True


def open_cleaned_at_exit(conf):
    """A Zenoh session (`conf`, a zenoh.Config) of a process that takes part in a run it does
    not launch, whose segments go at its exit (`remove_mapped_at_exit`)."""
    import zenoh  # here: a process that never opens a session need not load Zenoh

    remove_mapped_at_exit()
    return zenoh.open(conf)
