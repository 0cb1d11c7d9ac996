"""The recorder's encodings and file format: message JSON, the canonical fate text, the depth
scaling, the content hash by its definition, and run.mcap's indexes, statistics and CRCs."""

import dataclasses
import hashlib
import io
import json
import math
from collections import Counter

import cv2
import numpy as np
import pytest
import xxhash
import zstandard
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader
from test_record import TIMING, config, feed, loss_hold, monitor_sample, stream

from channel.records import FATES, FateRecord
from cpsnav import messages as m
from cpsnav.record import Recorder, mcap_out, mcap_writer
from cpsnav.record.hashing import ContentHash, fate_text

FLAT = [
    m.Pose(0.1, 1.0, -2.0, 0.3),
    m.Desired(0.2, 0.5, -0.01, 12.5, True),
    m.Command(0.3, 0.4, 1e-5),
    m.Odometry(0.4, 1.0, 2.0, 3.0, 0.5, -0.25),
    m.Truth(0.5, 1.0, 2.0, 0.1, 0.5, 0.0, -1.0, -1.0, 0.5, 0.0, False, math.inf),
    m.Reference(0.6, 1.0, 2.0, 0.1, 0.5, 0.0, 0.01, -0.02, 0.03, 0.4, 0.1),
    m.Collision(0.7, 1.0, 2.0, 3),
    monitor_sample(0.8, s1=0.2, z1=0.1, judged=True, rhs56=0.3, fail_paper=True),
    loss_hold(t=0.9, start_s=0.2, samples=7, watchdog_fired=True, recovery_s=0.1),
]


def _field_values(msg) -> dict:
    return {f.name: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for f in dataclasses.fields(msg) for v in [getattr(msg, f.name)]}


@pytest.mark.parametrize("msg", FLAT, ids=lambda msg: type(msg).__name__)
def test_flat_message_json_is_its_fields_in_schema_order(msg):
    obj = json.loads(mcap_out.message_data(msg))
    assert obj == _field_values(msg)  # non-finite floats as null
    schema = mcap_out.SCHEMAS[f"cpsnav.{type(msg).__name__}"]
    assert list(obj) == list(schema["properties"])  # no array left out: every field is scalar
    numpy_fields = dataclasses.replace(msg, t=np.float64(msg.t))
    assert mcap_out.message_data(numpy_fields) == mcap_out.message_data(msg)


def _reference_text(record: FateRecord) -> str:
    return json.dumps(record.to_dict(), sort_keys=True, separators=(",", ":"))


_TIMES = st.floats() | st.integers(-10, 10) | st.floats().map(np.float64)


@given(st.builds(FateRecord, link=st.text(), seq=st.integers(), t_send=_TIMES,
                 fate=st.sampled_from(FATES), state=st.text(), t_deliver=st.none() | _TIMES))
def test_fate_text_is_the_sorted_compact_json(record):
    assert fate_text(record) == _reference_text(record)


def test_fate_text_of_chosen_records():
    for record in (FateRecord("controller.cmd->plant.cmd", 7, 4.1, "dropped", "bad"),
                   FateRecord("plant.pose->sensor.pose", 0, 0.0, "delivered", "s", 1e-05),
                   FateRecord("a->b", 2**40, 1e16, "late", "gé\"\\", 123456.789),
                   FateRecord("a->b", 1, math.inf, "dropped", "s"),
                   FateRecord("a->b", 1, 0.5, "late", "s", -math.inf),
                   FateRecord("a->b", 1, 0.5, "late", "s", math.nan)):
        assert fate_text(record) == _reference_text(record)


@pytest.mark.parametrize("shape", [(424, 512), (30, 40), (7, 3), (1, 1)])
def test_scaled_depth_is_opencv_nearest_neighbour(shape):
    depth = np.random.default_rng(3).integers(0, 65536, shape, dtype=np.uint16)
    h, w = shape
    for scale in [*np.linspace(0.01, 1.0, 100), 1 / 3, 2 / 3, 0.999]:
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        expected = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST)
        np.testing.assert_array_equal(mcap_out.scaled_depth(depth, scale), expected,
                                      err_msg=f"scale {scale}")


