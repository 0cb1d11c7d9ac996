"""Where two runs part: `cpsnav verify` reruns a recorded run, `cpsnav diff` compares two, both
naming the first differing message and field (cpsnav.record.divergence, cpsnav.replay)."""

import argparse
import json
import math
import platform
import shutil
from pathlib import Path

import orjson
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import cpsnav
from cpsnav.cli import diff as diff_cli
from cpsnav.cli import verify as verify_cli
from cpsnav.errors import ConfigError
from cpsnav.record.divergence import (
    ABSENT,
    CONTENT,
    MISSING_IN_B,
    Divergence,
    compare_runs,
    first_digest_divergence,
    first_field,
    stream_digests,
)
from cpsnav.record.read import read_run
from cpsnav.replay import NO_VERSIONS, stored_versions, verify, version_warnings
from cpsnav.versions import versions

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs/paper/fig20_burst_loss.yaml"
SETS = ["run.duration_s=3", "run.transport=inproc"]


def _run(out: Path) -> Path:
    """fig20 for 3 s in-process into `out`, with its config.json (written if the run left
    none)."""
    config = cpsnav.load_scenario(FIG20, sets=SETS)
    assert cpsnav.run(config, out).completed
    if not (out / "config.json").exists():
        (out / "config.json").write_text(config.model_dump_json(by_alias=True))
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return _run(tmp_path_factory.mktemp("divergence") / "run")


@pytest.fixture
def copy(run_dir, tmp_path) -> Path:
    """A copy of the run's folder, free to change."""
    return Path(shutil.copytree(run_dir, tmp_path / "copy",
                                ignore=shutil.ignore_patterns("verify")))


def _cli(*argv: str) -> int:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    diff_cli.register(sub)
    verify_cli.register(sub)
    args = p.parse_args(argv)
    return args.handler(args)


