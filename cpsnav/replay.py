"""Replay a recorded run and check it is reproduced: `verify(run_dir)`.

The run's folder holds config.json (the resolved scenario) and summary.json (its content
hash and, when recorded, the versions it ran with). `verify` warns about every version that
differs from the current environment, reruns the scenario (the stored run's mode and
transport unless given) into `out` (default DIR/verify, replaced), and compares the content
hashes; when they differ, it compares the two run.mcap files (cpsnav.record.divergence). A
run that was split over several hosts (its scenario's deployment) is rerun whole on this
host: the content is the same wherever its nodes ran.
"""

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from cpsnav import api
from cpsnav.config import ScenarioConfig, validate_scenario
from cpsnav.errors import ConfigError
from cpsnav.record.divergence import RunDiff, compare_runs
from cpsnav.record.read import read_run
from cpsnav.record.recorder import RUN_METADATA
from cpsnav.record.run_summary import Summary
from cpsnav.rundir import CONFIG_NAME, MCAP_NAME, SUMMARY_NAME
from cpsnav.versions import PLATFORM, versions

VERIFY_DIR = "verify"
_NOT_VERSIONS = ("config", "seed")  # the other keys of the run metadata record
NO_VERSIONS = "no versions recorded: cannot tell whether this environment differs"


@dataclass(frozen=True)
class Verification:
    """The outcome of `verify`: equal content hashes, both hashes, the recordings' diff (when
    the hashes differ and the run kept its run.mcap), the version warnings, the rerun's folder
    and summary."""

    equal: bool
    hash_stored: str
    hash_rerun: str
    diff: RunDiff | None
    version_warnings: list[str]
    out: Path
    rerun: Summary


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: missing (the folder of a recorded run has one)") from e
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: not readable JSON: {e}") from e


def stored_config(run_dir: Path) -> ScenarioConfig:
    """DIR/config.json, validated (ConfigError naming the file)."""
    path = run_dir / CONFIG_NAME
    return validate_scenario(str(path), _read_json(path))


def stored_summary(run_dir: Path) -> dict[str, Any]:
    """DIR/summary.json; ConfigError naming the file if it is missing, not JSON or has no
    content hash."""
    path = run_dir / SUMMARY_NAME
    summary = _read_json(path)
    if not isinstance(summary, dict) or not isinstance(summary.get("content_hash"), str):
        raise ConfigError(f"{path}: no content_hash (not the summary of a finished run)")
    return summary


def stored_versions(run_dir: Path, summary: dict[str, Any]) -> dict[str, str]:
    """The versions the run was recorded with: summary.json's, else run.mcap's metadata
    (none if the folder kept no run.mcap)."""
    if summary.get("versions"):
        return dict(summary["versions"])
    if not (run_dir / MCAP_NAME).exists():
        return {}
    meta = read_run(run_dir / MCAP_NAME).metadata.get(RUN_METADATA, {})
    return {k: v for k, v in meta.items() if k not in _NOT_VERSIONS}


def version_warnings(recorded: dict[str, str]) -> list[str]:
    """One line per recorded version the current environment does not have (one line if
    none was recorded)."""
    if not recorded:
        return [NO_VERSIONS]
    now = versions(tuple(name for name in recorded if name not in PLATFORM))
    return [f"{name} {recorded[name]} recorded, {now[name]} now: the rerun may differ"
            for name in sorted(recorded) if recorded[name] != now[name]]


def _rerun_out(run_dir: Path, out: Path) -> Path:
    """`out`; ConfigError if it is the run's own folder or holds it (a run's folder there is
    replaced once the rerun is written, anything else refused: cpsnav.rundir)."""
    if out.resolve() in (run_dir.resolve(), *run_dir.resolve().parents):
        raise ConfigError(f"{out}: the rerun would replace the run it verifies ({run_dir})")
    return out


def verify(run_dir: str | Path, *, transport: Literal["inproc", "zenoh"] | None = None,
           mode: Literal["lockstep", "realtime"] | None = None, out: str | Path | None = None,
           warn: Callable[[str], None] | None = None, status: bool = False) -> Verification:
    """Rerun the run recorded in `run_dir` and compare it with the recording. `warn` is
    called with each version warning before the rerun starts; `status`: draw the rerun's
    live status line on stderr."""
    run_dir = Path(run_dir)
    config, summary = stored_config(run_dir), stored_summary(run_dir)
    config = config.model_copy(update={"deployment": None})  # every node here
    warnings = version_warnings(stored_versions(run_dir, summary))
    if warn is not None:
        for line in warnings:
            warn(line)
    out_dir = _rerun_out(run_dir, Path(out) if out is not None else run_dir / VERIFY_DIR)
    rerun = api.run(config, out_dir, transport=transport or summary.get("transport"),
                    mode=mode or summary.get("mode"), status=status, overwrite=True)
    stored = summary["content_hash"]
    equal = rerun.content_hash == stored
    recorded = (run_dir / MCAP_NAME).exists()
    diff = compare_runs(run_dir, out_dir) if not equal and recorded else None
    return Verification(equal, stored, rerun.content_hash, diff, warnings, out_dir, rerun)
