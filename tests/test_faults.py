"""Faults as data in simulated time (cpsnav.faults): their config, their semantics on the
in-process bus, and the same content over Zenoh."""

from pathlib import Path

import numpy as np
import pytest

from channel.config import ChannelConfig
from channel.link import Link
from cpsnav import api
from cpsnav.config import validate_scenario
from cpsnav.errors import ConfigError, Rejected
from cpsnav.faults import FaultyNode, crc, edge_faults, events, flip_bits
from cpsnav.messages import DepthFrame, encode
from cpsnav.node import Delivery, Emit, Node
from cpsnav.record.read import read_run
from cpsnav.runtime.inbound import check_crc, corrupted_delivery

ROOT = Path(__file__).resolve().parent.parent
RESTART = ROOT / "configs/faults/controller_restart.yaml"
CMD, FRAME = "controller.cmd->plant.cmd", "sensor.frame->guidance.frame"


def _scenario(*faults: dict, **run) -> dict:
    return {"faults": list(faults), "run": {"duration_s": 10.0, **run}}


@pytest.mark.parametrize("fault, message", [
    ({"kind": "crash", "node": "nobody", "at_s": 1.0}, "no node 'nobody'"),
    ({"kind": "crash", "node": "plant", "at_s": 1.0}, "the plant"),
    ({"kind": "crash", "node": "controller", "at_s": 2.0, "restart_s": 1.0}, "after at_s"),
    ({"kind": "stall", "node": "guidance", "at_s": 12.0, "for_s": 1.0}, "not within the run"),
    ({"kind": "partition", "edge": "a.b->c.d", "at_s": 1.0, "for_s": 1.0}, "no edge"),
    ({"kind": "corrupt", "edge": CMD, "at_s": 1.0, "for_s": 1.0, "bits": 33}, "bits"),
    ({"kind": "reorder", "edge": CMD, "at_s": 1.0, "for_s": 1.0}, "delay_s"),
    ({"kind": "duplicate", "edge": CMD, "at_s": 1.0, "for_s": 1.0, "p": 0}, "p"),
    ({"kind": "explode", "node": "controller", "at_s": 1.0}, "kind"),
])
def test_a_bad_fault_is_a_config_error_naming_it(fault, message):
    with pytest.raises(ConfigError, match=message) as e:
        validate_scenario("s.yaml", _scenario(fault))
    assert "s.yaml" in str(e.value) and "faults" in str(e.value)


def test_faults_over_zenoh_in_realtime_are_refused_before_anything_starts():
    fault = {"kind": "stall", "node": "guidance", "at_s": 1.0, "for_s": 1.0}
    with pytest.raises(ConfigError, match="lockstep"):
        validate_scenario("s.yaml", _scenario(fault, mode="realtime", transport="zenoh"))
    validate_scenario("s.yaml", _scenario(fault, mode="realtime", transport="inproc"))


# --- node faults -------------------------------------------------------------------------


class Counter(Node):
    """Emits nothing; remembers how many steps it ran and every inbox it got."""

    builds = 0

    def __init__(self):
        super().__init__("counter", 10.0)
        Counter.builds += 1
        self.steps, self.inboxes = 0, []

    def step(self, t_ns, inbox, rng):
        self.steps += 1
        self.inboxes.append((t_ns, [d.seq for d in inbox]))
        return [Emit("out", None)]


def _drive(node, n_steps=10):
    out = []
    for k in range(n_steps):
        t = k * 100_000_000
        out.append(node.step(t, [Delivery("in", t, k, None)], np.random.default_rng(0)))
    return out


def _faulty(fault: dict) -> FaultyNode:
    """A Counter with `fault`; Counter.builds counts from 0."""
    Counter.builds = 0
    return FaultyNode(Counter(), Counter, validate_scenario("s", _scenario(fault)).faults)


def test_a_crash_loses_state_and_inbox_and_a_restart_builds_the_node_anew():
    node = _faulty({"kind": "crash", "node": "controller", "at_s": 0.3, "restart_s": 0.6})
    emits = _drive(node)
    assert [len(e) for e in emits] == [1, 1, 1, 0, 0, 0, 1, 1, 1, 1]  # down at 0.3-0.5 s
    assert Counter.builds == 2 and node.missed == 3
    assert node.inner.steps == 4  # the new node's steps only: the old state is gone
    assert node.inner.inboxes[0] == (600_000_000, [6])  # what came while down is lost


