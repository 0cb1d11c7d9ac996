"""The walk back along a lockstep run's critical path (cpsnav.runtime.critical_path), on
timelines whose parts are worked out by hand (times in ns)."""

import pytest

from cpsnav.errors import Rejected
from cpsnav.runtime.critical_path import PARTS, check_timeline, critical_path


def _timeline(runs, receipts=(), probes=()):
    return {"runs": [list(r) for r in runs], "receipts": [list(r) for r in receipts],
            "probes": [list(p) for p in probes]}


def _ns(result: dict) -> dict:
    return {part: round(v * 1e9) for part, v in result["parts_s"].items()}


def test_a_cycle_of_two_nodes_is_split_into_its_parts():
    # a steps 0-10 and stamps its batch at 12; b's callback has it at 20, its main thread at
    # 25, b steps 30-50 and stamps at 55 (3 of it the probe's put); a has it at 60, takes it
    # at 70 and steps 100-110
    timelines = {
        "a": _timeline([(0, 10), (100, 110)], [("b", 55, 60, 70)]),
        "b": _timeline([(30, 50)], [("a", 12, 20, 25)], [(55, 3)]),
    }
    result = critical_path(timelines)
    assert _ns(result) == {"steps": 10 + 20 + 10, "publishing": 2 + 2, "probing": 3,
                           "transport": 8 + 5, "hand-over": 5 + 10, "receipt": 5 + 30,
                           "own loop": 0}
    assert result["span_s"] == pytest.approx(110e-9)
    assert sum(result["parts_s"].values()) == pytest.approx(result["span_s"])
    assert result["hops"] == 2
    assert result["steps_s"] == pytest.approx({"a": 20e-9, "b": 20e-9})


def test_a_node_still_busy_when_its_input_came_waited_for_itself():
    # b steps 0-4 and stamps at 5; a has it at 8, takes it at 9 and steps 10-40; b's second
    # batch (stamped 15) is taken at 20, while a is busy: a's next run, 45-60, waited for a
    timelines = {
        "a": _timeline([(10, 40), (45, 60)], [("b", 5, 8, 9), ("b", 15, 18, 20)]),
        "b": _timeline([(0, 4), (12, 14)]),
    }
    result = critical_path(timelines)
    assert _ns(result) == {"steps": 15 + 30 + 4, "publishing": 1, "probing": 0,
                           "transport": 3, "hand-over": 1, "receipt": 1, "own loop": 5}
    assert result["span_s"] == pytest.approx(60e-9) and result["hops"] == 1


def test_no_run_of_steps_gives_an_empty_path():
    result = critical_path({"a": _timeline([])})
    assert result == {"span_s": 0.0, "parts_s": dict.fromkeys(PARTS, 0.0), "steps_s": {},
                      "hops": 0}


@pytest.mark.parametrize("bad", [
    [], {"runs": []}, {"runs": [[1]], "receipts": [], "probes": []},
    {"runs": [[1, 2.5]], "receipts": [], "probes": []},
    {"runs": [], "receipts": [[1, 2, 3, 4]], "probes": []},
    {"runs": [], "receipts": [], "probes": [["x", 1]]},
])
def test_a_malformed_timeline_is_rejected(bad):
    with pytest.raises(Rejected):
        check_timeline(bad)
