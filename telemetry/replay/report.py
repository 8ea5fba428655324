"""Write a replay's outputs: ``metrics.json``, the aligned table, PNGs, ``report.html``.

With a ghost window (``telemetry replay --ghost START END``), ``ghost.gif`` animates that
window of the aligned table: the logged robot at its rebuilt attitude (the ``real.*``
state the replay compares against: the onboard estimate, what
:mod:`telemetry.replay.rebuild` rebuilt, or plant mode's reference state) as a pale
ghost beside the twin (``twin.*``), both from the following camera of
``twin simulate --video`` (:func:`twin.video.ghost_frames`).

``report.html`` is self-contained (every PNG inline as base64) so it can be attached to a
CI run. The aligned table is ``aligned.csv`` (``real.*`` and ``twin.*`` columns that
pandas and PlotJuggler open) and, when pyarrow is installed, ``aligned.parquet`` too.
Plotting uses matplotlib's Agg backend, imported here only.
"""

from __future__ import annotations

import base64
import csv
import html
import json
import math
from pathlib import Path

import numpy as np

from telemetry.replay.result import ReplayResult
from twin import runlog
from twin.params import Params

GHOST_FPS = 20
"""Frames per second of ``ghost.gif`` (of log time)."""
GHOST_SIZE = (240, 180)
"""Width and height of each robot's view in ``ghost.gif`` [px]."""
GHOST_LABELS = ("log (rebuilt attitude)", "twin")
"""The two robots' labels in ``ghost.gif`` and in ``telemetry replay --gui``'s window."""


def write_table(table: dict[str, np.ndarray], out: Path) -> list[Path]:
    """``aligned.csv`` (and ``aligned.parquet`` with pyarrow); the paths written."""
    names = list(table)
    path = out / "aligned.csv"
    cols = [np.asarray(table[n]).tolist() for n in names]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(names)
        for values in zip(*cols, strict=True):
            w.writerow(["" if isinstance(v, float) and math.isnan(v) else
                        (repr(v) if isinstance(v, float) else v) for v in values])
    written = [path]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    pq.write_table(pa.table({n: np.asarray(table[n]) for n in names}), out / "aligned.parquet")
    written.append(out / "aligned.parquet")
    return written


