"""The runtime: buses (in-process, Zenoh), the lockstep scheduler and its per-agent share,
realtime, the processes of a run. It runs a Graph with a node factory and a sink."""
