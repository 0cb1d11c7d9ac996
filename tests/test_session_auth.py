"""Only the run's own processes are on its bus: a session that connects to a real run's
endpoint without the run's credentials, or with wrong ones, hears nothing of the run (no
sample, no liveliness token) and reaches no one (its puts change nothing: the run's content
hash is that of the same run in process). The credentials are a 0600 file in a private
folder, named in the agents' environment (never their command line), removed after the run.
"""

import json
import stat
import time
from contextlib import ExitStack
from pathlib import Path

import zenoh
from run_bus import CONFIG, end_run, flag, run_agent, start_run

import cpsnav
from cpsnav.runtime import wire
from cpsnav.zenoh_session import AUTH_ENV, TokenWatch, open_session, run_credentials

RUN_S = 60.0  # several s of wall time: the outsiders try while the run goes on


MARK = b"outsider"
_FORGED = wire.BatchHeader(10**15, 0, [], []).pack()


def _attack(session: zenoh.Session, prefix: str) -> list[str]:
    """Forge what would stop the plant and fake its progress; the keys put on."""
    puts = [(wire.in_key(prefix, "plant", "stop"), wire.StopHeader().pack()),
            (wire.out_key(prefix, "plant", "batch"), _FORGED),
            (wire.out_key(prefix, "plant", "bulk"), _FORGED)]
    for key, header in puts:
        session.put(key, MARK, attachment=header)
    return [key for key, _ in puts]


def _listen(session: zenoh.Session) -> tuple[list[tuple[str, bytes]], zenoh.Subscriber]:
    """Everything `session` hears on `**`: (key, payload), and the subscriber."""
    heard: list[tuple[str, bytes]] = []
    sub = session.declare_subscriber(
        "**", lambda s: heard.append((str(s.key_expr), s.payload.to_bytes())))
    return heard, sub


def _outsiders(stack: ExitStack, connect: str) -> list[zenoh.Session]:
    """Two sessions on the run's endpoint: without credentials, with wrong ones."""
    wrong = stack.enter_context(run_credentials())
    return [stack.enter_context(open_session(connect=[connect], auth=auth))
            for auth in (None, wrong)]


def _assert_private(auth: Path, argv: list[str]) -> None:
    """The credentials file is the user's alone and the command line does not hold it."""
    assert stat.S_IMODE(auth.stat().st_mode) == 0o600
    assert stat.S_IMODE(auth.parent.stat().st_mode) == 0o700
    password = auth.read_text().strip().partition(":")[2]
    assert len(password) == 64 and not any(password in a for a in argv)


def test_outsiders_neither_hear_nor_reach_the_run(tmp_path):
    out = tmp_path / "run"
    proc = start_run(out, RUN_S)
    try:
        argv, env = run_agent(out)
        auth, prefix = Path(env[AUTH_ENV]), flag(argv, "--prefix")
        assert len(prefix.removeprefix("cpsnav/")) == 32
        _assert_private(auth, argv)
        with ExitStack() as stack:
            sessions = _outsiders(stack, flag(argv, "--connect"))
            watches = [TokenWatch(s, "**") for s in sessions]
            listens = [_listen(s) for s in sessions]
            puts = [_attack(s, prefix) for s in sessions]
            time.sleep(2.0)  # an insider hears the run by now (gossip links it to all)
            assert proc.poll() is None, "the run ended before the outsiders tried"
            # each hears its own puts (delivered locally) and nothing else
            for (heard, _), own in zip(listens, puts, strict=True):
                assert sorted(heard) == sorted((key, MARK) for key in own)
            assert [s.info.peers_zid() for s in sessions] == [[], []]
            assert [w.alive for w in watches] == [set(), set()]
        proc.wait(120)
    finally:
        end_run(proc)
    assert not auth.exists()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed", summary["error"]
    assert summary["malformed_dropped"] == {}
    inproc = cpsnav.run(cpsnav.load_scenario(CONFIG), tmp_path / "inproc", transport="inproc",
                        duration=RUN_S)
    assert summary["content_hash"] == inproc.content_hash
