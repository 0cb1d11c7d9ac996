"""summary.json's `monitor`: the loss holds' verdicts, the theorems, the normal gaps apart.

Inputs: the monitor's LossHold records and MonitorSamples (cpsnav.nodes.monitor), as
dataclasses or as the mappings run.mcap holds. Output (README, "The monitor"):
- loss_hold_count; per check (paper, reaching, signed): `failed` (loss holds with a failing
  step), `shortest_first_fail_s` (the smallest dt of a first failure: the empirical
  tolerable burst), `worst_margin` (the smallest margin over every loss hold);
- loss_holds: one record per loss hold, in order of start;
- theorems: the fraction of plant steps with min eig Q > 0 (Theorem 1, pointwise) and with
  Theorem 2's assumption, z1 at the last step;
- diagnostics: the steps of normal gaps (holds no longer than loss_hold_factor command
  periods), judged the same way and kept out of the headline.
Values that do not apply (no failure, no loss hold) are null.
"""

import math
from collections.abc import Iterable, Mapping
from dataclasses import is_dataclass
from typing import Any

from cpsnav.config import MonitorConfig
from cpsnav.loss_holds import CHECKS

_HOLD_FIELDS = ("t_cmd_s", "start_s", "length_s", "v_held", "w_held")
_TAIL_FIELDS = ("peak_abs_s1", "peak_abs_s2", "z1_start", "z1_end", "recovery_s")
_FAIL_KEYS = tuple(f"fail_{c}" for c in CHECKS)  # a sample's fields per check
_MARGIN_KEYS = tuple(f"margin_{c}" for c in CHECKS)


def _fields(obj: Any) -> Mapping[str, Any]:
    return vars(obj) if is_dataclass(obj) else obj  # flat messages: their fields


def _value(x: Any) -> Any:
    """nan (or null from run.mcap) -> None."""
    return None if x is None or (isinstance(x, float) and math.isnan(x)) else x


def hold_record(hold: Any) -> dict[str, Any]:
    """One LossHold as summary.json keeps it: per check a mapping, ranges as [min, max]."""
    h = _fields(hold)
    out = {k: _value(h[k]) for k in _HOLD_FIELDS}
    out |= {
        "v_applied": [_value(h["v_min"]), _value(h["v_max"])],
        "w_applied": [_value(h["w_min"]), _value(h["w_max"])],
        "watchdog_fired": bool(h["watchdog_fired"]),
        "watchdog_s": _value(h["watchdog_s"]),
        "samples": h["samples"],
        "void_samples": h["void_samples"],
        "checks": {c: {k: _value(h[f"{c}_{k}"])
                       for k in ("first_fail_s", "min_margin", "min_margin_at_s")}
                   for c in CHECKS},
    }
    return out | {k: _value(h[k]) for k in _TAIL_FIELDS}


def _smallest(values: Iterable[Any]) -> float | None:
    present = [v for v in values if v is not None]
    return min(present) if present else None


def _fraction(flags: list[bool]) -> float | None:
    return sum(flags) / len(flags) if flags else None


def monitor_summary(config: MonitorConfig, holds: Iterable[Any],
                    samples: Iterable[Any]) -> dict[str, Any]:
    """summary.json's `monitor` from the LossHolds and the MonitorSamples of a run."""
    records = sorted((hold_record(h) for h in holds), key=lambda r: r["start_s"])
    rows = sorted((_fields(s) for s in samples), key=lambda s: s["t"])
    normal = [s for s in rows if s["judged"] and not s["loss"] and not s["void"]]
    q = [_value(s["min_eig_q"]) for s in rows]
    return {
        "loss_hold_factor": config.loss_hold_factor,
        "loss_hold_count": len(records),
        "failed": {c: sum(r["checks"][c]["first_fail_s"] is not None for r in records)
                   for c in CHECKS},
        "shortest_first_fail_s": {c: _smallest(r["checks"][c]["first_fail_s"] for r in records)
                                  for c in CHECKS},
        "worst_margin": {c: _smallest(r["checks"][c]["min_margin"] for r in records)
                         for c in CHECKS},
        "loss_holds": records,
        "theorems": {
            "samples": len(rows),
            "q_positive_fraction": _fraction([v is not None and v > 0 for v in q]),
            "theorem2_fraction": _fraction([bool(s["theorem2"]) for s in rows]),
            "z1_end": _value(rows[-1]["z1"]) if rows else None,
        },
        "diagnostics": {
            "normal_gap_samples": len(normal),
            "failed_samples": {c: sum(bool(s[k]) for s in normal)
                               for c, k in zip(CHECKS, _FAIL_KEYS, strict=True)},
            "worst_margin": {c: _smallest(_value(s[k]) for s in normal)
                             for c, k in zip(CHECKS, _MARGIN_KEYS, strict=True)},
        },
    }
