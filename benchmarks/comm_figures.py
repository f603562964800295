"""Figures of the comm suite (SPEC S10) from its results folder.

    python -m benchmarks.comm_figures RESULTS_DIR [--out DIR]

- ``comm_formation.png``: the final (log scale) and the RMS formation error [m] against
  the per-edge loss, one line per topology and policy, one panel per fleet size, each point the
  mean over the suite's paired cases with its 95 % bootstrap interval (the intervals
  the benchmark wrote to ``results.json``);
- ``comm_graphs.png``: each topology drawn on the formation of N = 8 at 30 % loss (case
  0, the reference controller): the vehicles at their final positions, an arrow j -> i
  for every edge (i hears j), the formation slots and the last seconds of the tracks.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks.cases import COMM_HORIZONS, COMM_LOSSES, COMM_TOPOLOGIES, build_suite, comm_name

#: the topologies' colours and the policies' line styles
COLOURS = {"star": "tab:blue", "chain": "tab:orange", "ring": "tab:green"}
STYLES = ("-", "--", ":", "-.")
#: the case of the graph drawing: fleet size, per-edge loss, case index
DRAWN = (8, 0.3, 0)
TRACK_S = 12.0  # seconds of track drawn before the final positions


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_formation(results: dict[str, Any], out: FsPath) -> FsPath:
    """``comm_formation.png`` from a comm run's ``results.json`` content."""
    plt = _plt()
    agg = results["aggregates"]
    policies = list(results["policies"])
    sizes = sorted(COMM_HORIZONS)
    fig, axes = plt.subplots(2, len(sizes), figsize=(4.2 * len(sizes), 7.0),
                             constrained_layout=True)
    loss_pct = 100.0 * np.array(COMM_LOSSES)
    for row, (metric, label) in enumerate((("formation_final", "final formation error [m]"),
                                           ("formation_rms", "RMS formation error [m]"))):
        for col, n in enumerate(sizes):
            ax = axes[row, col]
            for t in COMM_TOPOLOGIES:
                for k, p in enumerate(policies):
                    cells = [agg[comm_name(n, t, q)][p][metric] for q in COMM_LOSSES]
                    mean = np.array([c["mean"] for c in cells])
                    err = np.array([[c["mean"] - c["mean_lo"] for c in cells],
                                    [c["mean_hi"] - c["mean"] for c in cells]])
                    shift = (COMM_TOPOLOGIES.index(t) - 1) * 1.2 + (k - 0.5) * 0.5
                    ax.errorbar(loss_pct + shift, mean, yerr=err, color=COLOURS[t],
                                linestyle=STYLES[k % len(STYLES)], marker="o", markersize=4,
                                capsize=3, label=f"{t}, {p}")
            ax.set_xticks(loss_pct)
            ax.set_xlabel("per-edge packet loss [%]")
            ax.set_ylabel(label)
            if metric == "formation_final":  # spans orders of magnitude across topologies
                ax.set_yscale("log")
            else:
                ax.set_ylim(bottom=0.0)
            ax.set_title(f"N = {n} ({COMM_HORIZONS[n]:.0f} s)")
            ax.grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(COMM_TOPOLOGIES),
               frameon=False)
    fig.suptitle("Formation error over lossy graphs (means over 20 paired cases, 95 % CI)")
    path = out / "comm_formation.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _baseline(sc: Any, x0: float, y0: float) -> tuple[Any, int]:
    """The baseline path sampled every 5 mm of arc length up to beyond (x0, y0) (its
    arc length is at least its x on the sinusoid), and the sample nearest that point."""
    p = sc.path.evaluate(np.arange(0.0, 1.5 * (abs(x0) + 50.0), 0.005))
    return p, int(np.argmin(np.hypot(p.x - x0, p.y - y0)))


def _slots(sc: Any, p: Any, k: int) -> tuple[np.ndarray, np.ndarray]:
    """S7's slots p(sigma_0) + d_i n(sigma_0) (b_i = 0) at baseline sample ``k``."""
    d = np.asarray(sc.offsets)
    return p.x[k] - d * np.sin(p.theta[k]), p.y[k] + d * np.cos(p.theta[k])


def plot_graphs(out: FsPath, master_seed: int) -> FsPath:
    """``comm_graphs.png``: every topology on the drawn case's final formation."""
    from matplotlib.patches import FancyArrowPatch

    from baselines.lyapunov import lyapunov_policy
    from coordpf_env.simulate import simulate

    plt = _plt()
    n, loss, index = DRAWN
    suite = build_suite("comm", master_seed=master_seed,
                        scenarios=tuple(comm_name(n, t, loss) for t in COMM_TOPOLOGIES))
    by = suite.by_scenario()
    fig, axes = plt.subplots(1, len(COMM_TOPOLOGIES), figsize=(5.0 * len(COMM_TOPOLOGIES), 4.4),
                             constrained_layout=True)
    for ax, t in zip(axes, COMM_TOPOLOGIES, strict=True):
        case = by[comm_name(n, t, loss)][index]
        sc = case.scenario
        traj = simulate(sc, lyapunov_policy(sc), seed=case.seed)
        x, y = traj.x, traj.y  # (T, N) positions [m]
        keep = traj.t >= traj.t[-1] - TRACK_S
        base, k0 = _baseline(sc, traj.target_x[-1, 0], traj.target_y[-1, 0])
        near = np.abs(base.x - base.x[k0]) < 30.0
        ax.plot(base.x[near], base.y[near], color="0.75", linewidth=1.0, label="baseline path")
        for i in range(n):
            ax.plot(x[keep, i], y[keep, i], color="0.55", linewidth=0.8,
                    label=f"last {TRACK_S:.0f} s of the tracks" if i == 0 else None)
        a = sc.coordination.adjacency(n)
        for i, j in np.argwhere(a > 0.0):
            ax.add_patch(FancyArrowPatch((x[-1, j], y[-1, j]), (x[-1, i], y[-1, i]),
                                         connectionstyle="arc3,rad=0.3", arrowstyle="-|>",
                                         mutation_scale=10, color=COLOURS[t], linewidth=1.0,
                                         shrinkA=7, shrinkB=7))
        sx, sy = _slots(sc, base, k0)
        ax.plot(sx[1:], sy[1:], "x", color="k", markersize=4, zorder=5,
                label="formation slots (S7)")
        ax.scatter(x[-1], y[-1], s=110, color="white", edgecolor=COLOURS[t], zorder=3,
                   label="vehicles at the end (index beside)")
        for i in range(n):
            ax.annotate(str(i), (x[-1, i] - 1.4, y[-1, i]), ha="right", va="center",
                        fontsize=8, zorder=4)
        ax.plot([], [], color=COLOURS[t], label="edge j -> i (i hears j)")
        ax.set_aspect("equal")
        ax.set_xlim(x[-1].min() - 20.0, x[-1].max() + 20.0)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{t}, N = {n}, {100 * loss:.0f} % loss, t = {traj.t[-1]:.0f} s")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False,
                  fontsize=8)
    path = out / "comm_graphs.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.comm_figures",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("results", type=FsPath, help="a comm run's results folder")
    p.add_argument("--out", type=FsPath, default=None, help="figure folder (default: results)")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    results = json.loads((a.results / "results.json").read_text())
    if results.get("suite") != "comm":
        raise SystemExit(f"{a.results}/results.json is not a comm run (suite "
                         f"{results.get('suite')!r})")
    out = a.out or a.results
    out.mkdir(parents=True, exist_ok=True)
    for path in (plot_formation(results, out), plot_graphs(out, int(results["master_seed"]))):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
