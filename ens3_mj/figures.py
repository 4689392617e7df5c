"""The counterparts of the paper's figures, drawn with matplotlib from run directories.

Used by `ens3_mj.reproduce` (PNG files under docs/) and by the notebooks in notebooks/.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import TaskSpec
from .layout import ArenaLayout, Cylinder, as_layout
from .rundir import HISTORY, RunDir


def read_history(run_dir: str | Path, name: str = HISTORY) -> dict[str, np.ndarray]:
    """history.csv (or another CSV of the run, e.g. timing.csv) as columns of floats."""
    return RunDir(run_dir).columns(name)


def _plt():
    import matplotlib.pyplot as plt  # headless: matplotlib falls back to Agg by itself

    return plt


def draw_arena(ax, arena: ArenaLayout | dict) -> None:
    """Walls, obstacles and lamps of an arena (a layout or a config's `arena`), from above (m)."""
    import matplotlib.patches as mp

    lay = as_layout(arena)
    half = lay.half
    ax.add_patch(mp.Rectangle((-half, -half), 2 * half, 2 * half, fill=False, lw=2,
                              color="saddlebrown"))
    for ob in lay.obstacles:
        if isinstance(ob, Cylinder):
            ax.add_patch(mp.Circle(ob.pos, ob.radius, color="tan"))
        else:
            ax.add_patch(mp.Polygon(ob.outline(), closed=True, color="tan"))
    for lamp in lay.lamps:
        ax.plot(*lamp.pos, marker="*", ms=18, color="gold", mec="darkorange")
    if lay.lamp_motion is not None:
        ax.add_patch(mp.Circle((0, 0), lay.lamp_motion.radius, fill=False, ls=":",
                               color="darkorange"))
    ax.set_xlim(-half - 0.03, half + 0.03)
    ax.set_ylim(-half - 0.03, half + 0.03)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def fig_performance(run_dirs: list[str | Path], title: str, path: str | Path | None = None,
                    max_fitness: float | None = None):
    """Fig. 1: best performance per generation, with network size below."""
    plt = _plt()
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 6), sharex=True,
                               gridspec_kw={"height_ratios": [2, 1]})
    for rd in run_dirs:
        h = read_history(rd)
        label = Path(rd).name
        a.plot(h["generation"], h["best_task_fitness"], lw=1, label=label)
        b.plot(h["generation"], h["best_hidden"] + h["best_synapses"], lw=1, label=label)
    if max_fitness:
        a.axhline(max_fitness, color="grey", ls=":", lw=1)
    a.set(ylabel="best fitness", title=title)
    b.set(xlabel="generation", ylabel="hidden + synapses\nof the best")
    a.legend(fontsize=7)
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=110)
        plt.close(fig)  # saved: do not keep it open (pyplot holds every figure)
    return fig


def fig_paths(spec: TaskSpec, paths: list[np.ndarray], title: str,
              path: str | Path | None = None, ax=None):
    """Figs. 3 and 5: robot paths (x, y) in the arena, starts marked."""
    plt = _plt()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5, 5))
    draw_arena(ax, spec.layout)
    for p in paths:
        p = np.asarray(p)
        ax.plot(p[:, 0], p[:, 1], lw=0.8)
        ax.plot(p[0, 0], p[0, 1], "ko", ms=3)
    ax.set_title(title, fontsize=10)
    if fig is not None and path:
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    return fig or ax.figure


def fig_network(genome, title: str, path: str | Path | None = None, ax=None):
    """Figs. 2 and 4: the network with inputs around the robot body by sensor position."""
    from matplotlib.patches import FancyArrowPatch

    from .netdraw import body_outline, draw

    plt = _plt()
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6, 6))
    d = draw(genome)
    body = body_outline()
    ax.plot(body[:, 0], body[:, 1], color="lightgrey", lw=6, zorder=0)
    rgb = lambda c: tuple(v / 255 for v in c)  # noqa: E731
    for e in d.edges:
        pts = np.asarray(e.points)
        if e.is_self_loop:
            ax.plot(pts[:, 0], pts[:, 1], color=rgb(e.color), lw=max(e.width, 0.5))
        else:
            ax.add_patch(FancyArrowPatch(tuple(pts[0]), tuple(pts[-1]), arrowstyle="-|>",
                                         mutation_scale=10, color=rgb(e.color),
                                         lw=max(e.width, 0.5)))
        ax.annotate(f"{e.weight:.1f}", e.label_pos, fontsize=6, color=rgb(e.color))
    for n in d.nodes:
        filled = n.kind in ("proximity", "light", "input")
        ax.scatter([n.x], [n.y], s=160, color=rgb(n.color) if filled else "white",
                   edgecolors=rgb(n.color), linewidths=2, zorder=3)
        ax.annotate(n.label, (n.x, n.y), fontsize=6, ha="center", va="center", zorder=4,
                    color="white" if filled else "black")
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"{title}\n{genome.n_hidden} hidden, {genome.n_synapses} synapses",
                 fontsize=10)
    if fig is not None and path:
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    return fig or ax.figure


def fig_study(rows: dict[str, dict[int, dict]], metrics: list[tuple[str, str]],
              path: str | Path | None = None):
    """The factor study: one panel per metric, one column per cell; each seed a dot, the
    median over seeds a bar with its bootstrap 90 % interval."""
    from .stats import bootstrap_median

    plt = _plt()
    shown = [(k, h) for k, h in metrics if any(k in r for c in rows.values() for r in c.values())]
    ncol = 3
    nrow = max(1, -(-len(shown) // ncol))
    cells = list(rows)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 2.6 * nrow), squeeze=False)
    for ax, (key, head) in zip(axes.ravel(), shown, strict=False):
        for x, cell in enumerate(cells):
            vals = [float(r[key]) for r in rows[cell].values() if key in r]
            vals = [v for v in vals if v == v]
            if not vals:
                continue
            ax.plot([x] * len(vals), vals, "o", ms=3, color="grey", alpha=0.7)
            med, lo, hi = bootstrap_median(vals)
            ax.errorbar([x], [med], yerr=[[med - lo], [hi - med]], fmt="s", ms=5,
                        color="C0", capsize=3)
        ax.set_title(head, fontsize=9)
        ax.set_xticks(range(len(cells)))
        ax.set_xlim(-0.5, len(cells) - 0.5)
        ax.set_xticklabels(cells, rotation=60, ha="right", fontsize=7)
    for ax in axes.ravel()[len(shown):]:
        ax.axis("off")
    fig.tight_layout()
    if path:
        fig.savefig(path, dpi=110)
        plt.close(fig)  # saved: do not keep it open (pyplot holds every figure)
    return fig
