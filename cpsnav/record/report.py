"""`cpsnav report DIR`: the paper's figure panels (Fig. 18-20 style) of one recorded run.

Input: DIR/run.mcap (finished or cut short) and DIR/summary.json when there is one. Output:
PNGs in DIR/report/: (a) trajectories commanded (controller reference) and achieved (ground
truth) with the obstacles, (b) errors (25) of truth against reference at the controller
steps, (c) surfaces (28), (d) v and (e) w desired, commanded and achieved, then over the
loss holds only (shaded), as in Fig. 20: (f) e1 against the right-hand side of (56), (g)
e2 - e1 against the right-hand side of (57), (h) the margins of the three checks; (i) z1's
rate against (42)'s -w_d z1 at every plant step; (j) a table of the loss holds; plus
overview.png with every panel.
"""

from collections.abc import Callable
from pathlib import Path

import numpy as np

from cpsnav.control.smc import surfaces
from cpsnav.loss_holds import CHECKS
from cpsnav.plotting import plt, save_figure
from cpsnav.record.monitor_summary import hold_record
from cpsnav.record.panels import draw_series, draw_table, draw_trajectories, draw_velocity
from cpsnav.record.read import Recording, read_run, summary_of
from cpsnav.record.recorder import MCAP_NAME
from cpsnav.record.summary import tracking_errors

_SIGNALS = ("t", "loss", "void", "e1", "rhs56", "lhs57", "rhs57", "z1_rate", "z1_rate_42",
            *(f"margin_{c}" for c in CHECKS))


class RunData:
    """The columns of a recording the panels draw."""

    def __init__(self, rec: Recording):
        self.config = rec.config()
        self.truth = rec.table("cpsnav.Truth", "t", "x", "y", "theta", "v", "w", "t_cmd")
        self.ref = rec.table("cpsnav.Reference", "t", "x_d", "y_d", "theta_d", "v_d", "w_d")
        self.desired = rec.table("cpsnav.Desired", "t", "v_d", "w_d")
        self.cmd = rec.table("cpsnav.Command", "t", "v", "w")
        self.mon = rec.table("cpsnav.MonitorSample", *_SIGNALS)
        self.holds = sorted((hold_record(h) for h in rec.of_schema("cpsnav.LossHold")),
                            key=lambda h: h["start_s"])
        self.collisions = [(c["x"], c["y"]) for c in rec.of_schema("cpsnav.Collision")]
        tr, rf = self.truth, self.ref
        errors = tracking_errors(list(zip(tr["t"], tr["x"], tr["y"], tr["theta"], strict=True)),
                                 list(zip(rf["t"], rf["x_d"], rf["y_d"], rf["theta_d"],
                                          strict=True)))
        cols = np.array(errors, dtype=float).reshape(-1, 4).T
        self.err = dict(zip(("t", "xe", "ye", "te"), cols, strict=True))
        s = np.array([surfaces(*e[1:]) for e in errors], dtype=float).reshape(-1, 2).T
        self.s1, self.s2 = s

    def in_loss_holds(self, name: str) -> np.ndarray:
        """Column `name` of the monitor's samples, nan outside the loss holds' judged steps
        (so a line breaks between holds)."""
        m = self.mon
        keep = (m["loss"] == 1) & (m["void"] == 0)
        return np.where(keep, m[name], np.nan)


def _shade_holds(ax, data: RunData) -> None:
    for i, h in enumerate(data.holds):
        ax.axvspan(h["start_s"], h["start_s"] + h["length_s"], color="tab:orange", alpha=0.2,
                   lw=0, label="loss hold" if i == 0 else None)


def _over_holds(ax, data: RunData, series: list[tuple[str, str]], title: str) -> None:
    """Monitor columns as lines over the loss holds only, the holds shaded."""
    for name, label in series:
        ax.plot(data.mon["t"], data.in_loss_holds(name), lw=1, label=label)
    _shade_holds(ax, data)
    if not data.holds:
        ax.text(0.5, 0.5, "no loss hold", transform=ax.transAxes, ha="center")
    ax.set(xlabel="t [s]", title=title)
    ax.legend(fontsize=8)


def _margins(ax, data: RunData) -> None:
    _over_holds(ax, data, [(f"margin_{c}", c) for c in CHECKS],
                "(h) margins rhs - lhs over loss holds (< 0: failing)")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-3)


def _fmt(value, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def hold_table(holds: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the loss-hold table: per check, first failure / smallest margin."""
    header = ["t_cmd [s]", "length [s]", "watchdog", *(f"{c} fail / margin" for c in CHECKS),
              "peak |s1|, |s2|", "recovery [s]"]
    rows = []
    for h in holds:
        checks = [f"{_fmt(h['checks'][c]['first_fail_s'])} / "
                  f"{_fmt(h['checks'][c]['min_margin'], '.3g')}" for c in CHECKS]
        rows.append([_fmt(h["t_cmd_s"]), _fmt(h["length_s"]),
                     _fmt(h["watchdog_s"]) if h["watchdog_fired"] else "no", *checks,
                     f"{h['peak_abs_s1']:.3g}, {h['peak_abs_s2']:.3g}", _fmt(h["recovery_s"])])
    return header, rows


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
        "f_bound_56": lambda ax: _over_holds(
            ax, data, [("e1", r"$e_1(\Delta t)$"), ("rhs56", "rhs of (56)")],
            r"(f) bound on $e_1(\Delta t)$ over loss holds"),
        "g_bound_57": lambda ax: _over_holds(
            ax, data, [("lhs57", r"$e_2(\Delta t) - e_1(\Delta t)$"), ("rhs57", "rhs of (57)")],
            r"(g) bound on $e_2(\Delta t) - e_1(\Delta t)$ over loss holds"),
        "h_margins": lambda ax: _margins(ax, data),
        "i_z1_rate": lambda ax: draw_series(
            ax, data.mon["t"], [(data.mon["z1_rate"], r"$\dot z_1$ (26)"),
                                (data.mon["z1_rate_42"], r"$-\omega_d z_1$ (42)")],
            r"(i) $z_1$ (37): its rate against (42) on $s_1 = s_2 = 0$", "1/s"),
        "j_loss_holds": lambda ax: draw_table(ax, *hold_table(data.holds), "(j) loss holds"),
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
    fig = plt.figure(figsize=(22, 14), layout="constrained")
    grid = fig.add_gridspec(3, 4)
    cells = [grid[i // 4, i % 4] for i in range(9)] + [grid[2, 1:]]
    for cell, draw in zip(cells, panels.values(), strict=True):
        draw(fig.add_subplot(cell))
    fig.suptitle(_title(data, summary_of(run_dir), rec.complete))
    paths.append(save_figure(fig, out / "overview.png"))
    return paths
