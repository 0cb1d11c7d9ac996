"""The CPU priority of the processes of a lockstep run that no step waits on (ours).

In lockstep over Zenoh, every controller period waits on a chain of hops through the nodes
that other nodes wait on (plant, sensor, guidance, controller). The sinks (the monitor)
and the recorder only follow that chain: they read bulks, and nothing they do lets a step
run sooner. With more processes than cores, a follower that holds a core when a batch
arrives delays the chain. Under the Linux policy SCHED_IDLE a process runs only on a core
that nothing else wants, and the kernel counts a core that runs only such processes as
idle when it places a waking task, so a batch's receiver gets a core at once. What a run
computes never depends on it (lockstep: only when steps run does); the followers catch up
when the chain waits, and a run ends once the recorder has written everything.
Measured on the 2-core machine (Fig. 20, recording off, alternating pairs of fresh runs,
README "Speed"): the Zenoh run's RTF is higher with the monitor under SCHED_IDLE than at
the recorder's niceness (nice alone was within noise).
"""

import logging
import os

log = logging.getLogger("cpsnav.priority")


def follow_in_background() -> bool:
    """Put this process under SCHED_IDLE from now on: the calling thread and every thread it
    starts later (so call it before opening a Zenoh session, whose threads inherit it).
    False, logged, where the system has no SCHED_IDLE or refuses it."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError) as e:  # not Linux; a sandbox that forbids it
        log.info("no SCHED_IDLE (%s): this process keeps its CPU priority", e)
        return False
    return True


def scheduling() -> str:
    """The calling thread's scheduling policy: "idle", "other", "batch", or its number."""
    policy = os.sched_getscheduler(0)
    names = {getattr(os, f"SCHED_{n.upper()}", None): n for n in ("idle", "other", "batch")}
    return names.get(policy, str(policy))
