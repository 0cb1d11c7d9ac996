"""Loss-decision throughput: decide_batch for Bernoulli and Gilbert-Elliott (batch of 1e6, median
of 5 repeats, fresh model each repeat so the draws are generated, not cached) and scalar decide().

Run: .venv/bin/python benchmarks/channel_speed.py
"""

import statistics
import time

import numpy as np
from targets import target

from channel.loss import build_loss
from channel.specs import parse_loss_spec

TARGET = 1e6  # decisions per second (issue 3), batched
N_BATCH, N_SCALAR, REPEATS = 1_000_000, 50_000, 5
SPECS = {
    "bernoulli": {"kind": "bernoulli", "p": 0.1},
    "gilbert_elliott": {"kind": "gilbert_elliott", "p": 0.05, "r": 0.3, "loss_bad": 0.9,
                        "loss_good": 0.01},
}


def rate(fn, n: int) -> float:
    times = []
    for rep in range(REPEATS):
        t0 = time.perf_counter()
        fn(rep)
        times.append(time.perf_counter() - t0)
    return n / statistics.median(times)


def main() -> None:
    seqs = np.arange(N_BATCH, dtype=np.int64)
    print(f"{'model':<18}{'api':<10}{'decisions/s':>14}{'x target':>10}")
    for name, data in SPECS.items():
        spec = parse_loss_spec(data)

        def batch(rep, spec=spec):
            build_loss(spec, seed=rep, link="bench").decide_batch(seqs)

        def scalar(rep, spec=spec):
            model = build_loss(spec, seed=rep, link="bench")
            for seq in range(N_SCALAR):
                model.decide(seq, 0.0)

        b, s = rate(batch, N_BATCH), rate(scalar, N_SCALAR)
        print(f"{name:<18}{'batch':<10}{b:>14,.0f}{b / TARGET:>10.2f}")
        print(f"{name:<18}{'decide()':<10}{s:>14,.0f}{s / TARGET:>10.2f}")
        print(target(f"{name} batched decisions/s", b, ">=", TARGET, fmt=",.0f"))


if __name__ == "__main__":
    main()
