"""Config building blocks shared by cpsnav and channel: the strict base model and loaders."""

import os
import reprlib
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, TypeAdapter, ValidationError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from cpsnav.errors import ConfigError


class Strict(BaseModel):
    """Base for every config model: unknown fields are errors; values are immutable; numbers
    are finite (a field where infinity means something says so with `allow_inf_nan=True`)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


MAX_YAML_CHARS = 1_000_000  # a config is a few kB; a long loss trace goes in a 0/1 text file
MAX_ALIAS_NODES = 100_000  # nodes that aliases may add to a document (a "billion laughs" adds 1e9)
VALUE_CHARS = 200  # an error message shows this much of a value
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother = 4, VALUE_CHARS + 1, VALUE_CHARS + 1
_REPR.maxdict = _REPR.maxlist = _REPR.maxtuple = _REPR.maxset = 20
_MERGE = "tag:yaml.org,2002:merge"


def short_repr(value: Any) -> str:
    """`repr(value)`, cut to VALUE_CHARS with its length; bounded work for any value."""
    text = repr(value) if isinstance(value, str) else _REPR.repr(value)
    if len(text) <= VALUE_CHARS:
        return text
    return f"{text[:VALUE_CHARS]}… ({len(value) if isinstance(value, str) else len(text)} chars)"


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
        lines.append(f"{source}: {where}: {e['msg']} (value: {short_repr(e.get('input'))})")
    return "\n".join(lines)


def _expanded_size(node: Node, sizes: dict[int, int]) -> int:
    """How many nodes `node` stands for with every alias written out (memoised by id)."""
    if id(node) not in sizes:
        sizes[id(node)] = 1  # a recursive alias counts once
        if isinstance(node, SequenceNode):
            children = node.value
        elif isinstance(node, MappingNode):
            children = [n for pair in node.value for n in pair]
        else:
            children = []
        sizes[id(node)] = 1 + sum(_expanded_size(c, sizes) for c in children)
    return sizes[id(node)]


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe loader (libyaml's when present) refusing repeated keys and alias bombs."""

    def construct_document(self, node: Node) -> Any:
        sizes: dict[int, int] = {}
        added = _expanded_size(node, sizes) - len(sizes)
        if added > MAX_ALIAS_NODES:
            raise ConstructorError(None, None, f"aliases expand the document by {added} nodes "
                                   f"(at most {MAX_ALIAS_NODES})", node.start_mark)
        return super().construct_document(node)

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if not isinstance(key_node, ScalarNode) or key_node.tag == _MERGE:
                continue
            key = self.construct_object(key_node)
            if key in seen:
                raise ConstructorError(None, None, f"key {key!r} repeated (line "
                                       f"{key_node.start_mark.line + 1})", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, source: str) -> Any:
    """The YAML (or JSON, a subset of YAML) in `text`; ConfigError naming `source` if bad, too
    large, with a repeated key or with aliases that expand too far."""
    if len(text) > MAX_YAML_CHARS:
        raise ConfigError(f"{source}: {len(text)} characters, more than a config may hold "
                          f"({MAX_YAML_CHARS})")
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {_one_line(e)}") from e
    except RecursionError as e:
        raise ConfigError(f"{source}: not valid YAML: nested too deeply") from e


def _one_line(err: yaml.YAMLError) -> str:
    return " ".join(str(err).split())


def read_text(path: str | os.PathLike) -> str:
    """A config file's UTF-8 text; ConfigError naming the file if it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from e
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start}: {e.object[e.start]:#04x})") \
            from e


def read_yaml(path: str | os.PathLike) -> Any:
    """The YAML (or JSON) content of a file; ConfigError naming the file if bad."""
    return parse_yaml(read_text(path), str(path))


def read_mapping(path: str | os.PathLike) -> dict[str, Any]:
    """Read a YAML (or JSON) file holding a mapping."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: <root>: expected a mapping (value: {short_repr(data)})")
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
