"""`make bench`'s plumbing: the target-line format (benchmarks/targets.py) and the table of
every target that benchmarks/bench_all.py gathers from the scripts' output."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench_all  # noqa: E402
from targets import target  # noqa: E402


def test_a_target_line_says_value_bound_and_verdict():
    assert target("ratio", 0.91, ">=", 0.8) == "TARGET ratio: 0.91 (target >= 0.80) PASS"
    assert target("ratio", 0.79, ">=", 0.8).endswith("MISS")
    assert target("overhead", 26.1, "<=", 50.0, fmt=".1f", unit=" us") == (
        "TARGET overhead: 26.1 us (target <= 50.0 us) PASS")
    assert target("wall / steps", 1.3, "<=", 1.3).endswith("PASS")  # the bound is met
    assert target("efficiency", 0.8462, ">=", 0.85) == (
        "TARGET efficiency: 0.8462 (target >= 0.85) MISS")  # not "0.85 ... MISS"
    with pytest.raises(KeyError):
        target("x", 1.0, "<", 2.0)


SCRIPT = """import sys
print("some figure 1.23")
print("TARGET good: 2.00 (target >= 1.00) PASS")
print("  indented legacy line: ratio 3.1 MISS")
sys.exit(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
"""


def test_the_table_gathers_every_target_and_a_failed_script(tmp_path, monkeypatch, capsys):
    (tmp_path / "one.py").write_text(SCRIPT)
    (tmp_path / "quiet.py").write_text("print('nothing to judge')\n")
    monkeypatch.setattr(bench_all, "HERE", tmp_path)
    monkeypatch.setattr(bench_all, "SCRIPTS", [("one.py", [], ["3"]), ("quiet.py", [], [])])
    monkeypatch.setattr(sys, "argv", ["bench_all.py"])
    assert bench_all.main() == 0
    out = capsys.readouterr().out
    table = out[out.index("=== every target"):]
    assert "  good: 2.00 (target >= 1.00) PASS" in table
    assert "  indented legacy line: ratio 3.1 MISS" in table
    assert "some figure" not in table and "quiet.py" in table and "(no target lines" in table
    assert table.rstrip().endswith("1 PASS, 1 MISS")
    monkeypatch.setattr(sys, "argv", ["bench_all.py", "--quick"])  # one.py exits 3
    assert bench_all.main() == 1
    assert "one.py" in capsys.readouterr().out.split("=== every target")[1].split("FAILED")[0]
