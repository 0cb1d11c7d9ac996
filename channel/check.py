"""`cpsnav channel check`: realize a loss model and compare with its theory.

Inputs: a spec, n messages (seq 0..n-1, sent at seq / rate_hz), seed, link name. Outputs: the
realized summary (`channel.stats.summarize`) with the model's theory and `parameters` (ours: both
forms of a Gilbert-Elliott spec, a burst's drawn start), the burst-length histogram against the
theoretical distribution where the model gives one, a text table and a PNG.
"""

import math

import numpy as np

from channel import stats
from channel.loss import LossModel, build_loss
from channel.loss.scripted import Burst
from channel.loss.timed import TimedGilbertElliott
from channel.specs import LossSpec, TwoForms
from channel.specs import TimedGilbertElliott as TimedSpec
from cpsnav.errors import ConfigError

KMAX = 15  # histogram rows shown; longer bursts are pooled
MAX_N = 10_000_000  # messages a check decides (80 MB of draws)
MAX_SWITCHES = 10_000_000  # sojourns a timed model may draw for a check


def theory_model(model: LossModel, rate_hz: float) -> LossModel:
    """The model whose theory applies at the send rate (timed GE sampled periodically)."""
    if isinstance(model, TimedGilbertElliott):
        return build_loss(model.sampled(rate_hz), seed=0, link="theory")
    return model


def given_or(spec: TwoForms, name: str, theory: float | None) -> float | None:
    """The spec's `name` if it was given, else the model's value."""
    value = getattr(spec, name)
    return theory if value is None else value


def parameters(spec: LossSpec, model: LossModel, sent_s: list[float]) -> dict | None:
    """Both forms of a Gilbert-Elliott spec, the one not given from the model's theory (for
    the timed kind: its long-run loss and mean bad sojourn); a burst's window with the drawn
    start and the span of the check's send times; None for other models."""
    if isinstance(spec, TwoForms):
        timed = isinstance(model, TimedGilbertElliott)
        theory = (model.loss_rate, model.mean_bad_s if timed else model.mean_burst)
        natives = {n: getattr(spec, n) for n in spec.NATIVE}
        rates = {n: given_or(spec, n, t) for n, t in zip(spec.RATE, theory, strict=True)}
        return {**natives, **rates, "given": list(spec.given_form)}
    if isinstance(model, Burst):
        return {"length_s": model.length_s, "window": list(model.window),
                "start_s": model.start_s, "end_s": model.end_s, "sent_s": sent_s}
    return None


def check_switches(spec: LossSpec, span_s: float) -> None:
    """A timed model over `span_s` must draw at most MAX_SWITCHES sojourns (else it would
    run for hours); ConfigError saying how many it would draw."""
    if isinstance(spec, TimedSpec) and (switches := spec.switches(span_s)) > MAX_SWITCHES:
        raise ConfigError(f"--n / --rate-hz span {span_s:.3g} s, about {switches:.3g} state "
                          f"switches of {spec.kind} (at most {MAX_SWITCHES:.0e}): raise "
                          f"--rate-hz or lower --n")


def run_check(spec: LossSpec, n: int, seed: int, rate_hz: float = 30.0, link: str = "check"):
    """Decide seq 0..n-1 and return (summary dict with "theory", histogram rows)."""
    if not 1 <= n <= MAX_N:
        raise ConfigError(f"--n must be in [1, {MAX_N}], got {n}")
    if seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {seed}")
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ConfigError(f"--rate-hz must be a finite number > 0, got {rate_hz}")
    check_switches(spec, (n - 1) / rate_hz)
    model = build_loss(spec, seed, link)
    seqs = np.arange(n, dtype=np.int64)
    lost, _ = model.decide_batch(seqs, seqs / rate_hz)
    summary = stats.summarize(lost)
    theory = theory_model(model, rate_hz)
    summary["theory"] = {"loss_rate": theory.loss_rate, "mean_burst": theory.mean_burst}
    summary["parameters"] = parameters(spec, model, [0.0, (n - 1) / rate_hz])
    bursts = stats.burst_lengths(lost)
    kmax = max(1, min(KMAX, summary["max_burst"]))
    counts = stats.histogram(bursts, kmax)
    pmf = theory.burst_pmf(kmax)
    rows = {
        "k": np.arange(1, kmax + 1),
        "count": counts,
        "fraction": counts / max(1, bursts.size),
        "theory": pmf,
        "longer": int(np.sum(bursts > kmax)),
        "bursts": int(bursts.size),
    }
    return summary, rows


def _fmt(x, digits: int = 5) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _fmt_value(x) -> str:
    if isinstance(x, list):
        return "[" + ", ".join(_fmt_value(v) for v in x) + "]"
    return x if isinstance(x, str) else _fmt(x)


def format_parameters(params: dict | None) -> list[str]:
    """The `parameters` lines of the report (none for models without them)."""
    if params is None:
        return []
    shown = "  ".join(f"{k} {_fmt_value(v)}" for k, v in params.items() if k != "given")
    if "given" in params:
        return [f"parameters  {shown}  (given: {', '.join(params['given'])})"]
    return [
        f"parameters  {shown}",
        "(burst: start drawn once from the seed and the link; the figures are for the n sends "
        "at seq / rate-hz over sent_s; no long-run theory)",
    ]


def format_report(spec: LossSpec, seed: int, summary: dict, rows: dict) -> str:
    th = summary["theory"]
    lines = [
        f"model {spec.model_dump_json()}  seed {seed}  n {summary['n']}",
        *format_parameters(summary["parameters"]),
        f"{'':<12}{'realized':>12}{'theory':>12}",
        f"{'loss rate':<12}{_fmt(summary['loss_rate']):>12}{_fmt(th['loss_rate']):>12}",
        f"{'mean burst':<12}{_fmt(summary['mean_burst']):>12}{_fmt(th['mean_burst']):>12}",
        f"{'lost':<12}{summary['lost']:>12}",
        f"{'max burst':<12}{summary['max_burst']:>12}",
        "",
        f"{'burst len':<12}{'count':>10}{'fraction':>12}{'theory':>12}",
    ]
    pmf = rows["theory"]
    for i, k in enumerate(rows["k"]):
        theory = "-" if pmf is None else f"{pmf[i]:.4f}"
        lines.append(f"{k:<12}{rows['count'][i]:>10}{rows['fraction'][i]:>12.4f}{theory:>12}")
    if rows["longer"]:
        lines.append(f"{'> ' + str(len(rows['k'])):<12}{rows['longer']:>10}")
    if pmf is None:
        lines.append("(no theoretical burst-length distribution for this model)")
    return "\n".join(lines)


def plot_histogram(spec: LossSpec, rows: dict, path) -> None:
    """PNG: realized burst-length fractions against the theoretical distribution."""
    import matplotlib.pyplot as plt

    from cpsnav.plotting import save_figure

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(rows["k"], rows["fraction"], color="0.6", label=f"realized ({rows['bursts']} bursts)")
    if rows["theory"] is not None:
        ax.plot(rows["k"], rows["theory"], "o-", color="C3", label="theory")
    else:
        ax.plot([], [], " ", label="no theoretical distribution for this model")
    ax.set_xlabel("burst length (packets)")
    ax.set_ylabel("fraction of bursts")
    ax.set_title(spec.kind)
    ax.legend()
    save_figure(fig, path)