def _figures(result: ReplayResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths: list[Path] = []
    t = result.table
    plot_states = [s for s in runlog.STATE_NAMES if f"twin.{s}" in t and f"real.{s}" in t]
    if plot_states:
        fig, axes = plt.subplots(len(plot_states), 1, figsize=(9, 1.7 * len(plot_states)),
                                 sharex=True)
        for ax, s in zip(np.atleast_1d(axes), plot_states, strict=True):
            ax.plot(t["t_s"], t[f"real.{s}"], "k-", lw=1.0, label="log")
            ax.plot(t["t_s"], t[f"twin.{s}"], "C1-", lw=1.0, label="twin")
            ax.set_ylabel(s, fontsize=8)
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=8)
        np.atleast_1d(axes)[-1].set_xlabel("t [s] (common time base)")
        title = {"plant": "plant replay: twin restarted from the log every window",
                 "estimator": "estimator replay: twin estimate vs onboard estimate",
                 "closed-loop": "closed-loop replay: twin's own loop vs log"}[result.mode]
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        p = out / "traces.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    fits = [m for m in result.metrics if m.name.startswith("plant.") and
            m.name.endswith(".fit_pct")]
    if fits:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for s in runlog.STATE_NAMES:
            pts = [(int(m.name.split(".")[2][1:-2]), m.value, m.threshold) for m in fits
                   if m.name.split(".")[1] == s]
            if pts:
                h, v, thr = zip(*pts, strict=True)
                line, = ax.plot(h, v, "o-", label=s)
                if thr[0] is not None:
                    ax.plot(h, thr, "--", color=line.get_color(), lw=0.8)
        ax.set_xlabel("horizon [ms]")
        ax.set_ylabel("fit of the change [%] (dashed: threshold)")
        ax.set_ylim(max(0.0, min(m.value for m in fits if math.isfinite(m.value)) - 5), 100.5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
        fig.tight_layout()
        p = out / "horizons.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    lag = result.lag
    if len(lag.corr):
        fig, ax = plt.subplots(figsize=(7, 3))
        ax.plot(lag.grid_us * 1e-3, lag.corr, "C0-")
        if math.isfinite(lag.lag_us):
            ax.axvline(lag.lag_ms, color="C3", lw=0.8, label=f"lag {lag.lag_ms:+.2f} ms")
            ax.legend(fontsize=8)
        ax.set_xlabel("shift of the logged duty [ms]")
        ax.set_ylabel("normalized cross-correlation")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        p = out / "lag.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def _run_log(table: dict[str, np.ndarray], side: str, rows: np.ndarray) -> np.ndarray:
    """The ``side`` (``"real"`` or ``"twin"``) state of the aligned table's ``rows`` as a
    run log's true state (a state the side lacks is 0: drawn at rest)."""
    out = runlog.empty(len(rows))
    out["t_us"] = table["t_us"][rows]
    for s in runlog.STATE_NAMES:
        column = table.get(f"{side}.{s}")
        out[f"true_{s}"] = 0.0 if column is None else np.nan_to_num(column[rows])
    return out


def ghost_rows(result: ReplayResult, window: tuple[float, float],
               what: str = "ghost") -> np.ndarray:
    """The aligned table's rows with ``start <= t_s <= end`` [s], for ``ghost.gif`` (or
    the window of ``telemetry replay --gui``; ``what`` begins the error messages).

    Raises
    ------
    ValueError
        START is not before END, the window holds fewer than two rows, or the table has
        no logged and twin attitude to draw.
    """
    t = result.table
    start, end = window
    if not start < end:
        raise ValueError(f"{what}: expected START < END, got {start:g} and {end:g}")
    for side in ("real", "twin"):
        if not all(f"{side}.{a}" in t for a in ("roll", "pitch")):
            raise ValueError(f"{what}: the {result.mode} replay has no {side} attitude")
    rows = np.flatnonzero((t["t_s"] >= start) & (t["t_s"] <= end))
    if len(rows) < 2:
        raise ValueError(f"{what}: the window {start:g}-{end:g} s holds fewer than two rows "
                         f"(the log spans {t['t_s'][0]:.3g}-{t['t_s'][-1]:.3g} s)")
    return rows


def ghost_tables(result: ReplayResult, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The logged robot (``real.*``) and the twin (``twin.*``) of the aligned table's
    ``rows`` as two run logs (their true state; a state a side lacks is 0), the ghost's
    and the robot's tables of :func:`twin.video.ghost_frames`."""
    t = result.table
    return _run_log(t, "real", rows), _run_log(t, "twin", rows)


def write_ghost(result: ReplayResult, out: Path, window: tuple[float, float],
                params: Params) -> Path:
    """``ghost.gif`` of the aligned table's rows with ``start <= t_s <= end`` [s].

    Raises
    ------
    ValueError
        The window is not one :func:`ghost_rows` accepts.
    """
    from twin.video import VideoSettings, ghost_frames, save_frames

    rows = ghost_rows(result, window)
    width, height = GHOST_SIZE
    settings = VideoSettings(fps=GHOST_FPS, width=width, height=height)
    frames = ghost_frames(*ghost_tables(result, rows), params, settings, labels=GHOST_LABELS)
    return save_frames(frames, out / "ghost.gif", GHOST_FPS)


def _html(result: ReplayResult, pngs: list[Path]) -> str:
    verdict = "PASSED" if result.passed else f"FAILED ({len(result.failed)} thresholds)"
    colour = "#1a7f37" if result.passed else "#cf222e"
    rows = []
    gated = sorted(result.metrics, key=lambda m: (m.passed, m.threshold is None))
    for m in gated:
        val = f"{m.value:.6g}" if math.isfinite(m.value) else "NaN"
        thr = "" if m.threshold is None else (">= " if m.at_least else "<= ") + f"{m.threshold:g}"
        status = "" if m.threshold is None else ("pass" if m.passed else "<b>FAIL</b>")
        rows.append(f"<tr><td>{html.escape(m.name)}</td><td>{val}</td><td>{m.unit}</td>"
                    f"<td>{thr}</td><td>{status}</td></tr>")
    imgs = "".join(
        f'<h3>{p.stem}</h3><img alt="{p.stem}" src="data:image/{p.suffix[1:]};base64,'
        f'{base64.b64encode(p.read_bytes()).decode()}"/>' for p in pngs)
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in result.notes)
    info = html.escape(json.dumps(result.log_info.get("path", "")))
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>replay {result.mode}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:1em auto}}
table{{border-collapse:collapse;font-size:13px}}td,th{{border:1px solid #ccc;padding:2px 6px}}
img{{max-width:100%}}</style></head><body>
<h1>Replay ({html.escape(result.mode)}) of {info}</h1>
<p style="font-size:20px;color:{colour}"><b>{verdict}</b></p>
<ul>{notes}</ul>
{imgs}
<h2>Metrics</h2>
<table><tr><th>name</th><th>value</th><th>unit</th><th>threshold</th><th></th></tr>
{"".join(rows)}</table>
</body></html>
"""


def write_report(result: ReplayResult, out: str | Path, *,
                 ghost: tuple[float, float] | None = None,
                 params: Params | None = None) -> list[Path]:
    """Write every output into directory ``out`` (created); the paths written.

    ``ghost``: the window (start, end) [s, the table's ``t_s``] of ``ghost.gif``
    (:func:`write_ghost`, the robot of ``params``, default Table I), checked
    (:func:`ghost_rows`) before anything is written.
    """
    if ghost is not None:
        ghost_rows(result, ghost)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    mj = out / "metrics.json"
    mj.write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
    written.append(mj)
    written += write_table(result.table, out)
    pngs = _figures(result, out)
    if ghost is not None:
        pngs.append(write_ghost(result, out, ghost, params or Params()))
    written += pngs
    rep = out / "report.html"
    rep.write_text(_html(result, pngs), encoding="utf-8")
    written.append(rep)
    return written
