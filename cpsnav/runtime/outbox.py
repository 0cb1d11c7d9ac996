"""When a lockstep node over Zenoh publishes what it emitted (cpsnav.runtime.wire streams).

A node has two streams: batches, for the downstream nodes that wait on it, and bulks, for
the recorder and the nodes no other node waits on (sinks: the monitor). Every Zenoh sample
costs each end a thread wake-up or two (on this kind of machine ~0.1 ms of CPU each, more
than the Python around it), so a node publishes only what someone can use now:
- a batch when its progress lets a downstream node that reads batches run a step it could
  not run before (a step t needs every upstream progress >= t, cpsnav.runtime.peer), and
  at the end; until then its runs of steps are merged. The 30 Hz guidance feeding the 10 Hz
  controller so sends one batch per controller step, not three;
- a bulk every BULK_NS of sim time, when it holds BULK_BYTES of messages, and at the end.
What is published, merged or not, is the same emits and fates in the same order, so the
receivers' inboxes and the recording never depend on it; only when samples go out does.
A depth frame that the recorder does not write (RecordingConfig.keeps_frame) and no node
reads from the bulks goes in the bulk as the digest of its bytes (ours; wire.Item `digest`;
cpsnav.payload_digest, ~10 us a frame): the content hash needs no more of it, and the frame
is then neither copied into the bulk nor out of it, nor does it fill bulks (issue 15: the
recorder process's CPU). The batches always carry the frames.
"""

from collections.abc import Mapping

from cpsnav.config import RecordingConfig
from cpsnav.messages import DepthFrame
from cpsnav.payload_digest import payload_digest
from cpsnav.runtime import wire
from cpsnav.runtime.peer import PeerSchedule

BULK_NS = 500_000_000  # sim time between two bulks of a node (and its last one at the end)
# a bulk goes out once it holds this much: the sensor's then carries 3 frames; bulks of 4 MiB
# cost the sensor more CPU, not less (measured)
BULK_BYTES = 1 << 20
Taken = tuple[list[bytes], list[wire.Item], list[wire.FateItem]]  # chunks, emits, fates
Due = tuple[str, int, Taken]  # stream, the progress it publishes, what


class Pending:
    """A node's runs of steps not yet published on one stream, merged: `take` returns them
    as one batch (fates re-pointed at the merged emits)."""

    def __init__(self) -> None:
        self.since = 0  # the progress at the last take
        self._clear()

    def _clear(self) -> None:
        self._items: list[wire.Item] = []
        self._chunks: list[bytes] = []
        self._fates: list[wire.FateItem] = []
        self.bytes = 0

    def add(self, items: list[wire.Item], chunks: list[bytes],
            fates: list[wire.FateItem]) -> None:
        shift = len(self._items)
        self._fates += [f._replace(emit=f.emit + shift) for f in fates] if shift else fates
        self._items += items
        self._chunks += chunks
        self.bytes += sum(i.length for i in items)

    def take(self, progress_ns: int) -> Taken:
        """(payload chunks, emits, fates) of the merged runs of steps; empties it."""
        taken = self._chunks, self._items, self._fates
        self._clear()
        self.since = progress_ns
        return taken


class Outbox:
    """The batch and bulk streams of the node `sched` schedules; with its `outputs` (port ->
    message type) and the run's `recording`, the depth frames that go in the bulks as their
    digests."""

    def __init__(self, sched: PeerSchedule, outputs: Mapping[str, type] | None = None,
                 recording: RecordingConfig | None = None):
        self.sched = sched
        self.batch = Pending() if sched.publishes_batches else None
        self.bulk = Pending()
        self._frames = frozenset() if recording is None else frozenset(
            port for port, cls in (outputs or {}).items()
            if cls is DepthFrame and port not in sched.bulk_read_ports)
        self._keeps_frame = None if recording is None else recording.keeps_frame

    def add(self, items: list[wire.Item], chunks: list[bytes],
            fates: list[wire.FateItem]) -> list[Due]:
        """Add the emits and fates of the run of steps just run; what to publish now,
        (stream, progress, taken) in order: the batch first."""
        sched, out = self.sched, []
        progress, done = sched.progress_ns, sched.finished
        if self.batch is not None:
            self.batch.add(items, chunks, fates)
            if done or sched.unblocks(self.batch.since, progress):
                out.append(("batch", progress, self.batch.take(progress)))
        if self._frames:
            items, chunks = self._stand_ins(items, chunks)
        self.bulk.add(items, chunks, fates)
        if done or progress - self.bulk.since >= BULK_NS or self.bulk.bytes >= BULK_BYTES:
            out.append(("bulk", progress, self.bulk.take(progress)))
        return out

    def rest(self) -> list[Due]:
        """At the end (a stop time already passed, so no step ran to say it): what neither
        stream has published up to the progress yet."""
        progress = self.sched.progress_ns
        out = [] if self.batch is None or self.batch.since == progress else [
            ("batch", progress, self.batch.take(progress))]
        return out + ([] if self.bulk.since == progress else [
            ("bulk", progress, self.bulk.take(progress))])

    def _stand_ins(self, items: list[wire.Item], chunks: list[bytes]
                   ) -> tuple[list[wire.Item], list[bytes]]:
        """The bulk's share of a run of steps: each frame the recorder does not write as
        the digest of its bytes."""
        frames, keeps = self._frames, self._keeps_frame
        if not any(i.port in frames and not keeps(i.seq) for i in items):
            return items, chunks
        out_items, out_chunks = [], []
        for item, chunk in zip(items, chunks, strict=True):
            if item.port in frames and not keeps(item.seq):
                item = item._replace(length=wire.DIGEST_BYTES, digest=True)
                chunk = payload_digest((chunk,))
            out_items.append(item)
            out_chunks.append(chunk)
        return out_items, out_chunks
