"""EmitFates (cpsnav.runtime.emit_fates): a realtime run's emits and fates, put together in
whatever order the hub's subscriber and the relay's bring them."""

from cpsnav.runtime.emit_fates import EmitFates

EDGES = {("plant", "pose"): ["pose->sensor", "pose->monitor"], ("sensor", "frame"): ["frame"],
         ("monitor", "signals"): []}


def pairs() -> tuple[EmitFates, list]:
    out: list = []
    return EmitFates(EDGES, lambda item: out.append(("emit", item)),
                     lambda edge, record: out.append((edge, record))), out


def test_an_emit_waits_for_the_fates_of_every_edge_it_feeds_and_goes_before_them():
    p, out = pairs()
    p.emit(("plant", "pose"), 10, "pose 10")
    p.fate("pose->monitor", 10, "m10")
    assert out == []
    p.fate("pose->sensor", 10, "s10")
    assert out == [("emit", "pose 10"), ("pose->sensor", "s10"), ("pose->monitor", "m10")]


def test_a_fate_that_comes_first_waits_for_its_emit():
    p, out = pairs()
    p.fate("frame", 33, "f33")
    p.fate("frame", 66, "f66")
    assert out == []
    p.emit(("sensor", "frame"), 33, "frame 33")
    assert out == [("emit", "frame 33"), ("frame", "f33")]
    p.emit(("sensor", "frame"), 66, "frame 66")
    assert out[2:] == [("emit", "frame 66"), ("frame", "f66")]


def test_a_later_fate_decides_that_an_edge_never_saw_the_emit():
    p, out = pairs()
    p.emit(("sensor", "frame"), 33, "frame 33")
    p.fate("frame", 66, "f66")  # the relay refused frame 33
    assert out == [("emit", "frame 33")]
    p.emit(("sensor", "frame"), 66, "frame 66")
    assert out[1:] == [("emit", "frame 66"), ("frame", "f66")]


def test_an_older_fate_whose_emit_never_came_goes_on_alone():
    p, out = pairs()
    p.fate("frame", 33, "f33")  # the hub refused frame 33
    p.emit(("sensor", "frame"), 66, "frame 66")
    assert out == [("frame", "f33")]
    p.fate("frame", 66, "f66")
    assert out[1:] == [("emit", "frame 66"), ("frame", "f66")]


def test_a_source_that_feeds_no_edge_passes_at_once():
    p, out = pairs()
    p.emit(("monitor", "signals"), 10, "signals 10")
    p.emit(("monitor", "holds"), 10, "holds 10")
    assert out == [("emit", "signals 10"), ("emit", "holds 10")]


def test_an_abort_leaves_out_and_counts_what_has_no_partner_and_keeps_the_whole_emits():
    p, out = pairs()
    p.emit(("plant", "pose"), 10, "pose 10")
    p.fate("pose->sensor", 10, "s10")
    p.fate("pose->monitor", 10, "m10")
    p.emit(("plant", "pose"), 20, "pose 20")
    p.fate("pose->sensor", 20, "s20")  # the relay stopped before pose->monitor
    p.fate("frame", 33, "f33")  # the hub stopped before frame 33
    assert p.leave_out() == {"emits": 1, "fates": 2}
    assert out == [("emit", "pose 10"), ("pose->sensor", "s10"), ("pose->monitor", "m10")]
    assert p.leave_out() == {"emits": 0, "fates": 0}
    p.flush()
    assert len(out) == 3


def test_flush_passes_everything_that_waits():
    p, out = pairs()
    p.emit(("plant", "pose"), 10, "pose 10")
    p.fate("pose->sensor", 10, "s10")
    p.fate("frame", 33, "f33")
    p.flush()
    assert sorted(out) == sorted([("emit", "pose 10"), ("pose->sensor", "s10"),
                                  ("frame", "f33")])
    assert out.index(("emit", "pose 10")) < out.index(("pose->sensor", "s10"))
    assert p.leave_out() == {"emits": 0, "fates": 0}
