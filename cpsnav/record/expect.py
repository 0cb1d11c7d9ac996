"""Expectations on a run's summary: `PATH OP VALUE`, optionally joined by `and`.

    collided == false
    min_clearance_m > 0.1 and monitor.failed.signed == 0
    links[controller.cmd->plant.cmd].max_burst >= 20

PATH is a summary path (cpsnav.record.summary_paths; a link by its edge name in brackets),
OP one of == != < <= > >=, VALUE a YAML scalar (a number, true/false, null, a string).
Parsed with a regular grammar, never evaluated as code. `check` refuses, before a run
starts, a path no summary of the scenario has and an order on a flag. An ordering fails
when the actual value is not a number (null: nothing to compare).
"""

import math
import operator
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import yaml

from cpsnav.config import ScenarioConfig
from cpsnav.configbase import read_yaml
from cpsnav.errors import ConfigError
from cpsnav.record.summary_paths import check_path, template, value_at

_OPS = {"==": operator.eq, "!=": operator.ne, "<=": operator.le, ">=": operator.ge,
        "<": operator.lt, ">": operator.gt}
_ORDERS = {"<", "<=", ">", ">="}
_PATH = r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*|\[[^\[\]]+\])*"
_COMPARISON = re.compile(rf"\s*(?P<path>{_PATH})\s*(?P<op>==|!=|<=|>=|<|>)\s*"
                         r"(?P<value>'[^']*'|\"[^\"]*\"|[^\s'\"]+)\s*")
_AND = re.compile(r"and\b")


@dataclass(frozen=True)
class Expectation:
    path: str
    op: str
    value: Any

    @property
    def text(self) -> str:
        return f"{self.path} {self.op} {show(self.value)}"


@dataclass(frozen=True)
class Outcome:
    expectation: Expectation
    actual: Any
    ok: bool


def show(value: Any) -> str:
    """A value as an expectation writes it: true, false, null, 0.1, text."""
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    return str(value)


def _scalar(text: str, expression: str) -> Any:
    value = yaml.safe_load(text)
    if isinstance(value, list | dict):
        raise ConfigError(f"--expect {expression!r}: {text!r} is not a number, flag, null or "
                          f"string")
    return value


def parse(expression: str) -> list[Expectation]:
    """The comparisons of one expression; ConfigError saying where it stops making sense."""
    out, at = [], 0
    while True:
        m = _COMPARISON.match(expression, at)
        if m is None:
            raise ConfigError(f"--expect {expression!r}: expected PATH OP VALUE at "
                              f"{expression[at:]!r} (OP: {' '.join(_OPS)})")
        out.append(Expectation(m["path"], m["op"], _scalar(m["value"], expression)))
        at = m.end()
        if at == len(expression):
            return out
        joined = _AND.match(expression, at)
        if joined is None:
            raise ConfigError(f"--expect {expression!r}: expected `and` or the end at "
                              f"{expression[at:]!r}")
        at = joined.end()


def parse_all(expressions: Iterable[str]) -> list[Expectation]:
    return [e for text in expressions for e in parse(text)]


def read_file(path: str) -> list[str]:
    """An --expect-file: a YAML list of expressions."""
    data = read_yaml(path)
    if not (isinstance(data, list) and all(isinstance(x, str) for x in data)):
        raise ConfigError(f"{path}: expected a YAML list of expressions such as "
                          f"'collided == false' (value: {data!r})")
    return data


def check(expectations: list[Expectation], config: ScenarioConfig) -> None:
    """ConfigError for a path the scenario's summaries do not have, or an order on a flag."""
    shape = template(config)
    for e in expectations:
        value = check_path(e.path, shape)
        if e.op in _ORDERS and isinstance(value, bool):
            raise ConfigError(f"--expect {e.text!r}: {e.path} is true or false; use == or !=")
        if e.op in _ORDERS and not _is_number(e.value):
            raise ConfigError(f"--expect {e.text!r}: {e.op} needs a number, got {e.value!r}")


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and not math.isnan(x)


def evaluate(expectations: list[Expectation], summary: dict[str, Any]) -> list[Outcome]:
    """Each expectation against `summary` (a path it lacks fails, its actual value None)."""
    out = []
    for e in expectations:
        try:
            actual = value_at(summary, e.path)
        except KeyError:
            out.append(Outcome(e, None, False))
            continue
        if e.op in _ORDERS:
            ok = _is_number(actual) and _OPS[e.op](actual, e.value)
        else:
            ok = _OPS[e.op](actual, e.value)
        out.append(Outcome(e, actual, ok))
    return out


def table(outcomes: list[Outcome]) -> str:
    """One line per expectation: PASS/FAIL, the expectation, the actual value."""
    width = max((len(o.expectation.text) for o in outcomes), default=0)
    return "\n".join(f"{'PASS' if o.ok else 'FAIL'}  {o.expectation.text:<{width}}  actual "
                     f"{show(o.actual)}" for o in outcomes)
