"""The per-node lockstep of the Zenoh bus (cpsnav.runtime.peer): five PeerSchedules that
exchange batches and bulks in random orders, published as the agents publish them, give the
central scheduler's content, step inboxes included; misuse is an error."""

from collections import deque

import numpy as np
import pytest
import xxhash
from test_lockstep import drive, fake_nodes, lossy_config

from channel.records import FateRecord
from cpsnav import messages as m
from cpsnav.config import ScenarioConfig
from cpsnav.errors import Rejected
from cpsnav.faults import crc
from cpsnav.nodes import resolve_graph
from cpsnav.runtime import wire
from cpsnav.runtime.outbox import BULK_BYTES, Outbox, Pending
from cpsnav.runtime.peer import PeerSchedule
from cpsnav.runtime.sink import ListSink
from cpsnav.seeding import named_rng


class _Link:
    """A publisher as the downstream side sees it: the samples it put, decoded as the wire
    carries them, for every subscriber."""

    def __init__(self, queues: list[deque]):
        self.queues = queues

    def put(self, payload: bytes, attachment: bytes) -> None:
        head = wire.unpack(attachment)
        for q in self.queues:
            q.append((head, wire.split_payload(payload, head.emits)))


def drive_peers(config, pick_seed: int, max_batch: dict | None = None):
    """Every node its own PeerSchedule, publishing as the agent does (its Outbox: batches to
    the nodes that wait for them, bulks to the others); samples wait in
    per-link FIFOs (what one Zenoh publisher guarantees) and a seeded picker chooses what
    happens next: a node runs what it may, or the oldest sample of a link arrives."""
    log, sink = [], ListSink()
    graph = resolve_graph(config)
    nodes = fake_nodes(graph, log)
    scheds = {n: PeerSchedule(graph, n, (max_batch or {}).get(n)) for n in nodes}
    rngs = {n: named_rng(config.run.seed, n) for n in nodes}
    names = [e.name for e in graph.edges]
    links = {(src, dst): deque() for dst, s in scheds.items() for src in s.progress}
    pubs = {(n, stream): _Link([links[(n, d)] for d in s.downstream
                                 if scheds[d].stream == stream])
            for n, s in scheds.items() for stream in ("batch", "bulk")}
    outboxes = {n: Outbox(s) for n, s in scheds.items()}
    seqs: dict = {}
    picker = np.random.default_rng(pick_seed)
    idle = 0
    while not all(s.finished for s in scheds.values()):
        busy_links = [k for k, q in links.items() if q]
        choice = int(picker.integers(len(nodes) + len(busy_links)))
        if choice >= len(nodes):
            src, dst = busy_links[choice - len(nodes)]
            head, payloads = links[(src, dst)].popleft()
            scheds[dst].receive(src, head, payloads, _read)
            idle = 0
            continue
        node = list(nodes)[choice]
        steps = scheds[node].runnable()
        if not steps:
            idle += 1
            assert idle < 10_000, "deadlock: no node can run and nothing is in flight"
            continue
        idle = 0
        items, payloads = [], []
        for t, inbox in steps:
            for e in nodes[node].step(t, inbox, rngs[node]):
                seq = seqs.get((node, e.port), 0)
                seqs[(node, e.port)] = seq + 1
                data = m.encode(e.msg)
                items.append(wire.Item(e.port, t, seq, len(data), crc(data)))
                payloads.append(data)
                sink.on_emit(node, e.port, t, seq, e.msg, data)
        sched = scheds[node]
        fates = sched.route(items)
        for f in fates:
            sink.on_fate(names[f.edge], FateRecord(names[f.edge], f.seq, f.t_send, f.fate,
                                                   f.state, f.t_deliver))
        for stream, progress, (chunks, emits, taken_fates) in outboxes[node].add(
                items, payloads, fates):
            pubs[(node, stream)].put(b"".join(chunks), wire.BatchHeader(
                progress, 0, emits, taken_fates).pack())
    return sink, log


@pytest.mark.parametrize("pick_seed", [0, 1, 2])
def test_peers_give_the_central_schedulers_content_in_any_order(pick_seed):
    config = lossy_config(2.0)
    reference, ref_log, _, _ = drive(config, pick_seed=3)
    sink, log = drive_peers(config, pick_seed, max_batch={"sensor": 1} if pick_seed else None)
    assert sink.content() == reference.content()
    assert sorted(log, key=lambda s: s[:2]) == sorted(ref_log, key=lambda s: s[:2])
    assert sum(len(inbox) for _, _, inbox in log) > 500


def _read(port: str, data: bytes, t_ns: int) -> m.Message:
    return m.decode(data)


