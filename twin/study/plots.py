"""Study plots: figures against a parameter with bands, success-rate heatmaps.

Matplotlib is imported lazily (Agg backend), so the study itself runs without a display.
Bands are the 10–90 % range over a point's completed runs; the success rate is drawn with
its Wilson 95 % interval (:mod:`twin.study.stats`). Every run is also drawn as a dot, so
a band made of three seeds is not mistaken for a distribution.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin.study.runmetrics import METRICS
from twin.study.spec import Spec
from twin.study.tables import Table

DEFAULT_METRICS: tuple[str, ...] = ("rms_roll_deg", "rms_pitch_deg", "peak_torque_rw_nm",
                                    "energy_j")

_UNITS = re.compile(r"\[([^\]]+)\]")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(metric: str) -> str:
    unit = _UNITS.search(METRICS.get(metric, ""))
    base = metric.rsplit("_", 1)[0] if unit else metric
    return f"{base.replace('_', ' ')} [{unit.group(1)}]" if unit else metric.replace("_", " ")


def _positions(values: Sequence[Any]) -> tuple[np.ndarray, list[str] | None]:
    """Numeric x positions, and tick labels when the values are not numbers."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), None
    order = list(dict.fromkeys(str(v) for v in values))
    return np.asarray([order.index(str(v)) for v in values], dtype=float), order


def plot_sweep(spec: Spec, table: Table, summary: Table, x: str, path: Path, *,
               metrics: Sequence[str] = DEFAULT_METRICS, group: str | None = None) -> Path:
    """Success rate and ``metrics`` against ``x`` (one line per value of ``group``),
    written to ``path``."""
    fig = sweep_figure(spec, table, summary, x, metrics=metrics, group=group)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def sweep_figure(spec: Spec, table: Table, summary: Table, x: str, *,
                 metrics: Sequence[str] = DEFAULT_METRICS, group: str | None = None) -> Any:
    """The figure of :func:`plot_sweep` (a matplotlib Figure), not yet written."""
    plt = _pyplot()
    panels = ["success_rate", *metrics]
    ncols = 2 if len(panels) > 2 else len(panels)
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.4 * nrows), squeeze=False)
    groups = list(dict.fromkeys(summary[group])) if group else [None]
    sx_all, ticks = _positions(summary[x])
    rx_all, _ = _positions(table[x]) if ticks is None else (
        np.asarray([ticks.index(str(v)) for v in table[x]], dtype=float), ticks)
    ok = np.asarray(table["status"]) == "ok"
    for gi, g in enumerate(groups):
        color = f"C{gi % 10}"
        name = None if g is None else f"{group} = {g:.4g}" if isinstance(g, float) else \
            f"{group} = {g}"
        sel = np.ones(len(sx_all), bool) if g is None else np.asarray(summary[group]) == g
        rsel = ok & (np.ones(len(rx_all), bool) if g is None else np.asarray(table[group]) == g)
        order = np.argsort(sx_all[sel], kind="stable")
        sx = sx_all[sel][order]
        for ax, panel in zip(axes.flat, panels, strict=False):
            if panel == "success_rate":
                y = np.asarray(summary["success_rate"], float)[sel][order]
                lo = np.asarray(summary["success_ci_low"], float)[sel][order]
                hi = np.asarray(summary["success_ci_high"], float)[sel][order]
                ax.set_ylim(-0.05, 1.05)
                ax.set_ylabel("balanced fraction (Wilson 95 %)")
            else:
                y = np.asarray(summary[f"{panel}_median"], float)[sel][order]
                lo = np.asarray(summary[f"{panel}_p10"], float)[sel][order]
                hi = np.asarray(summary[f"{panel}_p90"], float)[sel][order]
                ax.plot(rx_all[rsel], np.asarray(table[panel], float)[rsel], ".",
                        color=color, alpha=0.35, ms=4)
                ax.set_ylabel(_label(panel) + " (median, 10–90 %)")
            ax.plot(sx, y, "-o", color=color, ms=3, label=name)
            ax.fill_between(sx, lo, hi, color=color, alpha=0.2, lw=0)
    for ax in axes.flat[: len(panels)]:
        ax.set_xlabel(x)
        ax.grid(True, alpha=0.3)
        if ticks is not None:
            ax.set_xticks(range(len(ticks)), ticks, rotation=45, ha="right", fontsize=7)
    for ax, panel in zip(axes.flat, panels, strict=False):
        if panel != "success_rate" and not _has_value(table, panel):
            _say_no_value(ax, panel)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    if group:
        axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{spec.name}: {len(spec.points)} points x {len(spec.seeds)} seeds, "
                 f"{spec.settings['seconds']:g} s runs", fontsize=10)
    fig.tight_layout()
    return fig


def _has_value(table: Table, metric: str) -> bool:
    return bool(np.isfinite(np.asarray(table[metric], float)).any())


def _say_no_value(ax: Any, metric: str) -> None:
    """An empty panel says why it is empty (a time to fall where no run fell)."""
    ax.cla()
    ax.set_axis_off()
    ax.text(0.5, 0.5, f"{_label(metric)}:\nno run has a value\n({METRICS.get(metric, '')})",
            ha="center", va="center", wrap=True, fontsize=8, transform=ax.transAxes)


