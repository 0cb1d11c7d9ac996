"""Where a lockstep Zenoh run's wall time goes along its critical path (ours, issue 15).

With `--probe` every agent keeps a timeline (monotonic ns, one clock for every process on a
host): each run of steps (its start, and its end once its steps have run), each batch or
bulk it took in (the sender's stamp before packing, the arrival in the subscriber's callback,
and when the main thread took it) and each probe it sent (the stamp of the batch after it,
and how long its put took). `critical_path` walks back from the run of steps that
ended last: a run of steps waited either for the node itself (its previous run ended after
the last receipt before it) or for the last receipt before it, which waited for the run of
steps of its sender that ended last before the sender's stamp, and so on back to the start.
The walk's spans cover its whole time exactly once, in these parts:
- steps: a node's steps (with the encoding and checksum of what they emit);
- publishing: from the end of the steps to the stamp (channel decisions, the outbox);
- probing: the probe's put before the stamp (only a probed run pays it);
- transport: from the stamp to the receiver's callback (packing, the put, Zenoh, the wake-up
  of the receiver's Zenoh thread);
- hand-over: from the callback until the agent's main thread has the batch and its envelope;
- receipt: from there to the next run of steps (checks, the schedule);
- own loop: from a node's previous run of steps to its next, when nothing else was waited for.
"""

from bisect import bisect_right

from cpsnav.errors import Rejected

PARTS = ("steps", "publishing", "probing", "transport", "hand-over", "receipt", "own loop")


def check_timeline(timeline: object) -> None:
    """Rejected unless `timeline` is {"runs": [[start, end], ...], "receipts": [[sender,
    stamp, arrival, taken], ...], "probes": [[stamp, put], ...]} with integer times (an
    agent's report, cpsnav.runtime.agent)."""
    if not isinstance(timeline, dict) or set(timeline) != {"runs", "receipts", "probes"}:
        raise Rejected("message", "a timeline is {runs, receipts, probes}")
    for name in ("runs", "probes"):
        pairs = timeline[name]
        if not (isinstance(pairs, list) and all(
                isinstance(r, list) and len(r) == 2 and all(type(t) is int for t in r)
                for r in pairs)):
            raise Rejected("message", f"a timeline's {name} are pairs of integers")
    receipts = timeline["receipts"]
    if not (isinstance(receipts, list) and all(
            isinstance(r, list) and len(r) == 4 and type(r[0]) is str
            and all(type(t) is int for t in r[1:]) for r in receipts)):
        raise Rejected("message", "a timeline's receipts are [sender, stamp, arrival, taken]")


def critical_path(timelines: dict[str, dict]) -> dict:
    """{span_s, parts_s: {part: seconds}, steps_s: {node: seconds}, hops} of the walk back
    from the run of steps that ended last (module docstring); `hops`: the receipts on it.
    All zero for timelines without a run of steps."""
    runs = {n: sorted(t["runs"]) for n, t in timelines.items() if t["runs"]}
    parts = dict.fromkeys(PARTS, 0)
    steps = {}
    if not runs:
        return {"span_s": 0.0, "parts_s": dict.fromkeys(PARTS, 0.0), "steps_s": {}, "hops": 0}
    ends = {n: [r[1] for r in rs] for n, rs in runs.items()}
    receipts = {n: sorted(timelines[n]["receipts"], key=lambda r: r[3]) for n in runs}
    taken = {n: [r[3] for r in rs] for n, rs in receipts.items()}
    probes = {n: dict(map(tuple, t["probes"])) for n, t in timelines.items()}
    node = max(runs, key=lambda n: ends[n][-1])
    i, hops = len(runs[node]) - 1, 0
    last = ends[node][-1]
    while True:
        start, end = runs[node][i]
        parts["steps"] += end - start
        steps[node] = steps.get(node, 0) + end - start
        j = bisect_right(taken[node], start) - 1
        before = ends[node][i - 1] if i > 0 else None
        if before is not None and (j < 0 or before >= taken[node][j]):
            parts["own loop"] += start - before  # it waited for itself
            i -= 1
            continue
        if j < 0:
            break  # its first run of steps, after the start
        sender, stamp, arrival, got = receipts[node][j]
        k = bisect_right(ends.get(sender, []), stamp) - 1
        if k < 0:
            break  # sent before the sender's first run of steps (or by no agent traced)
        parts["receipt"] += start - got
        parts["hand-over"] += got - arrival
        parts["transport"] += arrival - stamp
        probe = probes[sender].get(stamp, 0)
        parts["probing"] += probe
        parts["publishing"] += stamp - ends[sender][k] - probe
        node, i, hops = sender, k, hops + 1
    return {"span_s": (last - start) / 1e9, "parts_s": {p: v / 1e9 for p, v in parts.items()},
            "steps_s": {n: v / 1e9 for n, v in sorted(steps.items())}, "hops": hops}
