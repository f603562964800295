"""Figures of a benchmark run: bars with confidence intervals, error curves, trajectories."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks.cases import Suite
from benchmarks.records import BAR_METRICS, METRIC_LABELS, PLOT_CASES, CaseResult, PolicyEntry


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, path: FsPath, dpi: int) -> FsPath:
    """Write a figure, release it, and return its path."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _grid(k: int) -> tuple[int, int]:
    cols = min(k, 4)
    return math.ceil(k / cols), cols


def plot_bars(out: FsPath, agg: dict[str, Any], entries: Sequence[PolicyEntry],
              panels: Sequence[str] | None = None, prefix: str = "bars") -> list[FsPath]:
    """``<prefix>_<metric>.png``: one panel per group of ``agg`` (the suite, each
    scenario; or each condition), or per name of ``panels``, each policy's mean as a dot
    with its 95% CI, on a linear axis with the metric's unit."""
    plt = _plt()
    files = []
    panels = list(agg) if panels is None else list(panels)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    labels = [e.label for e in entries]
    for metric in BAR_METRICS:
        rows, cols = _grid(len(panels))
        fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.0 * rows), squeeze=False,
                                 layout="constrained")
        for k, (ax, name) in enumerate(zip(axes.ravel(), panels, strict=False)):
            for i, e in enumerate(entries):
                c = agg[name][e.label][metric]
                v, lo, hi = c["mean"], c["mean_lo"], c["mean_hi"]
                if not np.isfinite(v):  # e.g. a mean convergence time with a failed case
                    ax.annotate("inf", (i, 0), xycoords=("data", "axes fraction"),
                                xytext=(0, 4), textcoords="offset points", ha="center",
                                fontsize=7, color=colors[i % len(colors)])
                    continue
                ax.errorbar(i, v, yerr=[[max(v - lo, 0.0)], [max(hi - v, 0.0)]], fmt="o",
                            ms=5, color=colors[i % len(colors)], capsize=3, lw=1.2)
            ax.set_xticks(range(len(entries)), labels, rotation=30, ha="right", fontsize=7)
            ax.set_xlim(-0.6, len(entries) - 0.4)
            ax.set_title(name, fontsize=9)
            ax.tick_params(axis="y", labelsize=7)
            ax.grid(axis="y", alpha=0.3)
            if k % cols == 0:
                ax.set_ylabel(METRIC_LABELS.get(metric, metric), fontsize=8)
        for ax in axes.ravel()[len(panels):]:
            ax.axis("off")
        per = " per operating condition (S8)" if prefix != "bars" else ""
        fig.suptitle(f"{metric}{per}: mean over cases (and runs), 95% CI (linear axis)",
                     fontsize=10)
        f = out / f"{prefix}_{metric}.png"
        files.append(_save(plt, fig, f, 90))
    return files


#: bottom of the log-scaled error curves (a curve below it leaves the axis; 0 cannot be drawn)
CURVE_FLOOR = 1e-6


def plot_curves(out: FsPath, results: Sequence[CaseResult], entries: Sequence[PolicyEntry],
                suite: Suite) -> list[FsPath]:
    """``curves_<scenario>.png``: fleet formation and |delta_s| RMS over time, median and
    interquartile band over cases (and runs) per policy."""
    plt = _plt()
    files = []
    for name in suite.by_scenario():
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
        for e in entries:
            rs = [r for r in results if r.label == e.label and r.scenario_name == name]
            t = rs[0].curve_t
            for ax, key in zip(axes, ("curve_formation", "curve_delta_s"), strict=True):
                arr = np.stack([getattr(r, key) for r in rs]).astype(np.float64)
                q = np.percentile(arr, [25, 50, 75], axis=0)
                q25, q50, q75 = np.where(q < CURVE_FLOOR, np.nan, q)  # leaves the axis
                (line,) = ax.plot(t, q50, lw=1.3, label=e.label)
                ax.fill_between(t, q25, q75, color=line.get_color(), alpha=0.2, lw=0)
        for ax, label in zip(axes, ("fleet formation error RMS [m]",
                                    "fleet |delta_s| RMS [m]"), strict=True):
            ax.set_yscale("log")  # plain log: no linear segment whose kink reads as an event
            ax.set_ylim(bottom=CURVE_FLOOR)
            ax.set_xlabel("time t [s]")
            ax.set_ylabel(label, fontsize=9)
            ax.grid(alpha=0.3)
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="outside lower center", ncol=min(len(entries), 5),
                   fontsize=8)
        fig.suptitle(f"{name}: median and interquartile band over cases "
                     f"(log axis from {CURVE_FLOOR:g} m; a curve ending at the bottom went below)",
                     fontsize=10)
        f = out / f"curves_{name}.png"
        files.append(_save(plt, fig, f, 90))
    return files


