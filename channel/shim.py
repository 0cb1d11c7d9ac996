"""The channel shim: a Zenoh node that relays each link's messages through its `Link`.

`python -m channel.shim --config FILE [--seed N] [--records FILE] [--auth FILE]
[--log-level LEVEL]`

For every configured link the shim subscribes to `source` and republishes each payload
unchanged (with its encoding, attachment and timestamp) on `destination`, at the delivery
time the link decides, or not at all. Time and numbering:
- t_send is, by default, the shim's monotonic clock relative to the shim's start, in
  seconds; a `send_time(sample, now)` callback replaces it (cpsnav.runtime.realtime uses
  the emit's step time);
- seq is the shim's own per-link arrival counter: messages of one publisher reach one
  subscriber in order (DESIGN.md), so it equals the publisher's numbering.

Deliveries with no delay go out from the subscriber callback; delayed ones wait in a heap
served by one scheduler thread. FIFO holds per link: a message is published directly only
when none of its link is pending, and the heap orders by (t_deliver, arrival order).

Readiness: a liveliness token `<prefix>/ready/<name>` is declared once every subscriber and
publisher is. Every FateRecord goes to the `on_fate(link, record)` callback when one is
given, and with `publish_fates` out as JSON on `<prefix>/fates/<link>`. A message that
cannot be handled (e.g. a DELETE sample) is counted and dropped, never fatal. SIGINT and
SIGTERM close the session cleanly; the exit prints one JSON line with per-link counters;
pending deliveries are abandoned (and counted). With `--auth FILE` (default: the file named
by CPSNAV_ZENOH_AUTH) the shim's session presents and demands those Zenoh usrpwd credentials
(cpsnav.zenoh_session.run_credentials), so it links only with the sessions that have them.
"""

import argparse
import heapq
import itertools
import json
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from channel.config import LinkConfig, ShimConfig, load_shim_config, parse_shim_config
from channel.link import Link
from channel.records import FateRecord, LinkCounters
from cpsnav.atomic import write_bytes_atomic
from cpsnav.errors import ConfigError, MessageError
from cpsnav.zenoh_session import env_credentials, open_session

log = logging.getLogger("channel.shim")
_WARN_EVERY_S = 1.0


@dataclass(eq=False)
class _Route:
    """One link's runtime: its decisions, publisher and FIFO bookkeeping."""

    config: LinkConfig
    link: Link
    publisher: zenoh.Publisher
    fates: zenoh.Publisher | None
    lock: threading.Lock = field(default_factory=threading.Lock)
    pending: int = 0
    counters: LinkCounters = field(default_factory=LinkCounters)