def test_content_hash_by_its_definition_also_when_read_midway():
    big = [bytes([k]) * ((1 << 16) + k) for k in range(3)]
    emits = [(20, "sensor", "frame", 1, big[1]), (10, "sensor", "frame", 0, big[0]),
             (10, "plant", "pose", 0, b"\x01small"), (30, "sensor", "frame", 2, big[2])]
    fates = [FateRecord("b->c", 1, 0.5, "dropped", "bad"),
             FateRecord("a->b", 3, 0.25, "delivered", "good", 0.3)]

    def expected(n_emits: int, n_fates: int) -> str:
        lines = [f"emit\t{t}\t{node}\t{port}\t{seq}\t{xxhash.xxh3_128_hexdigest(p)}\n"
                 for t, node, port, seq, p in sorted(emits[:n_emits])]
        lines += [f"fate\t{_reference_text(r)}\n"
                  for r in sorted(fates[:n_fates], key=lambda r: (r.link, r.seq))]
        return hashlib.sha256("".join(lines).encode()).hexdigest()

    h = ContentHash()
    for *head, payload in emits[:3]:
        h.add_emit(*head, (payload,))
    assert h.add_fate(fates[0]) == _reference_text(fates[0])
    assert h.hexdigest() == expected(3, 1)
    *head, payload = emits[3]  # after the read, the payload in two parts
    h.add_emit(*head, (payload[:5], np.frombuffer(payload[5:], np.uint8)))
    h.add_fate(fates[1])
    assert h.hexdigest() == expected(4, 2)


def _first_record(data: bytes):
    return next(iter(StreamReader(io.BytesIO(data), skip_magic=True, emit_chunks=True).records))


def test_mcap_indexes_statistics_and_crcs(tmp_path, monkeypatch):
    """Many small chunks: every message index entry points at its message, the statistics
    count what the file holds, every CRC checks and the indexed reader gives it all."""
    monkeypatch.setattr(mcap_writer, "CHUNK_SIZE", 4096)
    rec = Recorder(tmp_path, config(), {})
    feed(rec, stream())
    rec.finish("completed", None, TIMING)
    data = rec.mcap_path.read_bytes()
    with open(rec.mcap_path, "rb") as f:
        messages = [r for r in StreamReader(f, validate_crcs=True).records
                    if isinstance(r, Message)]
    with open(rec.mcap_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        indexed = [(c.id, msg.log_time, msg.sequence, msg.data)
                   for _, c, msg in reader.iter_messages()]
    stats = summary.statistics
    times = [msg.log_time for msg in messages]
    assert stats.message_count == len(messages) == len(indexed)
    assert stats.channel_message_counts == Counter(msg.channel_id for msg in messages)
    assert (stats.message_start_time, stats.message_end_time) == (min(times), max(times))
    assert stats.chunk_count == len(summary.chunk_indexes) > 10
    assert (stats.schema_count, stats.channel_count) == (len(summary.schemas),
                                                         len(summary.channels))
    assert [t for _, t, _, _ in indexed] == sorted(times)  # log-time order by the indexes
    assert sorted(indexed) == sorted((msg.channel_id, msg.log_time, msg.sequence, msg.data)
                                     for msg in messages)
    entries = 0
    for ci in summary.chunk_indexes:
        chunk = _first_record(data[ci.chunk_start_offset:ci.chunk_start_offset + ci.chunk_length])
        assert isinstance(chunk, Chunk) and chunk.compression == "zstd"
        raw = zstandard.ZstdDecompressor().decompress(chunk.data,
                                                      max_output_size=chunk.uncompressed_size)
        for channel_id, offset in ci.message_index_offsets.items():
            index = _first_record(data[offset:])
            assert isinstance(index, MessageIndex) and index.channel_id == channel_id
            for log_time, at in index.records:
                msg = _first_record(raw[at:])
                assert (msg.channel_id, msg.log_time) == (channel_id, log_time)
                assert ci.message_start_time <= log_time <= ci.message_end_time
                entries += 1
    assert entries == len(messages)


def test_encoded_parts_are_the_encoding_and_leave_a_frame_uncopied():
    frame = m.DepthFrame(0.5, np.arange(12, dtype=np.uint16).reshape(3, 4))
    head, depth = m.encoded_parts(frame)
    assert head + depth.tobytes() == m.encode(frame)
    assert np.shares_memory(depth, frame.depth_mm)
    pose = m.Pose(0.1, 1.0, 2.0, 0.3)
    assert m.encoded_parts(pose) == (m.encode(pose),)
