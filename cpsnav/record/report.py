"""`cpsnav report DIR`: the paper's figure panels (Fig. 18-20 style) of one recorded run.

Input: DIR/run.mcap (finished or cut short) and DIR/summary.json when there is one. Output:
PNGs in DIR/report/: (a) trajectories commanded (controller reference) and achieved (ground
truth) with the obstacles, (b) errors (25) of truth against reference at the controller
steps, (c) surfaces (28), (d) v and (e) w desired, commanded and achieved, (f) e1 against the
right-hand side of (56), (g) e2 - e1 against the right-hand side of (57), with the holds that
lost a command shaded and failing checks marked; plus overview.png with every panel.
"""

from collections.abc import Callable
from pathlib import Path

import numpy as np

from cpsnav.control.smc import surfaces
from cpsnav.plotting import plt, save_figure
from cpsnav.record.panels import draw_series, draw_trajectories, draw_velocity
from cpsnav.record.read import Recording, read_run, summary_of
from cpsnav.record.recorder import MCAP_NAME
from cpsnav.record.summary import hold_intervals, tracking_errors


class RunData:
    """The columns of a recording the panels draw."""

    def __init__(self, rec: Recording):
        self.config = rec.config()
        self.truth = rec.table("cpsnav.Truth", "t", "x", "y", "theta", "v", "w", "t_cmd")
        self.ref = rec.table("cpsnav.Reference", "t", "x_d", "y_d", "theta_d", "v_d", "w_d")
        self.desired = rec.table("cpsnav.Desired", "t", "v_d", "w_d")
        self.cmd = rec.table("cpsnav.Command", "t", "v", "w")
        self.mon = rec.table("cpsnav.MonitorSample", "t", "e1", "rhs56", "lhs57", "rhs57",
                             "ok56", "ok57")
        self.collisions = [(c["x"], c["y"]) for c in rec.of_schema("cpsnav.Collision")]
        tr, rf = self.truth, self.ref
        errors = tracking_errors(list(zip(tr["t"], tr["x"], tr["y"], tr["theta"], strict=True)),
                                 list(zip(rf["t"], rf["x_d"], rf["y_d"], rf["theta_d"],
                                          strict=True)))
        cols = np.array(errors, dtype=float).reshape(-1, 4).T
        self.err = dict(zip(("t", "xe", "ye", "te"), cols, strict=True))
        s = np.array([surfaces(*e[1:]) for e in errors], dtype=float).reshape(-1, 2).T
        self.s1, self.s2 = s
        end = float(tr["t"][-1]) if len(tr["t"]) else 0.0
        self.holds = hold_intervals(list(zip(tr["t"], tr["t_cmd"], strict=True)), end,
                                    1.0 / self.config.controller.rate_hz)


def _shade_holds(ax, data: RunData) -> None:
    for i, (a, b) in enumerate(data.holds):
        ax.axvspan(a, b, color="tab:orange", alpha=0.2, lw=0,
                   label="hold (command lost)" if i == 0 else None)


def _bound(ax, data: RunData, lhs: str, rhs: str, ok: str, labels: tuple[str, str],
           title: str) -> None:
    m = data.mon
    ax.plot(m["t"], m[lhs], ".", ms=2, label=labels[0])
    ax.plot(m["t"], m[rhs], ".", ms=2, label=labels[1])
    bad = m[ok] == 0
    if bad.any():
        ax.plot(m["t"][bad], m[lhs][bad], "x", color="tab:red", ms=3, mew=0.6,
                label=f"violated ({int(bad.sum())} checks)")
    _shade_holds(ax, data)
    ax.set(xlabel="t [s]", title=title)
    ax.legend(fontsize=8)


def _panels(data: RunData) -> dict[str, Callable]:
    e, tr, ref, des, cmd = data.err, data.truth, data.ref, data.desired, data.cmd
    return {
        "a_trajectories": lambda ax: draw_trajectories(
            ax, data.config.world, (ref["x_d"], ref["y_d"]), (tr["x"], tr["y"]),
            data.collisions),
        "b_errors": lambda ax: draw_series(
            ax, e["t"], [(e["xe"], "$x_e$ [m]"), (e["ye"], "$y_e$ [m]"),
                         (e["te"], r"$\theta_e$ [rad]")], "(b) errors (25)"),
        "c_surfaces": lambda ax: draw_series(
            ax, e["t"], [(data.s1, "$s_1$"), (data.s2, "$s_2$")], "(c) surfaces (28)"),
        "d_linear_velocity": lambda ax: draw_velocity(
            ax, "(d) linear velocity", "m/s", (des["t"], des["v_d"]), (cmd["t"], cmd["v"]),
            (tr["t"], tr["v"])),
        "e_angular_velocity": lambda ax: draw_velocity(
            ax, "(e) angular velocity", "rad/s", (des["t"], des["w_d"]), (cmd["t"], cmd["w"]),
            (tr["t"], tr["w"])),
        "f_bound_56": lambda ax: _bound(
            ax, data, "e1", "rhs56", "ok56",
            (r"$e_1(\Delta t)$", "rhs of (56)"), r"(f) bound on $e_1(\Delta t)$"),
        "g_bound_57": lambda ax: _bound(
            ax, data, "lhs57", "rhs57", "ok57",
            (r"$e_2(\Delta t) - e_1(\Delta t)$", "rhs of (57)"),
            r"(g) bound on $e_2(\Delta t) - e_1(\Delta t)$"),
    }


def _title(data: RunData, summary: dict | None, complete: bool) -> str:
    cfg = data.config
    text = f"{cfg.name}: seed {cfg.run.seed}"
    if summary:
        text += (f", {summary.get('transport')} {summary.get('mode')}, {summary.get('status')}, "
                 f"hash {str(summary.get('content_hash'))[:12]}")
    if not complete:
        text += " (recording cut short)"
    return text


def write_report(run_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the panels of the run in `run_dir` (default out_dir: run_dir/report); return
    the PNG paths, overview last."""
    run_dir = Path(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir / "report"
    rec = read_run(run_dir / MCAP_NAME)
    data = RunData(rec)
    panels = _panels(data)
    paths = []
    for name, draw in panels.items():
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        draw(ax)
        paths.append(save_figure(fig, out / f"{name}.png"))
    fig, axes = plt.subplots(2, 4, figsize=(22, 9), layout="constrained")
    for ax, draw in zip(axes.flat, panels.values(), strict=False):
        draw(ax)
    axes.flat[-1].axis("off")
    fig.suptitle(_title(data, summary_of(run_dir), rec.complete))
    paths.append(save_figure(fig, out / "overview.png"))
    return paths
