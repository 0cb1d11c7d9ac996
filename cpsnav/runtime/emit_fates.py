"""A realtime run's emits put together with their fates before the recorder gets them (ours).

In real time the hub takes each emit on its own subscriber while the relay decides each
edge's fate on others (cpsnav.runtime.realtime), so either may come first, and when a run
aborts the two stop at different messages. `EmitFates` passes an emit on once every edge it
feeds has decided it, then those fates: an edge has decided an emit when a fate of the emit's
step time came, or a later one (the relay never saw the emit: a link's fates come in the
order its sender published). A fate waits for its emit; one older than the emit it waits
with has lost its emit (the hub refused it) and is passed on alone. When the run aborts,
`leave_out` drops what still waits, so the recording ends with whole emits: each link's
`sent` is what run.mcap holds of it. `flush` passes everything on (a run that completed).
"""

from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any

Source = tuple[str, str]  # (node, port)


class EmitFates:
    """`emit(source, t_ns, item)` and `fate(edge, t_ns, record)` in; `on_emit(item)` and
    `on_fate(edge, record)` out, an emit before its fates. `edges_from[source]`: the edges
    a source feeds (a source feeding none passes at once)."""

    def __init__(self, edges_from: Mapping[Source, Sequence[str]],
                 on_emit: Callable[[Any], None], on_fate: Callable[[str, Any], None]):
        self._edges = {s: tuple(es) for s, es in edges_from.items() if es}
        self._source = {e: s for s, es in self._edges.items() for e in es}
        self._emits: dict[Source, deque] = {s: deque() for s in self._edges}
        self._fates: dict[str, deque] = {e: deque() for e in self._source}
        self._on_emit, self._on_fate = on_emit, on_fate

    def emit(self, source: Source, t_ns: int, item: Any) -> None:
        if source not in self._edges:
            self._on_emit(item)
            return
        self._emits[source].append((t_ns, item))
        self._pass(source)

    def fate(self, edge: str, t_ns: int, record: Any) -> None:
        self._fates[edge].append((t_ns, record))
        self._pass(self._source[edge])

    def _pass(self, source: Source) -> None:
        emits = self._emits[source]
        while emits:
            t_ns, item = emits[0]
            decided = []
            for edge in self._edges[source]:
                fates = self._fates[edge]
                while fates and fates[0][0] < t_ns:
                    self._on_fate(edge, fates.popleft()[1])  # its emit never came
                if not fates:
                    return  # not decided yet
                if fates[0][0] == t_ns:
                    decided.append(edge)
            emits.popleft()
            self._on_emit(item)
            for edge in decided:
                self._on_fate(edge, self._fates[edge].popleft()[1])

    def flush(self) -> None:
        """Pass on everything that waits: each source's emits, then the fates."""
        for source, emits in self._emits.items():
            while emits:
                self._on_emit(emits.popleft()[1])
            for edge in self._edges[source]:
                while self._fates[edge]:
                    self._on_fate(edge, self._fates[edge].popleft()[1])

    def leave_out(self) -> dict[str, int]:
        """Drop what waits; {"emits": n, "fates": m} dropped."""
        dropped = {"emits": sum(map(len, self._emits.values())),
                   "fates": sum(map(len, self._fates.values()))}
        for waiting in (*self._emits.values(), *self._fates.values()):
            waiting.clear()
        return dropped
