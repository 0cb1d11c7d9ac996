"""The test process's own Zenoh sessions (tests that open one here) leave no shared-memory
segment behind at its exit (cpsnav.runtime.shm)."""

from cpsnav.runtime import shm

shm.remove_mapped_at_exit()
