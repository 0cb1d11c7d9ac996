"""Set-up shared by the nodes of successive runs in one thread (ours): `shared(build, *args)`
is build(*args), built once for equal args and handed to the next callers.

A depth camera's set-up (its per-pixel geometry, about 7 ms) and the guidance's (its floor
bounds, about 4 ms) depend on the scenario's sections only, but every run paid them, twice
for the camera (the sensor and the guidance node each build one): a sweep's child runs
hundreds of runs with one mount. Only objects that keep no state between
frames are shared: a DepthCamera restores its scratch buffer at the end of every render and
its memos are functions of their inputs; a Guidance is not written after its construction
(tests/test_shared_setup.py checks that shared ones give what fresh ones do). Per thread,
because a camera must not render from two threads at once. A render that raised may leave
the camera's scratch buffer half-written: `discard` drops that object, the next caller gets
a fresh one. Equal args: equal by their JSON (a config) or repr (a number), so -0.0 is
not 0.0; the MAX_KEPT newest are kept.
"""

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import TypeVar

from pydantic import BaseModel

T = TypeVar("T")
MAX_KEPT = 6  # a camera is about 8 MB
_local = threading.local()


def _kept() -> OrderedDict:
    if not hasattr(_local, "kept"):
        _local.kept = OrderedDict()
    return _local.kept


def _text(arg: object) -> str:
    return arg.model_dump_json() if isinstance(arg, BaseModel) else repr(arg)


def shared(build: Callable[..., T], *args) -> T:
    """build(*args), or the object an earlier call with equal args built in this thread."""
    kept = _kept()
    key = (build, *map(_text, args))
    if key in kept:
        kept.move_to_end(key)
        return kept[key]
    value = kept[key] = build(*args)
    if len(kept) > MAX_KEPT:
        kept.popitem(last=False)
    return value


def discard(value: object) -> None:
    """No caller gets `value` again (it may hold the state of a step that raised)."""
    kept = _kept()
    for key in [k for k, v in kept.items() if v is value]:
        del kept[key]