def test_a_crash_without_restart_lasts_to_the_end():
    node = _faulty({"kind": "crash", "node": "controller", "at_s": 0.5})
    assert [len(e) for e in _drive(node)] == [1] * 5 + [0] * 5 and node.missed == 5


def test_a_stall_keeps_state_and_inbox_for_its_first_step_after():
    node = _faulty({"kind": "stall", "node": "guidance", "at_s": 0.2, "for_s": 0.3})
    emits = _drive(node)
    assert [len(e) for e in emits] == [1, 1, 0, 0, 0, 1, 1, 1, 1, 1]
    assert Counter.builds == 1 and node.missed == 3 and node.inner.steps == 7
    assert node.inner.inboxes[2] == (500_000_000, [2, 3, 4, 5])


# --- edge faults -------------------------------------------------------------------------


def _records(faults: list[dict], n: int = 200, seed: int = 4):
    """(faulted, plain) records of n messages at 10 Hz on a lossy link."""
    config = validate_scenario("s", {"faults": faults, "run": {"duration_s": 30.0,
                                                              "seed": seed}})
    channel = ChannelConfig.model_validate({"loss": [{"kind": "bernoulli", "p": 0.2}]})
    faulty, plain = Link(CMD, channel, seed), Link(CMD, channel, seed)
    ef = edge_faults(seed, config.faults)[CMD]
    out = [(ef.apply(faulty.send(k / 10)), plain.send(k / 10)) for k in range(n)]
    return out


def test_a_partition_drops_what_is_sent_in_its_window_and_leaves_the_channel_draws_alone():
    pairs = _records([{"kind": "partition", "edge": CMD, "at_s": 5.0, "for_s": 2.0}])
    for k, (recs, plain) in enumerate(pairs):
        (rec,) = recs
        if 50 <= k < 70 and plain.delivered:
            assert (rec.fate, rec.state, rec.t_deliver) == ("dropped", "partition", None)
        else:
            assert rec == plain  # outside the window (and lost anyway): as without the fault
    assert sum(recs[0].state == "partition" for recs, _ in pairs) > 10


def test_duplicate_reorder_and_corrupt_mark_the_records_they_hit():
    pairs = _records([
        {"kind": "duplicate", "edge": CMD, "at_s": 1.0, "for_s": 1.0, "gap_s": 0.05},
        {"kind": "reorder", "edge": CMD, "at_s": 3.0, "for_s": 1.0, "delay_s": 0.25},
        {"kind": "corrupt", "edge": CMD, "at_s": 5.0, "for_s": 1.0}])
    for k, (recs, plain) in enumerate(pairs):
        if not plain.delivered or not (10 <= k < 20 or 30 <= k < 40 or 50 <= k < 60):
            assert recs == [plain]
        elif k < 20:
            assert recs[0] == plain and recs[1].state == "duplicate"
            assert recs[1].t_deliver == plain.t_deliver + 0.05 and recs[1].seq == plain.seq
        elif k < 40:
            assert recs[0].state == "reorder" and recs[0].t_deliver == plain.t_deliver + 0.25
        else:
            assert recs[0].state == "corrupt" and recs[0].t_deliver == plain.t_deliver


def test_p_picks_messages_from_the_faults_own_seeded_generator():
    fault = [{"kind": "duplicate", "edge": CMD, "at_s": 0.0, "for_s": 20.0, "p": 0.3}]
    picks = [[len(r) == 2 for r, plain in _records(fault) if plain.delivered] for _ in range(2)]
    assert picks[0] == picks[1]  # the same messages every time
    other = [len(r) == 2 for r, plain in _records(fault, seed=5) if plain.delivered]
    assert picks[0] != other and 0.15 < np.mean(picks[0]) < 0.45


def test_flipped_bits_lie_within_32_consecutive_bits_and_the_crc_rejects_every_one():
    # bit i is bit i % 8 of byte i // 8: the order in which zlib's (reflected) CRC-32 reads them
    frame = DepthFrame(0.0, np.arange(424 * 512, dtype=np.uint16).reshape(424, 512) % 4000)
    data = encode(frame)
    for seq in range(300):
        bits = 1 + seq % 32
        flipped = flip_bits(data, bits, 7, FRAME, seq)
        diff = np.flatnonzero(np.unpackbits(np.frombuffer(bytes(
            a ^ b for a, b in zip(data, flipped, strict=True)), dtype=np.uint8), bitorder="little"))
        assert len(diff) == bits and diff[-1] - diff[0] < 32
        with pytest.raises(Rejected, match="checksum"):
            check_crc(flipped, crc(data))
    corrupted_delivery(frame, 32, 7, FRAME, 0)  # raises if the check let it through