class Shim:
    """Relays samples on a session according to a ShimConfig. `start()`, then `stop()`."""

    def __init__(self, config: ShimConfig, session: zenoh.Session, keep_records: bool = False,
                 on_fate: Callable[[str, FateRecord], None] | None = None,
                 send_time: Callable[[zenoh.Sample, float], float] | None = None,
                 t0: float | None = None):
        """`on_fate(link, record)` gets every decision; `send_time(sample, now)` replaces
        the arrival time as t_send; `t0` (monotonic s) is the clock's origin (now)."""
        self.config = config
        self.session = session
        self.records: list[FateRecord] | None = [] if keep_records else None
        self._on_fate = on_fate
        self._send_time = send_time
        self.malformed = 0
        self._t0 = time.monotonic() if t0 is None else t0
        self._routes: list[_Route] = []
        self._subscribers: list[zenoh.Subscriber] = []
        self._token: zenoh.LivelinessToken | None = None
        self._heap: list[tuple[float, int, _Route, zenoh.Sample]] = []
        self._order = itertools.count()
        self._cond = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(target=self._schedule, name="shim-scheduler", daemon=True)
        self._last_warning = -_WARN_EVERY_S

    def now(self) -> float:
        """Seconds since the shim started (its t_send clock)."""
        return time.monotonic() - self._t0

    def start(self) -> None:
        c = self.config
        for lc in c.links:
            fates = (
                self.session.declare_publisher(c.fates_key(lc.name)) if c.publish_fates else None
            )
            route = _Route(
                lc, Link(lc.name, lc, c.seed), self.session.declare_publisher(lc.destination),
                fates
            )
            self._routes.append(route)
        self._thread.start()
        for route in self._routes:
            callback = self._callback(route)
            self._subscribers.append(self.session.declare_subscriber(route.config.source, callback))
        self._token = self.session.liveliness().declare_token(c.ready_key)
        log.info("ready: %d link(s), token %s", len(self._routes), c.ready_key)

    def stop(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        with self._cond:
            self._stopping = True
            self._cond.notify()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def summary(self) -> dict:
        return {
            "links": {r.config.name: r.counters.to_dict() for r in self._routes},
            "malformed": self.malformed,
            "abandoned": len(self._heap),
        }

    def _callback(self, route: _Route):
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                self._on_sample(route, sample)
            except Exception as e:  # never let one message kill the relay
                self._malformed(route, e)

        return on_sample

    def _on_sample(self, route: _Route, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            raise MessageError(f"unexpected {sample.kind} sample")
        with route.lock:
            t = self.now()
            t_send = t if self._send_time is None else self._send_time(sample, t)
            record = route.link.send(t_send)
            if record.fate == "delivered":
                if route.pending == 0 and record.t_deliver <= t:
                    self._publish(route, sample)  # the latency-critical path: publish first
                else:
                    route.pending += 1
                    with self._cond:
                        item = (record.t_deliver, next(self._order), route, sample)
                        heapq.heappush(self._heap, item)
                        self._cond.notify()
            self._account(route, record)

    def _account(self, route: _Route, record: FateRecord) -> None:
        route.counters.add(record)
        if self.records is not None:
            self.records.append(record)
        if self._on_fate is not None:
            self._on_fate(route.config.name, record)
        if route.fates is not None:
            route.fates.put(json.dumps(record.to_dict()))
        if log.isEnabledFor(logging.DEBUG):
            log.debug("fate %s", record.to_dict())

    def _publish(self, route: _Route, sample: zenoh.Sample) -> None:
        route.publisher.put(
            sample.payload,
            encoding=sample.encoding,
            attachment=sample.attachment,
            timestamp=sample.timestamp,
        )

    def _malformed(self, route: _Route, error: Exception) -> None:
        self.malformed += 1
        now = self.now()
        if now - self._last_warning >= _WARN_EVERY_S:  # rate-limited
            self._last_warning = now
            log.warning(
                "link %s: dropped a message (%d so far): %s",
                route.config.name,
                self.malformed,
                error,
            )

    def _schedule(self) -> None:
        while True:
            with self._cond:
                while not self._stopping and not self._heap:
                    self._cond.wait()
                if self._stopping:
                    return
                due, _, route, sample = self._heap[0]
                wait = due - self.now()
                if wait > 0:
                    self._cond.wait(wait)
                    continue
                heapq.heappop(self._heap)
            with route.lock:
                try:
                    self._publish(route, sample)
                except Exception as e:
                    self._malformed(route, e)
                route.pending -= 1


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m channel.shim", description=__doc__.split("\n")[0])
    p.add_argument("--config", required=True, help="shim config (YAML or JSON)")
    p.add_argument("--seed", type=int, help="override the config's seed")
    p.add_argument("--records", help="write every FateRecord here (JSON lines) at exit")
    p.add_argument("--auth", help="Zenoh usrpwd credentials file (one line user:password, "
                   "mode 0600) the session presents and demands (default: $CPSNAV_ZENOH_AUTH)")
    p.add_argument("--log-level", default="INFO", help="logging level (DEBUG logs every fate)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(),
        stream=sys.stderr,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
    )
    try:
        config = load_shim_config(args.config)
        if args.seed is not None:
            config = parse_shim_config({**config.model_dump(), "seed": args.seed}, args.config)
    except ConfigError as e:
        print(f"channel.shim: config error:\n{e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    auth = Path(args.auth) if args.auth else env_credentials()
    if auth is not None and not auth.is_file():
        print(f"channel.shim: --auth {auth}: no such file", file=sys.stderr)
        return 2
    with open_session(config.zenoh.listen, config.zenoh.connect, auth) as session:
        shim = Shim(config, session, keep_records=args.records is not None)
        try:
            shim.start()
            while not stop.wait(0.2):
                pass
        finally:
            shim.stop()
    if args.records:
        lines = "".join(json.dumps(r.to_dict()) + "\n" for r in shim.records)
        write_bytes_atomic(args.records, lines.encode())
    print(json.dumps(shim.summary()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
