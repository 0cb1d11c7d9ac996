"""Node kinds: the built-in ones by name, user ones by import path, and the graph of a
scenario resolved against them.

A kind is a built-in name (BUILTIN_KINDS: one line each, the module is imported only when a
graph uses it) or `package.module:Class`, a user class implementing cpsnav.node.Node (most
simply a PureNode subclass). `resolve_graph(config)` checks every node and edge before
anything starts; `node_factory(config)` gives it with a factory of the nodes a bus asks for.
"""

from collections.abc import Callable

from cpsnav.config import ScenarioConfig
from cpsnav.configbase import validate
from cpsnav.errors import ConfigError
from cpsnav.faults import with_node_faults
from cpsnav.graph import Graph
from cpsnav.loader import is_import_path, load_object
from cpsnav.node import Node, NodeSpec, declared_rate_hz, spec_of
from cpsnav.nodes.base import NodeContext, PureNode

BUILTIN_KINDS = {
    "sensor": "cpsnav.nodes.sensor:SensorNode",
    "guidance": "cpsnav.nodes.guidance:GuidanceNode",
    "controller": "cpsnav.nodes.controller:ControllerNode",
    "plant": "cpsnav.nodes.plant:PlantNode",
    "monitor": "cpsnav.nodes.monitor:MonitorNode",
}

__all__ = ["BUILTIN_KINDS", "NodeContext", "PureNode", "make_node", "node_class",
           "node_factory", "resolve_graph"]


def node_class(kind: str) -> type[Node]:
    """The class of a built-in kind or of `package.module:Class` (its declarations are checked
    by cpsnav.node.spec_of); ConfigError if there is none."""
    if kind in BUILTIN_KINDS:
        return load_object(BUILTIN_KINDS[kind], "node kind")
    if not is_import_path(kind):
        raise ConfigError(f"unknown node kind {kind!r}; built-in kinds: "
                          f"{', '.join(BUILTIN_KINDS)}, or a user class 'package.module:Class'")
    return load_object(kind, "node kind")


def _params(cls: type[Node], kind: str, params: dict, source: str, at: str):
    model = getattr(cls, "Params", None)
    if kind in BUILTIN_KINDS:
        if params:
            raise ConfigError(f"{source}: {at}: built-in kind {kind!r} takes no params (its "
                              f"settings are the scenario's sections) (value: {params!r})")
        return params
    return params if model is None else validate(model, f"{source}: {at}", params)


class _Resolved:
    """Each node's class, params and context, and the checked Graph; every kind's `check`
    has passed."""

    def __init__(self, config: ScenarioConfig, source: str):
        self.classes: dict[str, type[Node]] = {}
        self.params: dict[str, object] = {}
        specs: dict[str, NodeSpec] = {}
        rates: dict[str, float] = {}
        for name, n in config.graph.nodes.items():
            at = f"graph.nodes.{name}"
            try:
                cls = node_class(n.kind)
                specs[name] = spec_of(cls)
                rate = n.rate_hz if n.rate_hz is not None else declared_rate_hz(cls, config)
            except ConfigError as e:
                raise ConfigError(f"{source}: {at}.kind: {e}") from e
            if rate is None:
                raise ConfigError(f"{source}: {at}.rate_hz: kind {n.kind!r} declares no "
                                  f"RATE_HZ; give the node a rate_hz")
            self.classes[name], rates[name] = cls, rate
            self.params[name] = _params(cls, n.kind, n.params, source, f"{at}.params")
        self.graph = Graph.build(config, specs, rates, source)
        self.config = config
        for name, cls in self.classes.items():
            try:
                cls.check(self.context(name))
            except ConfigError as e:
                raise ConfigError(f"{source}: graph.nodes.{name}: {e}") from e

    def context(self, name: str) -> NodeContext:
        return NodeContext(name, self.graph.nodes[name].rate_hz, self.config,
                           self.params[name], self.graph.receivers(name),
                           self.graph.input_rates(name))


def resolve_graph(config: ScenarioConfig, source: str = "<scenario>") -> Graph:
    """The scenario's Graph, every node kind resolved and checked (its params, its `check`);
    ConfigError naming `source`, the field path and the value otherwise."""
    return _Resolved(config, source).graph


def node_factory(config: ScenarioConfig) -> tuple[Graph, Callable[[str], Node]]:
    """The scenario's Graph and a factory that builds a fresh node by name (with its crash
    and stall faults, cpsnav.faults)."""
    resolved = _Resolved(config, "<scenario>")

    def make(name: str) -> Node:
        return resolved.classes[name](resolved.context(name))

    return resolved.graph, with_node_faults(make, config.faults) if config.faults else make


def make_node(name: str, config: ScenarioConfig) -> Node:
    """A fresh node `name` of the scenario `config` (a convenience for tests and scripts)."""
    return node_factory(config)[1](name)
