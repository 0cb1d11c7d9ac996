"""The architecture of issue 9: every scenario keeps its content hash, graphs of named nodes,
edges by name, one validation path, and layers that only look down."""

import ast
import json
import re
from pathlib import Path

import pytest

import cpsnav
from channel.config import parse_shim_config
from cpsnav.cli import main
from cpsnav.config import ScenarioConfig, paper_edges, validate_scenario
from cpsnav.errors import ConfigError
from cpsnav.nodes import node_factory, resolve_graph
from cpsnav.record.read import read_run

ROOT = Path(__file__).resolve().parents[1]
CMD = "controller.cmd->plant.cmd"

# content_hash of every scenario of configs/ (in-process, lockstep, as the files give them).
# Issue 9's change of layout changed none. Issue 10 changed all: Truth carries the held
# command's stamp, Reference the controller's errors and command, the monitor emits every
# plant step and a LossHold per loss hold; and the fuzzy speed's input (guidance.speed_input)
# changed the courses of fig18-21 and two_obstacles. Issue 13 added faults/controller_restart.
# Issue 15's compiled render (sensing/kernel.py) changed every scenario with a depth camera:
# sigma_z in plain float32 operations instead of cv2.addWeighted (fused multiply-adds in its
# vector body, not in its scalar tail) moves a pixel by 1 mm in about 1 frame of 180
# (two_obstacles: 5 pixels in 901 frames); the noise-free frames are bit for bit the same.
# Issue 15's payload digest (cpsnav.payload_digest: XXH3-128 in place of sha256) changed all,
# and nothing else did: with sha256 put back as the payload digest, every run gave its
# previous hash here.
# cpsnav.numerics (the same bits on every CPU) changed all: the monitor's smallest
# eigenvalue of Q by Jacobi rotations, not LAPACK's eigvalsh through OpenBLAS's per-CPU
# kernels, moves min_eig_q in its last bits (alone it gives section7_*'s new hashes: with
# eigvalsh back, their old ones); the fuzzy centroid's correctly rounded sums and the box
# corners in plain float64 (no BLAS) move the camera scenarios' courses by up to 1e-12
# relative (min_clearance_m, distance_travelled_m); no verdict, collision or count changed.
# The camera set-up's C-library trigonometry changed no frame here.
PINNED = {
    "controller_restart": "ea0eb2d13cd97f2385e2211f093d44e2897de51b76d0a81de4687a297875ce74",
    "fig18_no_loss": "c8b240b6f516a2d3c9d4db5d8336c552bddde1877721988922649411bb6eb06f",
    "fig19_random_loss": "862e6b7b1f35e31414d6b33aa086cec66385f56e8688f633fd78dbbcb6f10133",
    "fig20_burst_loss": "46efb72cf3ffaa31000c5ef2d5350090e0b5c402481563d9d9982b4dd4452d4e",
    "fig21_comparison": "d3dfb4c5c239d361c26e2a98690d68bc66b58700c8432822aae7392ed1ec97a0",
    "section7_circle": "3211f9f2571df3434960c040100e59c11bca5c136532e0b294ff906388005b32",
    "section7_line": "3fa938d1c1f4e760553f10d4cb8e6d2dac8d1a0416c7cef540233629d4372fc5",
    "section7_random": "d4756fb838b16798eac9776a1945dbbaa37f33d1a63c6292f82f990465e991d3",
    "section7_setpoint": "955fd02279ef9f6608e86047192e81f820fcd8712dc70fd0f1e1d1ebc0bf8264",
    "two_obstacles": "d0701e901d3e83a0d966851665ebf4c9fca189e465239118b49ce1c1f0ac4850",
}


def _scenario_files() -> dict[str, Path]:
    files = sorted((ROOT / "configs").rglob("*.yaml"))
    return {p.stem: p for p in files if not {"examples", "sweeps"} & set(p.parts)}


def test_every_scenario_is_pinned():
    assert set(_scenario_files()) == set(PINNED)


