"""The pytest plugin cpsnav.testing, loaded by its entry point in a pytest subprocess:
`cpsnav_run` and `expect` (passing, failing with path, actual value and run folder, an unknown
path), and `cpsnav_golden` (a missing entry, --cpsnav-update-golden, a rerun, a drift naming
its first divergence, a version change, the ini option)."""

import json
import re
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
SHORT = "run.duration_s=2"
EARLY_OUTAGE = ("graph.edges[controller.cmd->plant.cmd].channel.loss="
                "[{kind: outages, windows: [[1.0, 1.5]]}]")
UPDATE = "--cpsnav-update-golden"


def _expect_test(pytester: pytest.Pytester, *expressions: str) -> None:
    """A test file that runs fig20 for 2 s and expects `expressions` on its summary."""
    pytester.makepyfile(test_run=f"""
        from cpsnav.testing import expect

        def test_fig20(cpsnav_run):
            expect(cpsnav_run({str(FIG20)!r}, {SHORT!r}), *{expressions!r})
    """)


def _golden_test(pytester: pytest.Pytester, *sets: str) -> None:
    """A test file that checks fig20 (2 s, with `sets`) against the golden entry "fig20"."""
    pytester.makepyfile(test_golden=f"""
        def test_fig20(cpsnav_run, cpsnav_golden):
            cpsnav_golden.check("fig20", cpsnav_run({str(FIG20)!r}, {SHORT!r}, *{sets!r}))
    """)


def _run_folder(output: str) -> Path:
    """The run folder a failure message names."""
    m = re.search(r"\(run (\S+-fig20_burst_loss-seed1)\)", output)
    assert m is not None, output
    return Path(m[1])


def test_the_entry_point_registers_the_option_and_ini(pytester):
    out = pytester.runpytest_subprocess("--help").stdout.str()
    assert UPDATE in out
    assert "cpsnav_golden_file" in out


def test_passing_expectations_pass(pytester):
    _expect_test(pytester, "collided == false", "status == completed and min_clearance_m > 0.1")
    pytester.runpytest_subprocess().assert_outcomes(passed=1)


def test_a_failing_expectation_names_path_expected_actual_and_run_folder(pytester):
    _expect_test(pytester, "collided == false", "min_clearance_m > 5")
    result = pytester.runpytest_subprocess()
    result.assert_outcomes(failed=1)
    out = result.stdout.str()
    summary = json.loads((_run_folder(out) / "summary.json").read_text())
    assert "1 of 2 cpsnav expectations failed" in out
    assert f"min_clearance_m: expected > 5, actual {summary['min_clearance_m']}" in out
    result.stdout.re_match_lines([r".*PASS  collided == false\s+actual false",
                                  r".*FAIL  min_clearance_m > 5\s+actual \d"])


def test_an_unknown_path_fails_saying_so(pytester):
    _expect_test(pytester, "monitor.nope == 1")
    result = pytester.runpytest_subprocess()
    result.assert_outcomes(failed=1)
    out = result.stdout.str()
    assert "cpsnav expectation refused" in out
    assert "summary path monitor.nope: no 'nope'" in out
    assert (_run_folder(out) / "summary.json").is_file()


def test_golden_missing_update_rerun_and_drift(pytester):
    golden = pytester.path / "cpsnav_golden.json"
    _golden_test(pytester)
    missing = pytester.runpytest_subprocess()
    missing.assert_outcomes(failed=1)
    missing.stdout.fnmatch_lines([f"*no entry in {golden}; run `pytest {UPDATE}`*"])

    pytester.runpytest_subprocess(UPDATE).assert_outcomes(passed=1)
    entry = json.loads(golden.read_text())["fig20"]
    assert list(entry) == ["content_hash", "digests", "versions"]
    assert entry["digests"]["/controller/cmd"]
    pytester.runpytest_subprocess().assert_outcomes(passed=1)

    _golden_test(pytester, EARLY_OUTAGE)  # the first command lost: the one sent at 1.0 s
    drift = pytester.runpytest_subprocess()
    drift.assert_outcomes(failed=1)
    drift.stdout.fnmatch_lines([
        "*cpsnav golden 'fig20': the content hash changed*",
        f"*golden {entry['content_hash']}",
        "*now    *",
        "*first divergence: /channel/fates at t=1.000 s*",
        f"*`pytest {UPDATE}` refreshes {golden}",
    ])
    assert "versions differ" not in drift.stdout.str()


def test_golden_drift_names_changed_versions(pytester):
    golden = pytester.path / "cpsnav_golden.json"
    _golden_test(pytester)
    pytester.runpytest_subprocess(UPDATE).assert_outcomes(passed=1)
    entries = json.loads(golden.read_text())
    entries["fig20"]["content_hash"] = "0" * 64
    numpy = entries["fig20"]["versions"]["numpy"]
    entries["fig20"]["versions"]["numpy"] = "1.0.0"
    golden.write_text(json.dumps(entries))
    result = pytester.runpytest_subprocess()
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines([
        "*first divergence: none among run.mcap's messages*",
        f"*versions differ from the golden file's: numpy 1.0.0 -> {numpy} (the hash change "
        f"may be the environment's, not the code's)",
    ])


def test_the_ini_option_moves_the_golden_file(pytester):
    pytester.makeini("[pytest]\ncpsnav_golden_file = pinned/golden.json\n")
    _golden_test(pytester)
    pytester.runpytest_subprocess(UPDATE).assert_outcomes(passed=1)
    assert "fig20" in json.loads((pytester.path / "pinned" / "golden.json").read_text())
    assert not (pytester.path / "cpsnav_golden.json").exists()