def plot_heatmap(spec: Spec, summary: Table, x: str, y: str, path: Path,
                 metric: str | None = None) -> Path:
    """Success rate over a two-parameter grid (cell text: balanced / completed runs).

    With ``metric``, the cells are that figure's median over the point's completed runs
    instead (grey where it is NaN, e.g. a steady-state figure of a point that always fell),
    with the success count under the value.
    """
    plt = _pyplot()
    from matplotlib.patheffects import withStroke

    xs = list(dict.fromkeys(summary[x]))
    ys = list(dict.fromkeys(summary[y]))
    grid = np.full((len(ys), len(xs)), np.nan)
    text = {}
    for i in range(len(summary["point_id"])):
        r, c = ys.index(summary[y][i]), xs.index(summary[x][i])
        count = f"{summary['n_balanced'][i]}/{summary['n_runs'][i] - summary['n_failed'][i]}"
        if metric is None:
            grid[r, c] = summary["success_rate"][i]
            text[r, c] = count
        else:
            grid[r, c] = float(summary[f"{metric}_median"][i])
            value = "–" if np.isnan(grid[r, c]) else f"{grid[r, c]:.3g}"
            text[r, c] = f"{value}\n{count}"
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(xs) + (0.6 if metric else 0.0),
                                    1.2 + 0.6 * len(ys)))
    if metric is None:
        im = ax.imshow(grid, origin="lower", aspect="auto", vmin=0, vmax=1, cmap="RdYlGn")
    else:
        ax.set_facecolor("0.85")  # NaN cells (no figure: every run fell) stay grey
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    for (r, c), s in text.items():
        light = metric is not None and not np.isnan(grid[r, c])
        ax.text(c, r, s, ha="center", va="center", fontsize=7,
                color="white" if light else "black",
                path_effects=[withStroke(linewidth=1.5, foreground="black")] if light else None)
    ax.set_xticks(range(len(xs)), [_fmt(v) for v in xs], rotation=45, ha="right", fontsize=7)
    ax.set_yticks(range(len(ys)), [_fmt(v) for v in ys], fontsize=7)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    if metric is None:
        fig.colorbar(im, ax=ax, label="balanced fraction")
        title = f"{spec.name}: success rate ({len(spec.seeds)} seeds per cell)"
    else:
        fig.colorbar(im, ax=ax, label=_label(metric) + " (median)")
        title = f"{spec.name}: median {metric}\n({len(spec.seeds)} seeds per cell; balanced/runs)"
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_scatter(spec: Spec, table: Table, x: str, path: Path,
                 metrics: Sequence[str] = DEFAULT_METRICS) -> Path:
    """Each run's figures against a randomly drawn parameter, balanced vs fell."""
    plt = _pyplot()
    ncols = 2
    nrows = -(-len(metrics) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(10.4, 3.4 * nrows), squeeze=False)
    ok = np.asarray(table["status"]) == "ok"
    bal = np.asarray(table["balanced"], float) == 1.0
    xv = np.asarray(table[x], float)
    for ax, m in zip(axes.flat, metrics, strict=False):
        y = np.asarray(table[m], float)
        ax.plot(xv[ok & bal], y[ok & bal], ".", color="C2", label="balanced")
        ax.plot(xv[ok & ~bal], y[ok & ~bal], "x", color="C3", label="fell")
        ax.set_xlabel(x)
        ax.set_ylabel(_label(m))
        ax.grid(True, alpha=0.3)
    for ax in axes.flat[len(metrics):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{spec.name}: {len(table['run_id'])} runs", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def study_plots(spec: Spec, table: Table, summary: Table, out: Path,
                metrics: Sequence[str] | None = None) -> list[Path]:
    """The default plots of a study, by its design.

    * one axis: the sweep against it (a case axis gets a categorical x);
    * two single-parameter axes: the success heatmap, a heatmap of the first metric's
      median, and the sweep against the first with one line per value of the second;
    * random parameters: a scatter of every run against each of them.
    """
    metrics = tuple(metrics or spec.plot_metrics or DEFAULT_METRICS)
    paths: list[Path] = []
    sweep_axes = [a for a in spec.axes if a.kind != "random"]
    for a in spec.axes:
        if a.kind == "random":
            for n in a.names:
                paths.append(plot_scatter(spec, table, n, out / f"scatter-{_safe(n)}.png",
                                          metrics))
    if len(sweep_axes) == 1 and len(spec.axes) == 1:
        a = sweep_axes[0]
        x = "label" if a.kind == "case" else a.names[0]
        paths.append(plot_sweep(spec, table, summary, x, out / f"sweep-{_safe(x)}.png",
                                metrics=metrics))
    elif len(sweep_axes) == 2 and len(spec.axes) == 2 and all(
            len(a.names) == 1 for a in sweep_axes):
        x, y = sweep_axes[0].names[0], sweep_axes[1].names[0]
        paths.append(plot_heatmap(spec, summary, x, y, out / "heatmap.png"))
        paths.append(plot_heatmap(spec, summary, x, y, out / f"heatmap-{_safe(metrics[0])}.png",
                                  metric=metrics[0]))
        paths.append(plot_sweep(spec, table, summary, x, out / f"sweep-{_safe(x)}.png",
                                metrics=metrics, group=y))
    return paths
