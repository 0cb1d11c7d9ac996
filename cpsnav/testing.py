"""A pytest plugin: run scenarios in tests, assert on their summaries, pin their content hashes.

Installed with cpsnav (entry point `pytest11`), so pytest loads it in any project:

    from cpsnav.testing import expect

    def test_burst_loss(cpsnav_run, cpsnav_golden):
        summary = cpsnav_run("configs/paper/fig20_burst_loss.yaml", "run.duration_s=10",
                             seed=1)  # in-process, into a fresh folder under tmp_path
        expect(summary, "collided == false", "min_clearance_m > 0.1",
               "links[controller.cmd->plant.cmd].max_burst >= 20")
        cpsnav_golden.check("fig20_10s", summary)  # the content hash of the golden file

`pytest --cpsnav-update-golden` writes (or refreshes) the golden entries and passes. The
golden file: `cpsnav_golden.json` in the rootdir, or the ini option `cpsnav_golden_file`
(relative to the rootdir), or whatever a conftest's `cpsnav_golden_file` fixture returns.
cpsnav's runtime is imported when a fixture first runs, so loading the plugin costs nothing.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from cpsnav.config import ScenarioConfig
    from cpsnav.record.expect import Expectation, Outcome
    from cpsnav.record.run_summary import Summary

UPDATE_OPTION = "--cpsnav-update-golden"
GOLDEN_INI = "cpsnav_golden_file"
GOLDEN_DEFAULT = "cpsnav_golden.json"


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("cpsnav")
    group.addoption(UPDATE_OPTION, action="store_true",
                    help="write or refresh the entries cpsnav_golden.check compares with "
                         "(those checks then pass)")
    parser.addini(GOLDEN_INI, f"the golden file of cpsnav_golden, relative to the rootdir "
                              f"(default {GOLDEN_DEFAULT})", default=GOLDEN_DEFAULT)


# --- running ----------------------------------------------------------------------------------


class Runner:
    """`cpsnav_run`: runs scenarios, each into a fresh folder under one folder."""

    def __init__(self, root: Path) -> None:
        self._root = root
        self._count = itertools.count(1)

    def __call__(self, scenario_path: str | Path, *sets: str, transport: str = "inproc",
                 seed: int | None = None, duration: float | None = None) -> Summary:
        """Run the scenario with the `--set` assignments `sets` and the run fields given;
        its Summary (`out_dir`: the run's folder)."""
        from cpsnav import api

        fields = {"transport": transport, "seed": seed, "duration_s": duration}
        config = api.load_scenario(scenario_path, list(sets), run=fields)
        out = self._root / f"{next(self._count)}-{config.name}-seed{config.run.seed}"
        return api.run(config, out)


@pytest.fixture
def cpsnav_run(tmp_path: Path) -> Runner:
    """`cpsnav_run(scenario_path, *sets, transport="inproc", seed=None, duration=None)`: run
    a scenario into a fresh folder under tmp_path; its Summary."""
    return Runner(tmp_path)


# --- expectations -----------------------------------------------------------------------------


def _where(summary: Summary) -> str:
    return str(summary.out_dir) if summary.out_dir is not None else "(folder unknown)"


def _config_of(summary: Summary) -> ScenarioConfig | None:
    """The run's ScenarioConfig from its config.json, or None when there is none."""
    from cpsnav.config import validate_scenario
    from cpsnav.configbase import read_mapping
    from cpsnav.rundir import CONFIG_NAME

    path = summary.out_dir / CONFIG_NAME if summary.out_dir is not None else None
    if path is None or not path.is_file():
        return None
    return validate_scenario(str(path), read_mapping(path))


def _refusal(expectations: list[Expectation], summary: Summary) -> str | None:
    """Why `expectations` cannot be judged on `summary` (a path it has not, an order on a
    flag), or None. Checked against the run's config when its config.json is there."""
    from cpsnav.errors import ConfigError
    from cpsnav.record import expect as grammar
    from cpsnav.record.summary_paths import value_at

    config = _config_of(summary)
    try:
        if config is not None:
            grammar.check(expectations, config)
        for e in expectations:  # the run's own summary too (a run without config.json)
            value_at(summary.data, e.path)
    except ConfigError as e:
        return str(e)
    except KeyError as e:
        return f"summary path {e.args[0]}"
    return None


def _failure(outcomes: list[Outcome], summary: Summary) -> str:
    from cpsnav.record import expect as grammar

    failed = [o for o in outcomes if not o.ok]
    lines = [f"{len(failed)} of {len(outcomes)} cpsnav expectations failed "
             f"(run {_where(summary)}):"]
    lines += [f"  {o.expectation.path}: expected {o.expectation.op} "
              f"{grammar.show(o.expectation.value)}, actual {grammar.show(o.actual)}"
              for o in failed]
    return "\n".join([*lines, grammar.table(outcomes)])


def expect(summary: Summary, *expressions: str) -> None:
    """Assert every expression (`PATH OP VALUE [and ...]`, cpsnav.record.expect) on the run's
    summary. AssertionError naming each failing path, the expected comparison, the actual
    value and the run's folder, with the table of all; an unknown path fails saying so."""
    __tracebackhide__ = True
    from cpsnav.record import expect as grammar

    expectations = grammar.parse_all(expressions)
    refusal = _refusal(expectations, summary)
    if refusal is not None:
        raise AssertionError(f"cpsnav expectation refused (run {_where(summary)}): {refusal}")
    outcomes = grammar.evaluate(expectations, summary.data)
    if not all(o.ok for o in outcomes):
        raise AssertionError(_failure(outcomes, summary))


# --- golden hashes ----------------------------------------------------------------------------


def _sorted(obj: Any) -> Any:
    """`obj` with the keys of every mapping in sorted order (lists keep theirs)."""
    if isinstance(obj, dict):
        return {k: _sorted(obj[k]) for k in sorted(obj)}
    return obj


def _entry(summary: Summary) -> dict[str, Any]:
    """The golden entry of a run: its content hash, stream digests and versions."""
    from cpsnav.record.divergence import stream_digests

    entry = {"content_hash": summary.content_hash, "digests": stream_digests(summary.out_dir)}
    if "versions" in summary.data:
        entry["versions"] = summary["versions"]
    return entry


def _divergence_line(golden: dict[str, Any], summary: Summary) -> str:
    """Where the run first leaves the golden entry's stream digests."""
    from cpsnav.record.divergence import first_digest_divergence

    d = first_digest_divergence(golden.get("digests", {}), summary.out_dir)
    if d is None:
        return ("first divergence: none among run.mcap's messages (the hash also covers the "
                "fates of ideal edges, which run.mcap leaves out)")
    return (f"first divergence: {d.topic} at t={d.t_s:.3f} s, seq {d.seq} "
            f"({d.field}: golden {d.a}, now {d.b})")


def _versions_line(golden: dict[str, Any], summary: Summary) -> str | None:
    """Which versions differ between the golden entry and the run, or None."""
    old, new = golden.get("versions", {}), summary.data.get("versions", {})
    changed = [f"{name} {old.get(name, 'unknown')} -> {new.get(name, 'unknown')}"
               for name in sorted(old.keys() | new.keys()) if old.get(name) != new.get(name)]
    if not changed:
        return None
    return (f"versions differ from the golden file's: {', '.join(changed)} (the hash change "
            f"may be the environment's, not the code's)")


class Golden:
    """`cpsnav_golden`: compares runs' content hashes with a golden file, or (updating)
    writes them into it."""

    def __init__(self, path: Path, update: bool) -> None:
        self.path = path
        self.update = update

    def _read(self) -> dict[str, Any]:
        if not self.path.is_file():
            return {}
        try:
            return json.loads(self.path.read_text())
        except json.JSONDecodeError as e:
            raise AssertionError(f"golden file {self.path}: not valid JSON: {e}") from e

    def _write(self, name: str, summary: Summary) -> None:
        from cpsnav.atomic import write_json_atomic

        entries = self._read()
        entries[name] = _entry(summary)
        write_json_atomic(self.path, _sorted(entries))

    def check(self, name: str, summary: Summary) -> None:
        """Assert the run's content hash is the golden entry `name`'s (updating: write it).
        A drift names both hashes, the first diverging message and any version change."""
        __tracebackhide__ = True
        if self.update:
            self._write(name, summary)
            return
        golden = self._read().get(name)
        if golden is None:
            raise AssertionError(f"cpsnav golden {name!r}: no entry in {self.path}; run "
                                 f"`pytest {UPDATE_OPTION}` to write it (then commit the file)")
        if golden["content_hash"] == summary.content_hash:
            return
        lines = [f"cpsnav golden {name!r}: the content hash changed (run {_where(summary)})",
                 f"  golden {golden['content_hash']}", f"  now    {summary.content_hash}",
                 f"  {_divergence_line(golden, summary)}"]
        if (versions := _versions_line(golden, summary)) is not None:
            lines.append(f"  {versions}")
        lines.append(f"  if the change is intended, `pytest {UPDATE_OPTION}` refreshes "
                     f"{self.path}")
        raise AssertionError("\n".join(lines))


@pytest.fixture
def cpsnav_golden_file(request: pytest.FixtureRequest) -> Path:
    """The golden file: the ini option cpsnav_golden_file, relative to the rootdir. Override
    this fixture (in a conftest.py) to keep one beside the tests."""
    return request.config.rootpath / request.config.getini(GOLDEN_INI)


@pytest.fixture
def cpsnav_golden(request: pytest.FixtureRequest, cpsnav_golden_file: Path) -> Golden:
    """`cpsnav_golden.check(name, summary)`: the run's content hash must be the golden
    file's entry `name`; with --cpsnav-update-golden the entry is written instead."""
    return Golden(Path(cpsnav_golden_file), request.config.getoption(UPDATE_OPTION))