def _edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def _rewrite_mcap(src: Path, dst: Path, change) -> None:
    """Copy run.mcap `src` to `dst` with the mcap library, every message's data through
    change(topic, log_time, data); schemas, channels, metadata and message order kept."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
        writer = Writer(out)
        writer.start(header.profile, header.library)
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data)
                   for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding,
                                                 schemas[c.schema_id], c.metadata)
                    for cid, c in summary.channels.items()}
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            writer.add_message(channels[channel.id], msg.log_time,
                               change(channel.topic, msg.log_time, msg.data),
                               msg.publish_time, msg.sequence)
        writer.finish()


def _nudge_truth_x(topic: str, log_time: int, data: bytes) -> bytes:
    """/plant/truth at 1.5 s with x + 1e-6; every other message as it was."""
    if topic != "/plant/truth" or log_time != 1_500_000_000:
        return data
    obj = json.loads(data)
    obj["x"] += 1e-6
    return orjson.dumps(obj)


# --- verify -------------------------------------------------------------------------------------


def test_verify_reproduces_an_untouched_run(run_dir, capsys):
    stored = json.loads((run_dir / "summary.json").read_text())["content_hash"]
    assert _cli("verify", str(run_dir)) == 0
    assert capsys.readouterr().out == f"equal: content_hash {stored}\n"


def test_verify_of_a_changed_seed_names_the_first_recorded_noisy_frame(copy, capsys):
    _edit_json(copy / "config.json", lambda c: c["run"].update(seed=2))
    _edit_json(copy / "summary.json", lambda s: s.update(versions={
        "python": platform.python_version(), "numpy": "0.0.1"}))
    result = verify(copy)
    assert not result.equal and result.hash_stored != result.hash_rerun
    assert result.version_warnings == [
        f"numpy 0.0.1 recorded, {versions(('numpy',))['numpy']} now: the rerun may differ"]
    # The seed reaches the recording first through the depth camera: the sensor node draws
    # its NoiseBank (and each frame's window into it) from named_rng(seed, "sensor") at its
    # first step, t = 0, and frame 0 is recorded (seq 0 is a multiple of depth_every_n = 6).
    # Nothing else at t = 0 draws from the seed (fig20's losses are fixed outage windows, the
    # plant and controller draw nothing), and in 3 s the mm-level noise does not change the
    # guidance's course, so every later record of the run is the same too. The frame's first
    # 77 pixels (row 0, beyond range: 0 mm, no noise) agree, so `data` differs from base64
    # char 206 on.
    first = result.diff.first
    assert (first.topic, first.t_s, first.seq, first.field) == ("/sensor/frame", 0.0, 0, "data")
    assert first.a.startswith("from char 206: ") and first.a != first.b
    assert {t: n[2] for t, n in result.diff.per_topic.items() if n[2]} == {"/sensor/frame": 16}

    assert _cli("verify", str(copy)) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("warning: numpy 0.0.1 recorded")  # before the rerun's result
    assert "first divergence: /sensor/frame at t = 0.0 s, seq 0, field data" in lines
    assert "  /sensor/frame  16 / 16 / 16" in lines


@pytest.mark.parametrize("name, damage", [
    ("config.json", lambda p: p.unlink()),
    ("config.json", lambda p: _edit_json(p, lambda c: c["run"].update(seed=-1))),
    ("summary.json", lambda p: p.write_text("{not json")),
    ("summary.json", lambda p: _edit_json(p, lambda s: s.pop("content_hash"))),
], ids=["no-config", "bad-config", "summary-not-json", "summary-no-hash"])
def test_verify_refuses_a_run_folder_without_its_files(copy, name, damage):
    damage(copy / name)
    with pytest.raises(ConfigError, match=str(copy / name)):
        _cli("verify", str(copy))
    assert not (copy / "verify").exists()


@pytest.mark.parametrize("out", [".", "..", "elsewhere"])
def test_verify_replaces_only_a_run_folder(copy, out):
    (copy / "elsewhere").mkdir()
    (copy / "elsewhere" / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not replaced|would replace the run"):
        verify(copy, out=copy / out)
    assert (copy / "run.mcap").exists() and (copy / "elsewhere" / "notes.txt").exists()


def test_versions_come_from_the_recording_when_the_summary_has_none(run_dir, copy):
    versions = stored_versions(run_dir, {})
    assert versions["python"] == platform.python_version() and "config" not in versions
    assert version_warnings(versions) == []
    assert version_warnings({"python": "2.7.0"}) == [
        f"python 2.7.0 recorded, {platform.python_version()} now: the rerun may differ"]
    libc = " ".join(platform.libc_ver())  # the math functions are the C library's
    assert versions["libc"] == libc and version_warnings({"libc": libc}) == []
    assert version_warnings({"libc": "glibc 2.17", "numpy": versions["numpy"]}) == [
        f"libc glibc 2.17 recorded, {libc} now: the rerun may differ"]
    (copy / "run.mcap").unlink()
    assert version_warnings(stored_versions(copy, {})) == [NO_VERSIONS]


# --- diff ---------------------------------------------------------------------------------------


def test_diff_finds_one_planted_field(run_dir, copy, capsys):
    _rewrite_mcap(run_dir / "run.mcap", copy / "run.mcap", _nudge_truth_x)
    result = compare_runs(run_dir, copy)
    truth = read_run(run_dir / "run.mcap").messages["/plant/truth"]
    x = next(m["x"] for t, m in truth if t == 1_500_000_000)
    assert result.first == Divergence("/plant/truth", 1.5, 150, "x", x, x + 1e-6)
    assert {t: n[2] for t, n in result.per_topic.items()} == {
        t: int(t == "/plant/truth") for t in result.per_topic}
    assert not result.equal
    assert _cli("diff", str(run_dir), str(copy)) == 1
    out = capsys.readouterr().out
    assert "first divergence: /plant/truth at t = 1.5 s, seq 150, field x\n" in out
    assert "  /plant/truth  1 / 301 / 301\n" in out


def test_two_runs_of_one_config_do_not_differ(run_dir, tmp_path, capsys):
    again = _run(tmp_path / "again")
    result = compare_runs(run_dir, again)
    assert result.equal and result.first is None
    assert all(n_a == n_b > 0 and k == 0 for n_a, n_b, k in result.per_topic.values())
    assert "/scene" in result.per_topic and "/sensor/frame" in result.per_topic
    assert _cli("diff", str(run_dir), str(again)) == 0
    assert capsys.readouterr().out == "no difference\n"


# --- digests ------------------------------------------------------------------------------------


def test_golden_digests_name_the_first_changed_message(run_dir, copy):
    golden = stream_digests(run_dir)
    assert first_digest_divergence(golden, run_dir) is None
    assert all(len(d) == 12 for rows in golden.values() for d in rows)
    _rewrite_mcap(run_dir / "run.mcap", copy / "run.mcap", _nudge_truth_x)
    found = first_digest_divergence(golden, copy)
    assert (found.topic, found.t_s, found.seq, found.field) == ("/plant/truth", 1.5, 150,
                                                                CONTENT)
    assert found.a == golden["/plant/truth"][150] != found.b
    longer = {**golden, "/scene": [*golden["/scene"], "0" * 12]}
    assert first_digest_divergence(longer, run_dir) == Divergence(
        "/scene", 0.0, 1, MISSING_IN_B, "0" * 12, None)


# --- fields -------------------------------------------------------------------------------------


@pytest.mark.parametrize("a, b, found", [
    ({"x": 1.0, "y": None}, {"x": 1.0, "y": None}, None),
    ({"x": math.nan}, {"x": math.nan}, None),
    ({"pose": {"position": {"x": 0.0, "y": 1.0}}}, {"pose": {"position": {"x": 0.0, "y": 2.0}}},
     ("pose.position.y", 1.0, 2.0)),
    ({"x": 0.0}, {"x": -0.0}, ("x", 0.0, -0.0)),
    ({"n": 1}, {"n": 1.0}, ("n", 1, 1.0)),
    ({"e": [{"c": [1, 2]}]}, {"e": [{"c": [1, 3]}]}, ("e[0].c[1]", 2, 3)),
    ({"e": [1]}, {"e": [1, 2]}, ("e[1]", ABSENT, 2)),
    ({"x": 1}, {"x": 1, "y": 2}, ("y", ABSENT, 2)),
])
def test_first_field_compares_exactly(a, b, found):
    assert first_field(a, b) == found
