"""Measurements for summaries and benchmarks: p50, p99, mean and max of samples in ns; a
process's CPU time and peak resident memory."""

import resource

import numpy as np


def summarize_ns(samples_ns) -> dict:
    """{n, p50_ms, p99_ms, mean_ms, max_ms} of nanosecond samples (None figures when empty)."""
    a = np.asarray(samples_ns, dtype=float) / 1e6
    if a.size == 0:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "mean_ms": None, "max_ms": None}
    return {
        "n": int(a.size),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "mean_ms": float(a.mean()),
        "max_ms": float(a.max()),
    }


def cpu_s() -> float:
    """This process's CPU seconds so far (user + system, every thread)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def peak_rss_mb() -> float:
    """This process's peak resident memory (MiB): VmHWM of /proc/self/status, which starts
    afresh at exec (ru_maxrss does not: a child started by a big launcher reports the
    launcher's peak); ru_maxrss where /proc is missing."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def process_usage(cpu_since_s: float = 0.0) -> dict:
    """{cpu_s, max_rss_mb} of this process: CPU seconds since `cpu_since_s` (a cpu_s()
    value; 0: since it started) and its peak resident memory so far (MiB)."""
    return {"cpu_s": cpu_s() - cpu_since_s, "max_rss_mb": peak_rss_mb()}
