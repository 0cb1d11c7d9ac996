"""A Zenoh access-control policy derived from the graph: default deny, one subject per
certificate common name (cpsnav.deploy.certs), each allowed exactly its part of the bus's
key layout (cpsnav.runtime.wire) under the run prefix `prefix` (`cpsnav/*`: any run).

Enforced by the router, on every link to it (agents are its clients), in both directions:
`ingress` is what a subject may send to the router, `egress` what the router may deliver
to it. Node N, fed by the nodes U (the sources of its in-edges):
- sends (put, delete) only on its own keys: `out/N/<each output port>`, `out/N/batch`,
  `out/N/bulk`, `out/N/report`, `probe/N/batch|bulk`;
- subscribes to and receives only its inputs: its inbox `in/N/**` (the launcher's start and
  stop, realtime deliveries) and `out/U/batch|bulk`, `probe/U/batch|bulk` of its upstream
  nodes;
- liveliness: declares only its own tokens `alive/N` and `config/N/<digest>` (the scenario
  it loaded, which the launcher checks), watches and queries `alive/*`;
- is told of every subscription in the run (its publishers must know the recorder's).
The launcher (`launcher`: the hub and, in its own process, the recorder, which subscribes
to everything the run's nodes send) sends only on the inboxes `in/*/**`, subscribes to and
receives `out/**`, declares the tokens `alive/hub` and `alive/recorder` and watches `alive/*`
and the agents' `config/*/*`.
Anything else (another node's key, a queryable, any key outside the run) is denied.
"""

import re

from cpsnav.deploy.tls import LAUNCHER, ROUTER
from cpsnav.errors import ConfigError
from cpsnav.graph import Graph
from cpsnav.runtime import wire

ANY_RUN = "cpsnav/*"
_PREFIX = re.compile(r"^cpsnav/(\*|[A-Za-z0-9_-]+)$")
_PUT = ["put", "delete"]
_WATCH = ["declare_liveliness_subscriber", "liveliness_query"]


def _rule(rule_id: str, flow: str, messages: list[str], keys: list[str]) -> dict:
    return {"id": rule_id, "messages": messages, "flows": [flow], "permission": "allow",
            "key_exprs": sorted(set(keys))}


def _node_rules(graph: Graph, name: str, prefix: str) -> list[dict]:
    ups = sorted({e.src_node for e in graph.edges if e.dst_node == name})
    own = ([wire.out_key(prefix, name, leaf) for leaf in
            (*graph.nodes[name].spec.outputs, "batch", "bulk", "report")]
           + [wire.probe_key(prefix, name, s) for s in ("batch", "bulk")])
    inputs = [wire.in_key(prefix, name, "**"),
              *(k(prefix, u, s) for u in ups for s in ("batch", "bulk")
                for k in (wire.out_key, wire.probe_key))]
    return [_rule(f"{name}/send", "ingress", _PUT, own),
            _rule(f"{name}/subscribe", "ingress", ["declare_subscriber"], inputs),
            _rule(f"{name}/receive", "egress", _PUT, inputs),
            _rule(f"{name}/token", "ingress", ["liveliness_token"],
                  [wire.alive_key(prefix, name), wire.config_key(prefix, name, "*")])]


def _launcher_rules(prefix: str) -> list[dict]:
    inboxes, outs = [f"{prefix}/in/**"], [f"{prefix}/out/**"]
    configs = wire.config_key(prefix, "*", "*")
    return [_rule(f"{LAUNCHER}/send", "ingress", _PUT, inboxes),
            _rule(f"{LAUNCHER}/subscribe", "ingress", ["declare_subscriber"], outs),
            _rule(f"{LAUNCHER}/receive", "egress", _PUT, outs),
            _rule(f"{LAUNCHER}/token", "ingress", ["liveliness_token"],
                  [wire.alive_key(prefix, "hub"), wire.alive_key(prefix, "recorder")]),
            _rule(f"{LAUNCHER}/configs", "ingress", _WATCH, [configs]),
            _rule(f"{LAUNCHER}/config-tokens", "egress", ["liveliness_token", "reply"],
                  [configs])]


def _common_rules(prefix: str) -> list[dict]:
    """Every subject watches the run's tokens (declares and queries, is told of them) and is
    told of every subscription in the run: a declaration is let through only if a rule's key
    includes its key (the recorder's `out/*/bulk` is in no node's own keys), and a publisher
    sends only to the subscriptions it knows of. Who listens is no secret; data is still
    filtered per key."""
    tokens = [wire.alive_key(prefix, "*")]
    return [_rule("run/watch", "ingress", _WATCH, tokens),
            _rule("run/tokens", "egress", ["liveliness_token", "reply"], tokens),
            _rule("run/subscribers", "egress", ["declare_subscriber"], [f"{prefix}/**"])]


def acl_policy(graph: Graph, prefix: str = ANY_RUN) -> dict:
    """The `access_control` object (Zenoh 1.x): enabled, default deny, a subject and a policy
    per node and the launcher, matched by certificate common name. ConfigError for a bad
    prefix or a node named like the launcher or the router (their certificates' names)."""
    if not _PREFIX.match(prefix):
        raise ConfigError(f"--prefix {prefix!r}: expected cpsnav/<run id> or {ANY_RUN}")
    if taken := sorted({LAUNCHER, ROUTER} & set(graph.nodes)):
        raise ConfigError(f"node name {taken[0]!r} is the name of a deployment certificate "
                          f"({LAUNCHER}, {ROUTER}): rename the node")
    common = _common_rules(prefix)
    own = {name: _node_rules(graph, name, prefix) for name in graph.nodes}
    own[LAUNCHER] = _launcher_rules(prefix)
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": common + [r for rules in own.values() for r in rules],
        "subjects": [{"id": n, "cert_common_names": [n]} for n in own],
        "policies": [{"id": n, "subjects": [n], "rules": [r["id"] for r in common + rules]}
                     for n, rules in own.items()],
    }