def test_progress_and_batches_follow_the_step_times():
    config = lossy_config(0.3)
    plant = PeerSchedule(resolve_graph(config), "plant", max_batch=4)
    assert plant.progress == {"controller": 0} and plant.downstream == [
        "controller", "monitor", "sensor"]
    assert [t for t, _ in plant.runnable()] == [0]  # the controller has run nothing yet
    assert plant.runnable() == []
    plant.receive("controller", wire.BatchHeader(100_000_000, 0, [], []), [], _read)
    assert [t for t, _ in plant.runnable()] == [10_000_000, 20_000_000, 30_000_000, 40_000_000]
    assert plant.progress_ns == 50_000_000 and not plant.finished


def test_misuse_is_an_error():
    config = lossy_config(0.3)
    sensor = PeerSchedule(resolve_graph(config), "sensor")
    with pytest.raises(ValueError, match="does not feed this node"):
        sensor.receive("guidance", wire.BatchHeader(0, 0, [], []), [], _read)
    sensor.receive("plant", wire.BatchHeader(50_000_000, 0, [], []), [], _read)
    with pytest.raises(Rejected, match="progress"):
        sensor.receive("plant", wire.BatchHeader(40_000_000, 0, [], []), [], _read)
    assert [t for t, _ in sensor.runnable()] == [0, 33_333_333]
    pose = m.Pose(0.0, 0.0, 0.0, 0.0)
    late = wire.BatchHeader(60_000_000, 0, [wire.Item("pose", 0, 0, 1, 0)],
                            [wire.FateItem(0, 0, 0, 0.0, "delivered", "ideal", 0.0)])
    with pytest.raises(Rejected, match="time: an emit outside"):  # its step already ran
        sensor.receive("plant", late, [m.encode(pose)], _read)


def test_the_monitor_reads_bulks_and_only_nodes_with_a_waiting_downstream_publish_batches():
    config = lossy_config(0.3)
    graph = resolve_graph(config)
    streams = {n: (PeerSchedule(graph, n).stream, PeerSchedule(graph, n).publishes_batches)
               for n in ("sensor", "guidance", "controller", "plant", "monitor")}
    assert streams == {"sensor": ("batch", True), "guidance": ("batch", True),
                       "controller": ("batch", True), "plant": ("batch", True),
                       "monitor": ("bulk", False)}


def test_a_bulk_is_its_batches_merged_with_fates_pointing_at_the_same_emits():
    bulk = Pending()
    a = [wire.Item("pose", 0, 0, 2, 0), wire.Item("odom", 0, 0, 1, 0)]
    b = [wire.Item("pose", 10, 1, 3, 0)]
    bulk.add(a, [b"p0", b"o"], [wire.FateItem(0, 1, 0, 0.0, "delivered", "none", 0.0)])
    bulk.add(b, [b"p1!"], [wire.FateItem(0, 0, 1, 1e-8, "dropped", "bad", None)])
    chunks, emits, fates = bulk.take(20)
    assert emits == a + b and chunks == [b"p0", b"o", b"p1!"]
    assert [chunks[f.emit] for f in fates] == [b"o", b"p1!"]
    assert bulk.since == 20
    assert bulk.take(30) == ([], [], []) and bulk.since == 30



def _guidance_run(outbox: Outbox, sched: PeerSchedule) -> list[tuple[str, int]]:
    """Run the guidance's steps one at a time, as the sensor's batches allow; (stream,
    progress) of every publication its outbox makes."""
    out = []
    for progress in (sched.times[k] for k in range(1, sched.n_steps + 1)):
        sched.receive("sensor", wire.BatchHeader(progress, 0, [], []), [], _read)
        for t, _ in sched.runnable():
            item = wire.Item("desired", t, 0, 10, 0)
            out += [(stream, progress) for stream, progress, _ in
                    outbox.add([item], [b"0123456789"], sched.route([item]))]
    return out


def test_a_batch_goes_out_when_it_lets_a_downstream_node_run_a_step_and_at_the_end():
    config = lossy_config(1.0)
    graph = resolve_graph(config)
    sched = PeerSchedule(graph, "guidance")  # 30 Hz, feeding the 10 Hz controller
    published = _guidance_run(Outbox(sched), sched)
    batches = [p for stream, p in published if stream == "batch"]
    # one batch per controller step (its progress reaches the step's time), then the end
    assert batches == [100_000_000 * k for k in range(1, 11)] + [sched.progress_ns]
    bulks = [p for stream, p in published if stream == "bulk"]
    assert bulks == [500_000_000, 1_000_000_000, sched.progress_ns]
    assert sched.unblocks(0, 100_000_000) and not sched.unblocks(0, 99_999_999)
    assert not sched.unblocks(100_000_000, 166_666_667)


