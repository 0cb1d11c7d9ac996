"""A run's child processes die with their launcher, in every phase of the run.

The launcher starts each agent with `launcher_env()` in its environment (its own pid); the
child calls `die_with_launcher()` first thing. On Linux that asks the kernel for SIGKILL
when the launcher goes (prctl PR_SET_PDEATHSIG): delivered even while the child imports,
waits in Zenoh or computes, with no thread of its own. The signal follows the thread that
forked the child; the launcher starts its children from the thread that runs the run and
stops them before that returns. A launcher gone before the prctl (the child is then
another's) is caught by comparing the parent with the pid given.
"""

import ctypes
import os
import sys

ENV = "CPSNAV_LAUNCHER_PID"
_PR_SET_PDEATHSIG = 1
_SIGKILL = 9


def launcher_env() -> dict[str, str]:
    """The environment entry that tells a child who its launcher is."""
    return {ENV: str(os.getpid())}


def die_with_launcher() -> None:
    """Be killed when the launcher named in the environment goes; exit now if it already
    has. Without the entry (started by hand) or off Linux, nothing."""
    launcher = os.environ.get(ENV)
    if launcher is None or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, _SIGKILL, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != int(launcher):
        os._exit(1)
