"""Bad input is refused with exit 2 and a message naming the file, field and value: never a
traceback, a hang, a silent default or an output outside the chosen folder."""

import math
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cpsnav.cli import main
from cpsnav.config import SAFE_NAME, RunConfig
from cpsnav.configbase import MAX_YAML_CHARS, VALUE_CHARS, parse_yaml, short_repr
from cpsnav.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
FIG20 = ROOT / "configs" / "paper" / "fig20_burst_loss.yaml"
SWEEP = ROOT / "configs" / "sweeps" / "ge_grid.yaml"
CMD = "graph.edges[controller.cmd->plant.cmd]"
TIMED = "{kind: timed_gilbert_elliott, mean_good_s: 1, mean_bad_s: 0.5}"


def cli(capsys, *argv: str) -> tuple[int, str]:
    """`cpsnav argv` in-process: (exit status, stderr)."""
    code = main(list(argv))
    return code, capsys.readouterr().err


def check(capsys, *sets: str, path: Path = FIG20) -> tuple[int, str]:
    return cli(capsys, "config", "check", str(path), *(a for s in sets for a in ("--set", s)))


# --- 1. finite numbers; trace files -------------------------------------------------------


@pytest.mark.parametrize(("assignment", "where"), [
    ("run.duration_s=.inf", "run.duration_s"),
    ("controller.rate_hz=.inf", "controller.rate_hz"),
    ("robot.plant_rate_hz=.nan", "robot.plant_rate_hz"),
    ("world.obstacles[0].center=[.inf, 0]", "world.obstacles[0].center[0]"),
    (f"{CMD}.channel.delay={{kind: constant, base_s: .inf}}", "channel.delay.base_s"),
    (f"{CMD}.channel.deadline_s=.inf", "channel.deadline_s"),
    (f"{CMD}.channel.loss=[{{kind: timed_gilbert_elliott, mean_good_s: .inf, mean_bad_s: 1}}]",
     "channel.loss[0]"),
])
def test_infinite_and_nan_numbers_are_refused(capsys, assignment, where):
    code, err = check(capsys, assignment)
    assert code == 2 and where in err and "Traceback" not in err


def test_infinity_with_a_meaning_is_kept(capsys):
    loss = f"{CMD}.channel.loss=[{{kind: timed_gilbert_elliott, loss_rate: 0, mean_burst_s: 1}}]"
    assert check(capsys, loss)[0] == 0


def test_a_timed_chain_switching_too_often_for_the_run_is_refused_at_once(capsys):
    fast = f"{CMD}.channel.loss=[{{kind: timed_gilbert_elliott, loss_rate: 0.1, " \
           "mean_burst_s: 1e-7}]"
    start = time.monotonic()
    code, err = check(capsys, fast)
    assert code == 2 and "6e+07 state switches" in err and time.monotonic() - start < 5
    slow = fast.replace("1e-7", "1e-4")  # 6e4 switches in 30 s: fine
    assert check(capsys, slow)[0] == 0


def test_a_missing_trace_file_is_refused_at_load(capsys, tmp_path):
    code, err = check(capsys, f"{CMD}.channel.loss=[{{kind: trace, path: {tmp_path}/no.txt}}]")
    assert code == 2
    assert "graph.edges[4].channel.loss[0].path" in err and "no.txt" in err


# --- 2. YAML bombs and long values ---------------------------------------------------------