def test_a_bulk_goes_out_once_it_holds_bulk_bytes():
    graph = resolve_graph(lossy_config(0.3))
    sched = PeerSchedule(graph, "sensor", max_batch=1)  # a frame a batch
    outbox = Outbox(sched)
    sched.receive("plant", wire.BatchHeader(200_000_000, 0, [], []), [], _read)
    frame = bytes(BULK_BYTES // 3 + 1)
    streams = []
    while steps := sched.runnable():
        (t, _), = steps
        streams.append([s for s, _, _ in outbox.add([wire.Item("frame", t, 0, len(frame), 0)],
                                                    [frame], [])])
    assert streams == [["batch"], ["batch"], ["batch", "bulk"], ["batch"], ["batch"],
                       ["batch", "bulk"], ["batch"]]  # the frames at 0, 33, ... 200 ms


def _sensor_bulks(config, frames: int) -> list[tuple[int, list, list]]:
    """The sensor's outbox (with the run's recording) fed `frames` distinct frames, a step
    each: the (progress, chunks, emits) of every bulk it publishes,
    checked to hold every emit before its progress and none before the last; batches checked
    to carry the frames themselves."""
    graph = resolve_graph(config)
    sched = PeerSchedule(graph, "sensor", max_batch=1)
    outbox = Outbox(sched, graph.nodes["sensor"].spec.outputs, config.recording)
    sched.receive("plant", wire.BatchHeader(sched.end_ns + 1, 0, [], []), [], _read)
    bulks = []
    for seq in range(frames):
        (t, _), = sched.runnable()
        data = bytes([seq]) * 1000
        item = wire.Item("frame", t, seq, len(data), crc(data))
        due = outbox.add([item], [data], sched.route([item]))
        for stream, progress, (chunks, emits, _) in due:
            if stream == "batch":
                assert chunks == [data] and emits == [item]
            else:
                bulks.append((progress, chunks, emits))
    bulks += [(p, c, e) for s, p, (c, e, _) in outbox.rest() if s == "bulk"]
    last = 0
    for progress, _, emits in bulks:
        assert all(last <= i.t_ns < progress for i in emits)
        last = progress
    assert last == sched.progress_ns
    return bulks
@pytest.mark.parametrize("mode", ["full", "none"])
def test_a_bulk_carries_the_frames_the_recorder_does_not_write_as_their_digests(mode):
    data = lossy_config(1.0).model_dump(by_alias=True)
    data["recording"].update(mode=mode, depth_every_n=3)
    config = ScenarioConfig.model_validate(data)
    bulks = _sensor_bulks(config, 20)
    chunks, emits = (sum(parts, []) for parts in list(zip(*bulks, strict=True))[1:])
    assert [i.seq for i in emits] == list(range(20))
    kept = [i.seq for i in emits if not i.digest]
    assert kept == ([0, 3, 6, 9, 12, 15, 18] if mode == "full" else [])
    for item, chunk in zip(emits, chunks, strict=True):
        data = bytes([item.seq]) * 1000
        assert item.crc == crc(data)  # the message's, digest or not
        if item.digest:
            assert item.length == wire.DIGEST_BYTES and chunk == xxhash.xxh3_128_digest(data)
        else:
            assert item.length == len(data) and chunk == data


def test_frames_a_node_reads_from_the_bulks_go_in_full():
    data = lossy_config(1.0).model_dump(by_alias=True)
    data["recording"]["mode"] = "none"
    # the guidance feeds nothing: a sink, it reads the sensor's bulks
    data["graph"]["edges"] = [e for e in data["graph"]["edges"]
                              if not e["from"].startswith("guidance.")]
    config = ScenarioConfig.model_validate(data)
    assert PeerSchedule(resolve_graph(config), "sensor").bulk_read_ports == {"frame"}
    emits = [i for _, _, e in _sensor_bulks(config, 5) for i in e]
    assert len(emits) == 5 and not any(i.digest for i in emits)


def test_a_node_refuses_a_digest_where_a_message_to_it_is_due():
    guidance = PeerSchedule(resolve_graph(lossy_config(0.3)), "guidance")
    item = wire.Item("frame", 0, 0, wire.DIGEST_BYTES, 0, digest=True)
    head = wire.BatchHeader(33_333_333, 0, [item], [
        wire.FateItem(1, 0, 0, 0.0, "delivered", "ideal", 0.02)])
    with pytest.raises(Rejected, match="envelope: a digest where a message"):
        guidance.receive("sensor", head, [bytes(wire.DIGEST_BYTES)], _read)
    assert guidance.progress["sensor"] == 0