@pytest.mark.parametrize("name", sorted(PINNED))
def test_every_scenario_keeps_its_content_hash(name, tmp_path):
    config = cpsnav.load_scenario(_scenario_files()[name])
    summary = cpsnav.run(config, tmp_path, transport="inproc")
    assert summary.completed, summary.error
    assert summary.content_hash == PINNED[name]


# --- graphs of named nodes ------------------------------------------------------------------


def _renamed() -> dict:
    """The paper's graph with every node renamed: a name is not a kind."""
    names = {"sensor": "cam", "guidance": "vision", "controller": "smc", "plant": "p3dx",
             "monitor": "watch"}
    edges = []
    for e in paper_edges():
        (src, sp), (dst, dp) = e.source.split("."), e.target.split(".")
        edge = {"from": f"{names[src]}.{sp}", "to": f"{names[dst]}.{dp}"}
        if e.channel is not None:
            edge["channel"] = e.channel.model_dump()
        edges.append(edge)
    return {"graph": {"nodes": {new: {"kind": old} for old, new in names.items()},
                      "edges": edges}, "run": {"duration_s": 1.0, "transport": "inproc"}}


def test_named_nodes_run_under_their_names(tmp_path):
    config = ScenarioConfig.model_validate(_renamed())
    summary = cpsnav.run(config, tmp_path)
    assert summary.completed, summary.error
    topics = set(read_run(tmp_path / "run.mcap").messages)
    assert {"/cam/frame", "/vision/desired", "/smc/cmd", "/p3dx/truth"} <= topics
    assert not {t for t in topics if t.startswith(("/sensor/", "/plant/"))}
    assert set(summary.links) == {f"{e['from']}->{e['to']}" for e in _renamed()["graph"]["edges"]}


@pytest.mark.parametrize("change, path, needle", [
    (lambda d: d["graph"]["edges"][0].update({"from": "nobody.pose"}), "graph",
     "no node 'nobody'"),
    (lambda d: d["graph"]["nodes"].update(hub={"kind": "sensor"}), "graph.nodes",
     "reserved"),
    (lambda d: d["graph"]["nodes"]["cam"].update(kind="sensr"), "graph.nodes.cam.kind",
     "unknown node kind 'sensr'"),
    (lambda d: d["graph"]["nodes"]["cam"].update(kind="nowhere.module:Cls"),
     "graph.nodes.cam.kind", "cannot import 'nowhere.module'"),
    (lambda d: d["graph"]["nodes"]["cam"].update(kind="cpsnav.messages:Pose"),
     "graph.nodes.cam.kind", "is not a node class"),
    (lambda d: d["graph"]["nodes"]["cam"].update(params={"x": 1}),
     "graph.nodes.cam.params", "takes no params"),
    (lambda d: d["graph"]["edges"][1].update({"to": "vision.depth"}), "graph.edges[1].to",
     "has no input 'depth'"),
    (lambda d: d["graph"]["edges"][1].update({"from": "p3dx.odom"}), "graph.edges[1]",
     "carries Odometry, vision.frame expects DepthFrame"),
], ids=["unknown-node", "reserved", "unknown-kind", "no-module", "not-a-node", "params",
        "unknown-port", "types"])
def test_graph_mistakes_name_the_field(change, path, needle):
    data = _renamed()
    change(data)
    with pytest.raises(ConfigError) as err:
        resolve_graph(validate_scenario("g.yaml", data), "g.yaml")
    assert str(err.value).startswith(f"g.yaml: {path}: "), str(err.value)
    assert needle in str(err.value)


def test_a_user_kind_without_a_rate_needs_one_in_the_graph(tmp_path, monkeypatch):
    (tmp_path / "mykinds.py").write_text(
        "from cpsnav.messages import Desired\nfrom cpsnav.nodes import PureNode\n\n\n"
        "class Relay(PureNode):\n    INPUTS = {'desired': Desired}\n"
        "    OUTPUTS = {'desired': Desired}\n\n"
        "    def step(self, t_ns, inbox, rng):\n"
        "        return []\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    data = {"graph": {"nodes": {**{n: {"kind": n} for n in ("sensor", "guidance", "controller",
                                                             "plant", "monitor")},
                                "relay": {"kind": "mykinds:Relay"}}}}
    with pytest.raises(ConfigError, match=r"graph.nodes.relay.rate_hz: kind 'mykinds:Relay' "
                                          r"declares no RATE_HZ"):
        resolve_graph(ScenarioConfig.model_validate(data))
    data["graph"]["nodes"]["relay"]["rate_hz"] = 15.0
    graph, make = node_factory(ScenarioConfig.model_validate(data))
    assert graph.nodes["relay"].rate_hz == 15.0 and make("relay").rate_hz == 15.0