def test_the_crc_is_zlibs_crc32_computed_by_zlib_ng():
    import zlib

    from zlib_ng import zlib_ng  # the extra `fast` (make install): missing, this fails

    from cpsnav import faults

    assert faults._crc32 is zlib_ng.crc32
    rng = np.random.default_rng(5)
    frame = encode(DepthFrame(0.5, rng.integers(0, 8000, (424, 512), dtype=np.uint16)))
    for data in (b"", b"a", rng.bytes(1000), frame, frame[:-3]):
        assert crc(data) == zlib.crc32(data)


def test_fault_events_are_each_faults_start_and_end_in_time_order():
    config = validate_scenario("s", _scenario(
        {"kind": "partition", "edge": CMD, "at_s": 2.0, "for_s": 1.0},
        {"kind": "crash", "node": "controller", "at_s": 1.0}))
    assert [(e.t_ns, e.kind, e.phase) for e in events(config.faults)] == [
        (1_000_000_000, "crash", "start"), (2_000_000_000, "partition", "start"),
        (3_000_000_000, "partition", "end")]


# --- whole runs --------------------------------------------------------------------------


def test_controller_restart_is_deterministic_recorded_and_the_same_over_zenoh(tmp_path):
    config = api.load_scenario(RESTART)
    runs = {name: api.run(config, tmp_path / name, transport=t)
            for name, t in (("inproc", "inproc"), ("again", "inproc"), ("zenoh", "zenoh"))}
    hashes = {name: s.content_hash for name, s in runs.items()}
    assert len(set(hashes.values())) == 1, hashes
    summaries = {name: s.data for name, s in runs.items()}
    faults = summaries["zenoh"]["faults"]
    assert faults == summaries["inproc"]["faults"]
    assert faults["missed_steps"] == {"controller": 10}  # 10 Hz steps in [6, 7) s
    assert faults["messages"] == {CMD: {"partition": 5}, FRAME: {"corrupt": 15}}
    assert faults["rejected"] == {FRAME: 15}  # every corrupted frame, at the guidance
    holds = summaries["inproc"]["monitor"]["loss_holds"]
    crash_hold = next(h for h in holds if 5.8 < h["start_s"] < 6.0)
    assert crash_hold["length_s"] >= 1.0  # no command while the controller was down
    rec = read_run(tmp_path / "zenoh/run.mcap")
    assert [(round(e["t"], 3), e["kind"], e["phase"]) for e in rec.of_schema(
        "cpsnav.FaultEvent")] == [(6.0, "crash", "start"), (7.0, "crash", "end"),
                                  (12.0, "partition", "start"), (12.5, "partition", "end"),
                                  (20.0, "corrupt", "start"), (20.5, "corrupt", "end")]
    cmds = [t / 1e9 for t, _ in rec.messages["/controller/cmd"]]
    assert not [t for t in cmds if 6.0 <= t < 7.0] and any(7.0 <= t < 7.2 for t in cmds)


def test_stall_duplicate_and_reorder_give_one_hash_on_both_buses(tmp_path):
    config = api.load_scenario(ROOT / "configs/paper/fig20_burst_loss.yaml", [
        "run.duration_s=8",
        "faults=[{kind: stall, node: guidance, at_s: 2.0, for_s: 0.5},"
        f" {{kind: duplicate, edge: '{CMD}', at_s: 1.0, for_s: 2.0, p: 0.5, gap_s: 0.01}},"
        f" {{kind: reorder, edge: '{FRAME}', at_s: 3.0, for_s: 2.0, p: 0.3, delay_s: 0.07}}]"])
    a = api.run(config, tmp_path / "inproc", transport="inproc")
    b = api.run(config, tmp_path / "zenoh", transport="zenoh")
    assert a.content_hash == b.content_hash and a.data["faults"] == b.data["faults"]
    marked = a.data["faults"]["messages"]
    assert 0 < marked[CMD]["duplicate"] < 20 and 0 < marked[FRAME]["reorder"] < 60
    assert a.data["faults"]["missed_steps"] == {"guidance": 15}  # 30 Hz steps in [2, 2.5) s
    assert a.data["links"][CMD]["sent"] == 81  # steps 0-8 s at 10 Hz: a copy is not sent
    plain = api.run(api.load_scenario(ROOT / "configs/paper/fig20_burst_loss.yaml",
                                      ["run.duration_s=8"]), tmp_path / "plain",
                    transport="inproc")
    assert plain.content_hash != a.content_hash