def laughs(levels: int, width: int = 10) -> str:
    lines = [f"a0: &a0 [{', '.join(['x'] * width)}]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels)]
    return "\n".join(lines) + f"\nname: *a{levels - 1}\n"


def test_a_billion_laughs_is_refused_fast_and_short(capsys, tmp_path):
    path = tmp_path / "laughs.yaml"
    path.write_text(laughs(9))
    start = time.monotonic()
    code, err = cli(capsys, "config", "check", str(path))
    assert time.monotonic() - start < 5
    assert code == 2 and "aliases expand" in err and len(err) < 400


def test_values_in_errors_are_cut(capsys, tmp_path):
    path = tmp_path / "aliases.yaml"
    path.write_text(laughs(4))  # 10^4 items: under the alias bound, too long to print
    code, err = cli(capsys, "config", "check", str(path))
    assert code == 2 and "name:" in err
    assert all(len(line) < VALUE_CHARS + 200 for line in err.splitlines())
    text = short_repr("y" * 5000)
    assert len(text) < VALUE_CHARS + 30 and text.endswith("(5000 chars)")


def test_a_huge_yaml_text_is_refused():
    with pytest.raises(ConfigError, match="more than a config may hold"):
        parse_yaml("#" * (MAX_YAML_CHARS + 1), "big.yaml")


# --- 3. tracebacks become errors -----------------------------------------------------------


def test_a_latin1_config_is_refused(capsys, tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: café\n".encode("latin-1"))
    code, err = cli(capsys, "config", "check", str(path))
    assert code == 2 and "not UTF-8" in err and str(path) in err


def test_channel_fit_of_a_binary_file(capsys, tmp_path):
    path = tmp_path / "trace.bin"
    path.write_bytes(bytes(range(256)))
    code, err = cli(capsys, "channel", "fit", str(path))
    assert code == 2 and str(path) in err


@pytest.mark.parametrize(("args", "message"), [
    (["--seed", "-1"], "--seed"),
    (["--n", "1000000000"], "--n"),
    (["--rate-hz", "1e-300"], "state switches"),
    (["--rate-hz", "inf"], "--rate-hz"),
])
def test_channel_check_arguments_are_bounded(capsys, args, message):
    start = time.monotonic()
    code, err = cli(capsys, "channel", "check", TIMED, *args)
    assert code == 2 and message in err and time.monotonic() - start < 5


@pytest.mark.parametrize("command", [
    ["run", str(FIG20)], ["sweep", str(SWEEP)], ["report", str(ROOT)], ["paper", "fuzzy"],
    ["channel", "check", TIMED, "--n", "10"],
])
@pytest.mark.parametrize("kind", ["file", "under_file", "proc"])
def test_out_that_cannot_be_a_folder(capsys, tmp_path, command, kind):
    afile = tmp_path / "afile"
    afile.write_text("")
    out = {"file": afile, "under_file": afile / "sub", "proc": Path("/proc/x")}[kind]
    code, err = cli(capsys, *command, "--out", str(out))
    assert code == 2 and f"--out {out}: cannot create the folder" in err


# --- 4. no silent choices -------------------------------------------------------------------


def test_a_repeated_key_names_the_key_and_line(capsys, tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("name: a\nrun: {seed: 1}\nname: b\n")
    code, err = cli(capsys, "config", "check", str(path))
    assert code == 2 and "key 'name' repeated (line 3)" in err


def test_merge_keys_are_not_repeats():
    data = parse_yaml("base: &b {x: 1, y: 2}\nother: {<<: *b, x: 3}\n", "merge.yaml")
    assert data["other"] == {"x": 3, "y": 2}


@pytest.mark.parametrize(("assignment", "message"), [
    ("graph.edges=[]", "at least one edge"),
    ("graph={nodes: {}, edges: []}", "at least one node"),
])
def test_an_empty_graph_is_refused(capsys, assignment, message):
    code, err = check(capsys, assignment)
    assert code == 2 and message in err


@pytest.mark.parametrize("name", ["../x", "a/b", ".hidden", "..", "", "x" * 101, "é"])
def test_names_are_safe_for_paths(capsys, name):
    code, err = check(capsys, f"name={name!r}".replace("'", '"'))
    assert code == 2 and "name: " in err


def test_a_name_with_dots_and_dashes_is_fine(capsys):
    assert check(capsys, "name=fig20.v2-b_1")[0] == 0


# --- 5. generated bad input: always exit 2 with a field path -----------------------------


def yaml_text(value) -> str:
    """`value` as a one-line YAML flow (floats as .inf / .nan where they are)."""
    return yaml.safe_dump(value, default_flow_style=True, allow_unicode=True,
                          width=math.inf).strip().removesuffix("...").strip()


NOT_A_NUMBER = st.text(min_size=1).filter(lambda s: not _is_number(s))
POSITIVE = ["run.duration_s", "controller.rate_hz", "sensor.rate_hz", "robot.radius",
            "guidance.kappa1", "controller.k1", "recording.flush_s"]
BAD_POSITIVE = st.one_of(st.floats(max_value=0), st.sampled_from([math.inf, math.nan]),
                         NOT_A_NUMBER, st.lists(st.integers(), min_size=1))
BAD_PROB = st.one_of(st.floats(min_value=1, exclude_min=True),
                     st.floats(max_value=0, exclude_max=True), st.just(math.nan))
UNICODE = st.text(st.characters(codec="utf-8"), min_size=1, max_size=300)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _bad_names(text: str) -> bool:
    return not SAFE_NAME.match(text)


ASSIGNMENTS = st.one_of(
    st.tuples(st.sampled_from(POSITIVE), BAD_POSITIVE.map(yaml_text)),
    st.tuples(st.just("run.seed"), st.one_of(st.integers(max_value=-1), NOT_A_NUMBER,
                                             st.floats(allow_nan=True).filter(
                                                 lambda x: not float(x).is_integer()))
              .map(yaml_text)),
    st.tuples(st.just("run.mode"), UNICODE.filter(lambda s: s not in ("lockstep", "realtime"))
              .map(yaml_text)),
    st.tuples(st.just("name"), UNICODE.filter(_bad_names).map(yaml_text)),
    st.tuples(st.from_regex(r"\Arun\.[a-z_]{1,20}\Z").filter(
        lambda k: k.split(".")[1] not in RunConfig.model_fields), st.just("1")),
    st.tuples(UNICODE.filter(lambda s: "->" not in s and not s.strip().isdigit())
              .map(lambda s: f"graph.edges[{s}].name"), st.just("x")),
    st.tuples(st.just(f"{CMD}.channel.loss"),
              BAD_PROB.map(lambda p: yaml_text([{"kind": "bernoulli", "p": p}]))),
    st.tuples(st.just("world.obstacles[0].center"),
              st.one_of(st.just([math.inf, 0]), st.just([0, math.nan]), st.just([1]),
                        st.lists(NOT_A_NUMBER, min_size=2, max_size=2)).map(yaml_text)),
)


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ASSIGNMENTS)
def test_generated_bad_overrides_exit_2_naming_the_field(capsys, assignment):
    key, value = assignment
    code, err = check(capsys, f"{key}={value}")
    assert code == 2, (key, value, err)
    assert "Traceback" not in err
    assert key.split(".")[0].split("[")[0] in err, (key, err)