# --- a user control law -------------------------------------------------------------------


def test_controller_law_mistakes_are_config_errors():
    with pytest.raises(ConfigError, match="s.yaml: controller: Value error, law replaces kind"):
        validate_scenario("s.yaml", {"controller": {"kind": "kanayama", "law": "a.b:C"}})
    with pytest.raises(ConfigError, match="params are the user law's"):
        validate_scenario("s.yaml", {"controller": {"params": {"k": 1}}})
    config = ScenarioConfig.model_validate({"controller": {"law": "cpsnav.control:Nope"}})
    with pytest.raises(ConfigError, match=r"s.yaml: graph.nodes.controller: controller.law "
                                          r"'cpsnav.control:Nope': 'cpsnav.control' has no"):
        resolve_graph(config, "s.yaml")
    config = ScenarioConfig.model_validate(
        {"controller": {"law": "cpsnav.control:SwitchingSMC", "params": {"k1": 5.0}}})
    with pytest.raises(ConfigError, match="TypeError building it from controller.params"):
        resolve_graph(config)


def test_a_builtin_class_as_a_user_law_gives_the_builtin_content(tmp_path):
    """controller.law = the switching SMC's own class, built from params: bit for bit the
    run of kind switching_smc (the law is really what the controller calls)."""
    base = cpsnav.load_scenario(ROOT / "configs/two_obstacles.yaml")
    law = cpsnav.load_scenario(ROOT / "configs/two_obstacles.yaml", sets=[
        "controller.law=cpsnav.control.smc:SwitchingSMC", "controller.params={k1: 5, k2: 2}"])
    other = cpsnav.load_scenario(ROOT / "configs/two_obstacles.yaml", sets=[
        "controller.law=cpsnav.control.smc:SwitchingSMC", "controller.params={k1: 4, k2: 2}"])
    hashes = [cpsnav.run(c, tmp_path / str(i), transport="inproc", duration=3.0).content_hash
              for i, c in enumerate((base, law, other))]
    assert hashes[0] == hashes[1] != hashes[2]


# --- edges by name ----------------------------------------------------------------------------


def test_set_addresses_an_edge_by_name_as_by_index():
    fig20 = ROOT / "configs/paper/fig20_burst_loss.yaml"
    loss = "[{kind: bernoulli, p: 0.2}]"
    by_name = cpsnav.load_scenario(fig20, sets=[f"graph.edges[{CMD}].channel.loss={loss}"])
    by_index = cpsnav.load_scenario(fig20, sets=[f"graph.edges[4].channel.loss={loss}"])
    assert by_name == by_index
    assert by_name.graph.edges[4].channel.loss[0].p == 0.2
    named = cpsnav.load_scenario(fig20, sets=["graph.edges[4].name=radio",
                                              "graph.edges[radio].channel.deadline_s=0.05"])
    assert named.graph.edges[4].channel.deadline_s == 0.05
    with pytest.raises(ConfigError, match=r"no item \[plant.cmd->controller.cmd\] in "
                                          r"graph.edges; its items: plant.pose->sensor.pose"):
        cpsnav.load_scenario(fig20, sets=["graph.edges[plant.cmd->controller.cmd].name=x"])


# --- one validation path ----------------------------------------------------------------------


