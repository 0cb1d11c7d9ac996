"""Config building blocks shared by cpsnav and channel: the strict base model and loaders."""

import os
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError

from cpsnav.errors import ConfigError


class Strict(BaseModel):
    """Base for every config model: unknown fields are errors; values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _is_tag(node: Any, item: Any) -> bool:
    """`item` is the `kind` tag pydantic puts in the location of a discriminated union member."""
    return isinstance(node, dict) and isinstance(item, str) and item not in node and (
        node.get("kind") == item
    )


def _child(node: Any, item: Any) -> Any:
    if isinstance(node, dict):
        return node.get(item)
    if isinstance(node, list | tuple) and isinstance(item, int) and 0 <= item < len(node):
        return node[item]
    return None


def _field_path(loc: tuple[Any, ...], data: Any = None) -> str:
    parts = []
    for item in loc:
        if _is_tag(data, item):
            continue
        data = _child(data, item)
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "<root>"


def format_validation_error(source: str, err: ValidationError, data: Any = None) -> str:
    """One line per problem: `file: field.path: message (value: ...)`.

    Given the validated `data`, union tags are left out of the path (`loss[0].p`, not
    `loss[0].bernoulli.p`), so the path is the one to edit or to `--set`.
    """
    lines = []
    for e in err.errors():
        where = _field_path(e["loc"], data)
        lines.append(f"{source}: {where}: {e['msg']} (value: {e.get('input')!r})")
    return "\n".join(lines)


def parse_yaml(text: str, source: str) -> Any:
    """The YAML (or JSON, a subset of YAML) in `text`; ConfigError naming `source` if bad."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {e}") from e


def read_text(path: str | os.PathLike) -> str:
    """A config file's text; ConfigError naming the file if it cannot be read."""
    try:
        return Path(path).read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from e


def read_yaml(path: str | os.PathLike) -> Any:
    """The YAML (or JSON) content of a file; ConfigError naming the file if bad."""
    return parse_yaml(read_text(path), str(path))


def read_mapping(path: str | os.PathLike) -> dict[str, Any]:
    """Read a YAML (or JSON) file holding a mapping."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: <root>: expected a mapping (value: {data!r})")
    return data


def validate(schema: type[BaseModel] | TypeAdapter, source: str, data: Any) -> Any:
    """`data` validated by a model class or a TypeAdapter; ConfigError naming `source`, the
    field path (union tags left out) and the value. Every config is validated here."""
    try:
        if isinstance(schema, TypeAdapter):
            return schema.validate_python(data)
        return schema.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_validation_error(source, e, data)) from e
