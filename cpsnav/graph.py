"""The process graph of a scenario, checked against its nodes' specs: named nodes with their
rates and ports, edges by index and name, one seeded channel Link per edge.

`Graph.build(config, specs, rates, source)` is given what each node's kind declares (its
NodeSpec and rate, resolved by cpsnav.nodes.resolve_graph) and checks every edge: the ports
exist, the message types match, a `zero` / `hold_then_zero` receiver feeds a zero-able
input. A mistake is a ConfigError naming `source`, the field path and the value, raised
before anything starts. The runtime takes a Graph and never looks at node kinds.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field

from channel.config import ChannelConfig
from channel.link import Link
from channel.specs import ReceiverSpec
from cpsnav.config import ScenarioConfig
from cpsnav.errors import ConfigError
from cpsnav.fault_config import FaultConfig
from cpsnav.faults import EdgeFaults, edge_faults
from cpsnav.node import NS_PER_S, NodeSpec


@dataclass(frozen=True)
class GraphNode:
    name: str
    kind: str
    rate_hz: float
    spec: NodeSpec


@dataclass(frozen=True)
class Edge:
    index: int  # position in the config's edge list (the wire refers to edges by it)
    name: str
    src_node: str
    src_port: str
    dst_node: str
    dst_port: str
    channel: ChannelConfig | None


def end_ns(config: ScenarioConfig) -> int:
    """The run's end in integer ns: the last step of every node is at or before it."""
    return round(config.run.duration_s * NS_PER_S)


def _problem(source: str, where: str, message: str, value: object) -> ConfigError:
    return ConfigError(f"{source}: {where}: {message} (value: {value!r})")


@dataclass(frozen=True)
class Graph:
    """Nodes by name (config order), edges in config order, the run's end and seed, the
    scenario's faults."""

    nodes: dict[str, GraphNode]
    edges: list[Edge]
    end_ns: int
    seed: int
    faults: list[FaultConfig] = field(default_factory=list)

    @classmethod
    def build(cls, config: ScenarioConfig, specs: Mapping[str, NodeSpec],
              rates: Mapping[str, float], source: str = "<scenario>") -> "Graph":
        nodes = {name: GraphNode(name, n.kind, rates[name], specs[name])
                 for name, n in config.graph.nodes.items()}
        edges = []
        for i, e in enumerate(config.graph.edges):
            src_node, src_port = e.source.split(".")
            dst_node, dst_port = e.target.split(".")
            out = nodes[src_node].spec.outputs.get(src_port)
            if out is None:
                raise _problem(source, f"graph.edges[{i}].from", f"{src_node} (kind "
                               f"{nodes[src_node].kind}) has no output {src_port!r}; its "
                               f"outputs: {sorted(nodes[src_node].spec.outputs)}", e.source)
            dst = nodes[dst_node].spec
            into = dst.inputs.get(dst_port)
            if into is None:
                raise _problem(source, f"graph.edges[{i}].to", f"{dst_node} (kind "
                               f"{nodes[dst_node].kind}) has no input {dst_port!r}; its "
                               f"inputs: {sorted(dst.inputs)}", e.target)
            if out is not into:
                raise _problem(source, f"graph.edges[{i}]", f"{e.source} carries "
                               f"{out.__name__}, {e.target} expects {into.__name__}",
                               f"{e.source}->{e.target}")
            policy = e.channel.receiver.kind if e.channel else "hold"
            if policy != "hold" and dst_port not in dst.zero_inputs:
                raise _problem(source, f"graph.edges[{i}].channel.receiver.kind",
                               f"needs a zero value; {e.target} has none (zero-able inputs "
                               f"of {dst_node}: {sorted(dst.zero_inputs) or 'none'}): use "
                               f"'hold'", policy)
            edges.append(Edge(i, e.label, src_node, src_port, dst_node, dst_port, e.channel))
        return cls(nodes, edges, end_ns(config), config.run.seed, list(config.faults))

    def links(self) -> dict[str, Link]:
        """One Link per edge, seeded by the run seed and keyed by the edge name (an ideal
        edge delivers everything at once)."""
        return {e.name: Link(e.name, e.channel or ChannelConfig(), self.seed)
                for e in self.edges}

    def edge_faults(self) -> dict[str, EdgeFaults]:
        """Fresh EdgeFaults (cpsnav.faults) of the edges that have any, by edge name."""
        return edge_faults(self.seed, self.faults)

    def input_rates(self, node: str) -> dict[str, float]:
        """The rate of the node that feeds each connected input of `node`."""
        return {e.dst_port: self.nodes[e.src_node].rate_hz for e in self.edges
                if e.dst_node == node}

    def receivers(self, node: str) -> dict[str, ReceiverSpec]:
        """The receiver policy of every input of `node` (hold where not configured)."""
        out = dict.fromkeys(self.nodes[node].spec.inputs, ReceiverSpec())
        for e in self.edges:
            if e.dst_node == node and e.channel is not None:
                out[e.dst_port] = e.channel.receiver
        return out
