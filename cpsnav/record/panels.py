"""Panels in the style of the paper's Fig. 18-20: trajectories, series, velocities, tables.

Drawn by the run report (cpsnav.record.report).
"""

from collections.abc import Sequence

import matplotlib.patches as mpatches
import matplotlib.pyplot as plt

from cpsnav.config import Cylinder, WorldConfig
from cpsnav.geometry import footprint_polygon

Series = tuple[Sequence[float], Sequence[float]]  # (t, values)


def draw_world(ax: "plt.Axes", world: WorldConfig) -> None:
    """Obstacle footprints on a top view (x forward, y left)."""
    for obstacle in world.obstacles:
        if isinstance(obstacle, Cylinder):
            patch = mpatches.Circle(obstacle.center, obstacle.radius)
        else:
            patch = mpatches.Polygon(footprint_polygon(obstacle), closed=True)
        patch.set(facecolor="0.75", edgecolor="0.3")
        ax.add_patch(patch)


def draw_trajectories(ax: "plt.Axes", world: WorldConfig, commanded: Series, achieved: Series,
                      collisions: Sequence[tuple[float, float]] = (),
                      title: str = "(a) trajectories") -> None:
    """Obstacles, the commanded (reference) path solid and the achieved path dashed."""
    draw_world(ax, world)
    ax.plot(*commanded, "-", label="commanded (reference)")
    ax.plot(*achieved, "--", label="achieved")
    for i, (x, y) in enumerate(collisions):
        ax.plot(x, y, "rx", ms=10, label="collision" if i == 0 else None)
    ax.set(xlabel="x [m]", ylabel="y [m]", title=title, aspect="equal")
    ax.legend(fontsize=8)


def draw_series(ax: "plt.Axes", t: Sequence[float], series: Sequence[tuple[Sequence[float], str]],
                title: str, ylabel: str | None = None) -> None:
    """Several curves over one time axis, e.g. the errors (25) or the surfaces (28)."""
    for values, label in series:
        ax.plot(t, values, label=label)
    ax.set(xlabel="t [s]", ylabel=ylabel, title=title)
    ax.legend(fontsize=8)


def draw_velocity(ax: "plt.Axes", title: str, unit: str, desired: Series, commanded: Series,
                  achieved: Series) -> None:
    """Desired (guidance) and commanded (controller) as steps, achieved (plant) as a line."""
    ax.step(*desired, where="post", label="desired (guidance)")
    ax.step(*commanded, where="post", label="commanded (controller)")
    ax.plot(*achieved, label="achieved (plant)", alpha=0.8)
    ax.set(xlabel="t [s]", ylabel=unit, title=title)
    ax.legend(fontsize=8)


def draw_table(ax: "plt.Axes", header: Sequence[str], rows: Sequence[Sequence[str]],
               title: str) -> None:
    """A table of text cells, or a note when it has no rows."""
    ax.axis("off")
    ax.set_title(title)
    if not rows:
        ax.text(0.5, 0.5, "none", transform=ax.transAxes, ha="center")
        return
    table = ax.table(cellText=rows, colLabels=header, loc="upper center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.auto_set_column_width(list(range(len(header))))