def plot_trajectories(out: FsPath, results: Sequence[CaseResult],
                      entries: Sequence[PolicyEntry], suite: Suite) -> list[FsPath]:
    """``trajectories_<scenario>.png``: rows = policies (first run), columns = cases."""
    plt = _plt()
    files = []
    for name, cases in suite.by_scenario().items():
        shown = [c.index for c in cases if c.index < PLOT_CASES]
        sc = suite.scenarios[name]
        base = None
        if sc.path.closed:
            p = sc.path.evaluate(sc.path.sample_period(max_step=0.5))
            base = (p.x, p.y)
        fig, axes = plt.subplots(len(entries), len(shown),
                                 figsize=(3.3 * len(shown), 3.0 * len(entries) + 0.6),
                                 squeeze=False, layout="constrained")
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for i, e in enumerate(entries):
            for j, idx in enumerate(shown):
                ax = axes[i, j]
                r = next(r for r in results if r.label == e.label and r.scenario_name == name
                         and r.index == idx and r.run == 0)
                assert r.xy is not None
                if base is not None:
                    ax.plot(*base, color="0.8", lw=0.8)
                for v in range(r.xy.shape[1]):
                    col = colors[v % len(colors)]
                    ax.plot(r.xy[:, v, 0], r.xy[:, v, 1], lw=1.0, color=col)
                    ax.plot(r.xy[:, v, 2], r.xy[:, v, 3], ls="--", lw=0.6, color=col)
                    ax.plot(r.xy[0, v, 0], r.xy[0, v, 1], "o", ms=3, color=col)
                ax.set_aspect("equal", adjustable="datalim")
                ax.tick_params(labelsize=6)
                if i == len(entries) - 1:
                    ax.set_xlabel("x [m]", fontsize=7)
                if j == 0:
                    ax.set_ylabel("y [m]", fontsize=7)
                end = "terminated" if r.terminated else f"e_rms {r.metrics['formation_rms']:.2f} m"
                ax.set_title(f"{e.label} / case {idx}: {end}", fontsize=7)
        from matplotlib.lines import Line2D

        key = [Line2D([], [], color=colors[v % len(colors)], lw=1.5,
                      label=f"vehicle {v} (offset {sc.offsets[v]:g} m)")
               for v in range(sc.n_vehicles)]
        key += [Line2D([], [], color="0.3", lw=1.0, label="vehicle trajectory"),
                Line2D([], [], color="0.3", ls="--", lw=0.6, label="its virtual target"),
                Line2D([], [], color="0.3", marker="o", ls="", ms=3, label="start")]
        if base is not None:
            key.append(Line2D([], [], color="0.8", lw=0.8, label="base path"))
        fig.legend(handles=key, loc="outside lower center", ncol=min(len(key), 4), fontsize=7)
        fig.suptitle(f"{name}: vehicles (solid), targets on own paths (dashed)", fontsize=9)
        f = out / f"trajectories_{name}.png"
        files.append(_save(plt, fig, f, 80))
    return files
