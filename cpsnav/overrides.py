"""Command-line overrides of a scenario: `--set dotted.key=value` applied before validation.

A key is a dotted path with list items by index or by label, e.g. `run.seed`,
`graph.edges[4].channel.loss` or `graph.edges[controller.cmd->plant.cmd].channel.loss` (an
edge's label is its `name`, or "<from>-><to>"); a value is parsed as YAML (`3`, `0.1`,
`null`, `[{kind: bernoulli, p: 0.1}]`, `{x: 1}`).

`load_config` applies the overrides to the file's mapping with every default filled in (the
validated config dumped by alias), so any field can be set even when the file omits it, and a
key that names no field is an error naming that key. When the file itself does not validate,
the overrides go onto the file's raw mapping instead (missing mapping levels are created) and
validation reports what is still wrong.
"""

import copy
import os
import re
from collections.abc import Collection, Iterable, Mapping
from typing import Any

from pydantic import ValidationError

from cpsnav.config import ScenarioConfig, validate_scenario
from cpsnav.configbase import parse_yaml, read_mapping
from cpsnav.errors import ConfigError


class Label(str):
    """A list item addressed by its label (`[a.b->c.d]`), not by its index."""


KeyPath = list[str | int | Label]
_TOKEN = re.compile(r"(?P<dot>^|\.)(?P<name>[A-Za-z_][A-Za-z0-9_]*)|\[(?P<item>[^\[\]]+)\]")


def parse_key(key: str) -> KeyPath:
    """`graph.edges[4].channel` -> ["graph", "edges", 4, "channel"], `[a.b->c.d]` a Label;
    ConfigError if malformed."""
    path: KeyPath = []
    at = 0
    while at < len(key):
        m = _TOKEN.match(key, at)
        if m is None or (m.group("name") and (m.group("dot") == "") != (at == 0)) or (
                m.group("item") is not None and not path):
            raise ConfigError(f"--set {key}: malformed key at {key[at:]!r} (expected "
                              f"name.name, name[index] or name[label])")
        item = m.group("item")
        if item is None:
            path.append(m.group("name"))
        else:
            path.append(int(item) if item.isascii() and item.isdigit() else Label(item.strip()))
        at = m.end()
    if not path:
        raise ConfigError(f"--set {key!r}: empty key")
    return path


def parse_assignment(text: str) -> tuple[str, Any]:
    """`key=value` -> (key, value parsed as YAML); ConfigError if there is no `=` or bad YAML."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {text!r}: expected dotted.key=value")
    value = parse_yaml(raw, f"--set {key}: value {raw!r}") if raw.strip() else None
    parse_key(key)
    return key, value


def item_labels(item: Any) -> list[str]:
    """The labels a list item answers to: an edge's `name` and "<from>-><to>"."""
    if not isinstance(item, dict):
        return []
    src, dst = item.get("from", item.get("source")), item.get("to", item.get("target"))
    return [x for x in (item.get("name"), f"{src}->{dst}" if src and dst else None) if x]


def _find_label(items: list, label: str, key: str, here: str) -> int:
    for i, item in enumerate(items):
        if label in item_labels(item):
            return i
    known = [(item_labels(x) or [f"[{i}]"])[-1] for i, x in enumerate(items)]
    raise ConfigError(f"--set {key}: no item [{label}] in {here}; its items: "
                      f"{', '.join(known)}")


def _where(path: KeyPath) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int | Label) else ("." if out else "") + p
    return out or "<root>"


def _plain(node: Any) -> Any:
    """Tuples as lists (so `center[0]` can be set), recursively."""
    if isinstance(node, dict):
        return {k: _plain(v) for k, v in node.items()}
    if isinstance(node, list | tuple):
        return [_plain(v) for v in node]
    return node


def _mappings(node: Any) -> dict[int, dict]:
    """Every mapping in `node` by id() (the values keep them alive, so ids stay unique)."""
    if isinstance(node, dict):
        found = {id(node): node}
        for v in node.values():
            found.update(_mappings(v))
        return found
    if isinstance(node, list):
        return {k: m for v in node for k, m in _mappings(v).items()}
    return {}


def set_value(data: dict, key: str, value: Any, closed: Collection[int] = ()) -> None:
    """Set `key` in the nested mapping `data` in place.

    A missing key is created, except in a mapping whose id() is in `closed` (one that lists
    every field of its model): there it is an error naming the key. A missing or null level
    on the way becomes a new mapping (e.g. `channel: null`). An index may equal the list's
    length at the end of the key (append).
    """
    path = parse_key(key)
    node: Any = data
    for depth, part in enumerate(path):
        last = depth == len(path) - 1
        here = _where(path[:depth])
        if isinstance(part, Label):
            if not isinstance(node, list):
                raise ConfigError(f"--set {key}: {here} is not a list (value: {node!r})")
            part = _find_label(node, part, key, here)
        elif isinstance(part, int):
            if not isinstance(node, list):
                raise ConfigError(f"--set {key}: {here} is not a list (value: {node!r})")
            if part > len(node) or (part == len(node) and not last):
                raise ConfigError(
                    f"--set {key}: index {part} out of range, {here} has {len(node)} items"
                )
            if part == len(node):
                node.append(value)
                return
        else:
            if not isinstance(node, dict):
                raise ConfigError(f"--set {key}: {here} is not a mapping (value: {node!r})")
            if part not in node and id(node) in closed:
                hint = "; to change its kind, set the whole mapping" if "kind" in node else ""
                raise ConfigError(
                    f"--set {key}: no field {part!r} in {here} (fields: {', '.join(node)}){hint}"
                )
        if last:
            node[part] = value
            return
        child = node[part] if isinstance(part, int) else node.get(part)
        if child is None and not isinstance(path[depth + 1], int | Label):
            child = node[part] = {}
        node = child


def apply_overrides(
    data: Mapping[str, Any], assignments: Iterable[tuple[str, Any]], complete: bool = False
) -> dict[str, Any]:
    """A deep copy of `data` with each (key, value) set in order (see `set_value`).

    `complete`: `data` lists every field (a validated config's dump), so a key that is not in
    one of its mappings names no field and is an error; mappings given as values stay open.
    """
    out = copy.deepcopy(dict(data))
    closed = _mappings(out) if complete else {}
    for key, value in assignments:
        set_value(out, key, copy.deepcopy(value), closed)  # later keys may edit inside it
    return out


def load_config(
    path: str | os.PathLike, assignments: Iterable[tuple[str, Any]] = ()
) -> ScenarioConfig:
    """Read a scenario file, apply (key, value) overrides in order, validate.

    ConfigError names the file, the field path and the value (or the bad override key).
    """
    assignments = list(assignments)
    source = str(path)
    raw = read_mapping(path)
    if not assignments:
        return validate_scenario(source, raw)
    try:
        data = _plain(ScenarioConfig.model_validate(raw).model_dump(by_alias=True))
        complete = True
    except ValidationError:
        data, complete = raw, False
    try:
        data = apply_overrides(data, assignments, complete=complete)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from e
    return validate_scenario(source, data)
