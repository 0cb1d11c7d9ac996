"""A Zenoh run removes the shared-memory segments its processes mapped, and nothing a live
process outside the run holds (cpsnav.runtime.shm)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import cpsnav.launch as launch
from cpsnav.runtime import shm

sys.path.insert(0, str(Path(__file__).parent))
from test_graph_zenoh import scenario  # noqa: E402


@pytest.fixture
def logs(monkeypatch):
    """Every SegmentLog the launcher makes."""
    made = []

    class Log(shm.SegmentLog):
        def __init__(self):
            super().__init__()
            made.append(self)

    monkeypatch.setattr(shm, "SegmentLog", Log)  # the launcher imports it at each Zenoh run
    return made


_HOLDER = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
os.ftruncate(fd, 4096)
fcntl.flock(fd, fcntl.LOCK_SH)  # as Zenoh does on every segment it maps
print("ready", flush=True)
sys.stdin.read()
"""


@pytest.fixture
def foreign():
    """A segment in /dev/shm held (open, shared flock) by a live process outside any run."""
    path = shm.SHM_DIR / f"cpsnav-test-{os.getpid()}.zenoh"
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline() == b"ready\n"
        yield path
    finally:
        holder.stdin.close()
        holder.wait(10)
        path.unlink(missing_ok=True)


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_run_leaves_no_segment_its_processes_mapped(tmp_path, logs, foreign, mode):
    before = set(shm.SHM_DIR.glob("*.zenoh"))
    summary = launch.run(scenario(1, 2.0, transport="zenoh", mode=mode), tmp_path / "out",
                         status=False)
    assert summary["status"] == "completed", summary.get("error")
    (log,) = logs
    assert log.children, "the run's processes mapped no segment: nothing was tested"
    assert not log.children & before
    left = {p for p in log.children if p.exists()}
    assert not left, f"left behind: {sorted(p.name for p in left)}"
    # the launcher's own pools, if any, go at exit; none is mapped by another process
    assert foreign.exists()


def test_a_segment_a_live_process_holds_is_kept(foreign):
    assert shm.remove_unheld([foreign]) == []
    assert shm.remove_unheld([foreign], held_here_ok=[foreign]) == []  # not only by us
    assert foreign.exists()


def test_an_unheld_segment_of_ours_is_removed_and_others_are_not_candidates(tmp_path):
    path = shm.SHM_DIR / f"cpsnav-test-unheld-{os.getpid()}.zenoh"
    path.write_bytes(b"x")
    other = tmp_path / "x.zenoh"  # not in /dev/shm: never a candidate
    other.write_bytes(b"x")
    try:
        assert shm.remove_unheld([path, other]) == [path]
        assert not path.exists() and other.exists()
    finally:
        path.unlink(missing_ok=True)


def test_mapped_segments_reads_a_live_process_maps():
    import mmap

    path = shm.SHM_DIR / f"cpsnav-test-map-{os.getpid()}.zenoh"
    path.write_bytes(b"\0" * 4096)
    try:
        with open(path, "r+b") as f, mmap.mmap(f.fileno(), 4096):
            assert path in shm.mapped_segments(os.getpid())
        assert path not in shm.mapped_segments(os.getpid())
    finally:
        path.unlink()


_SESSION = """
import json, os, sys
from cpsnav.runtime import shm
from cpsnav.zenoh_session import SharedPayloads, open_session
if sys.argv[1] == "hook":
    shm.remove_mapped_at_exit()
with open_session() as session:
    pub = session.declare_publisher("cpsnav-test/shm")
    pub.put(SharedPayloads().build([bytes(1 << 17)]))  # from this process's own pool
    print(json.dumps({str(p): p.stat().st_size for p in shm.mapped_segments(os.getpid())}))
"""


@pytest.mark.parametrize("hook", [True, False])
def test_a_process_with_the_exit_hook_leaves_no_segment_it_mapped(foreign, hook):
    import json

    done = subprocess.run([sys.executable, "-c", _SESSION, "hook" if hook else "none"],
                          capture_output=True, text=True, timeout=60, check=True)
    sizes = {Path(p): size for p, size in json.loads(done.stdout).items()}
    try:
        assert max(sizes.values(), default=0) >= 1 << 17, "no pool was mapped: nothing tested"
        left = {p for p in sizes if p.exists()}
        if hook:
            assert not left, f"left behind: {sorted(p.name for p in left)}"
        else:  # what a process leaves without it: so the test above can fail
            assert left
        assert foreign.exists()  # a segment a live process outside holds is never touched
    finally:
        shm.remove_unheld(sizes)