def test_the_same_mistake_has_the_same_field_path_everywhere(tmp_path, capsys):
    bad_loss = {"kind": "bernoulli", "p": 1.5}
    scenario = tmp_path / "scenario.json"
    data = ScenarioConfig().model_dump(by_alias=True)
    data["graph"]["edges"][4]["channel"]["loss"] = [bad_loss]
    scenario.write_text(json.dumps(data))
    assert main(["config", "check", str(scenario)]) == 2
    scenario_err = capsys.readouterr().err
    with pytest.raises(ConfigError) as shim:
        parse_shim_config({"links": [{"name": "cmd", "source": "a/b", "destination": "a/c",
                                      "loss": [bad_loss]}]}, "shim.yaml")
    assert main(["channel", "check", json.dumps(bad_loss), "--n", "10"]) == 2
    check_err = capsys.readouterr().err
    assert f"{scenario}: graph.edges[4].channel.loss[0].p: Input should be less" in scenario_err
    assert "shim.yaml: links[0].loss[0].p: Input should be less" in str(shim.value)
    assert "inline spec: p: Input should be less" in check_err
    assert "bernoulli." not in scenario_err + str(shim.value) + check_err


# --- layers -------------------------------------------------------------------------------------


def _layer_table() -> dict[str, int]:
    text = (ROOT / "docs/architecture.md").read_text()
    table = {name: int(m.group(1))
             for m in re.finditer(r"^\| (\d) \| (.+?) \|$", text, re.M)
             for name in m.group(2).split()}
    assert len(set(table.values())) == 7
    return table


def _modules() -> dict[str, Path]:
    out = {}
    for top in ("cpsnav", "channel", "agents", "benchmarks", "examples"):
        for path in (ROOT / top).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _imports(path: Path, modules: dict[str, Path]):
    """(line, imported project module) of every import in the file, function level too."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules
                     else node.module for a in node.names]
        else:
            continue
        yield from ((node.lineno, n) for n in names if n in modules)


def test_no_import_runs_from_a_lower_layer_to_a_higher_one():
    table, modules = _layer_table(), _modules()

    def layer(module: str) -> int | None:
        parts = module.split(".")
        return next((table[".".join(parts[:i])] for i in range(len(parts), 0, -1)
                     if ".".join(parts[:i]) in table), None)

    unplaced = sorted(m for m in modules if layer(m) is None)
    assert not unplaced, f"modules with no layer in docs/architecture.md: {unplaced}"
    upward = [f"{m} (layer {layer(m)}) imports {n} (layer {layer(n)}) at line {line}"
              for m, path in sorted(modules.items()) for line, n in _imports(path, modules)
              if layer(n) > layer(m)]
    assert not upward, "\n".join(upward)
    # the check can fail: the runtime's inproc bus importing the nodes would be caught
    assert layer("cpsnav.nodes") > layer("cpsnav.node") and layer("cpsnav.runtime.inproc") > 4



def test_the_readme_node_runs_as_written(tmp_path, monkeypatch):
    """The README's own example kind, copied out as it stands, spliced into the graph."""
    readme = (ROOT / "README.md").read_text()
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "class Halve" in b]
    (tmp_path / "readme_kinds.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    data = ScenarioConfig().model_dump(by_alias=True)
    data["graph"]["nodes"]["halve"] = {"kind": "readme_kinds:Halve", "params": {"factor": 0.5}}
    data["graph"]["edges"][2] = {"from": "guidance.desired", "to": "halve.desired"}
    data["graph"]["edges"].append({"from": "halve.desired", "to": "controller.desired"})
    data["run"] = {"duration_s": 1.0, "transport": "inproc"}
    summary = cpsnav.run(validate_scenario("readme", data), tmp_path / "run")
    assert summary.completed, summary.error
    rec = read_run(tmp_path / "run" / "run.mcap").messages
    guided = [(m["t"], m["v_d"]) for _, m in rec["/guidance/desired"]]
    halved = [(m["t"], m["v_d"]) for _, m in rec["/halve/desired"]]
    assert len(halved) > 10 and all(v > 0 for _, v in halved)
    for t, v in halved:  # half the guidance output of the step before (seen strictly after)
        assert v == 0.5 * max((g for g in guided if g[0] < t), key=lambda g: g[0])[1]
