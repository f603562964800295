"""``coordpf demo``: the paper's simulation (SPEC S6) reproduced with the reference controller.

Runs :class:`~baselines.lyapunov.LyapunovController` on a preset (default ``paper``)
through :func:`~coordpf_env.simulate.simulate` and writes, into ``--out`` (default
``demo_out/``):

* ``fig4_paths.png``   desired paths, both trajectories, start markers, formation lines;
* ``fig5_errors.png``  s_e, y_e, psi_e over time per vehicle;
* ``fig6_speeds.png``  forward speed v (with v_d) and applied yaw rate r per vehicle;
* ``fig7_delta_s.png`` the coordination error Delta s over time;
* ``trajectory.csv``   the episode record (:meth:`Trajectory.to_csv`);
* ``metrics.json``     the S7 metrics, the scenario, its config hash and the gains;

and prints the S7 metrics as a table. Plotting needs the ``[plot]`` extra (matplotlib),
imported only here.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from baselines.lyapunov import LyapunovController, LyapunovGains
from coordpf_env.commandline import (
    CommandParser,
    UsageError,
    check_output_dir,
    require,
    run_command,
)
from coordpf_env.metrics import CONVERGED_DELTA_S, Trajectory, episode_metrics
from coordpf_env.offset import OffsetPath
from coordpf_env.scenario import SCENARIOS, Scenario, config_hash, get_scenario, scenario_dict
from coordpf_env.simulate import simulate
from coordpf_env.vehicles import Kinematic

FIGURES = ("fig4_paths.png", "fig5_errors.png", "fig6_speeds.png", "fig7_delta_s.png")
DPI = 130


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(
        prog="coordpf demo",
        description="Run the reference Lyapunov controller on a preset (default: the paper's "
                    "scenario, SPEC S6) and write figures 4-7, the trajectory and the S7 metrics.")
    p.add_argument("--out", default="demo_out", help="output folder (default: demo_out/)")
    p.add_argument("--scenario", default="paper", choices=sorted(SCENARIOS),
                   help="preset name (default: paper)")
    p.add_argument("--gamma", type=float, default=LyapunovGains().gamma,
                   help="heading weight gamma of the controller, > 0 (default: 1, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="seed for presets with random starts")
    return p


def _vehicle_label(scenario: Scenario, i: int) -> str:
    d = scenario.offsets[i]
    return f"leader (d = {d:g} m)" if i == 0 else f"follower {i} (d = {d:g} m)"


def _colors(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def _path_sigma(scenario: Scenario, traj: Trajectory) -> np.ndarray:
    """Baseline arc lengths covering what the run visits (one lap on a closed path)."""
    base = scenario.path
    if base.closed:
        return np.linspace(0.0, base.length, 2001)
    lead = OffsetPath(base, 0.0)
    reach = scenario.limits.v_max * scenario.horizon + base.length
    lo = lead.project(float(traj.target_x[0, 0]), float(traj.target_y[0, 0]),
                      window=(-base.length, 2.0 * base.length))
    hi = lead.project(float(traj.target_x[-1, 0]), float(traj.target_y[-1, 0]),
                      window=(lo, lo + reach))
    margin = 0.05 * max(hi - lo, 10.0)
    return np.linspace(lo - margin, hi + margin, 2001)


def _fig_paths(scenario: Scenario, traj: Trajectory, out: FsPath,
               filename: str = "fig4_paths.png") -> None:
    from matplotlib.figure import Figure

    n = traj.x.shape[1]
    col = _colors(n)
    fig = Figure(figsize=(7.0, 6.5), layout="constrained")
    ax = fig.add_subplot()
    sig = _path_sigma(scenario, traj)
    for i in range(n):
        p = OffsetPath(scenario.path, scenario.offsets[i], i).at_sigma(sig)
        ax.plot(p.x, p.y, "--", color=col[i], lw=1.0, alpha=0.8,
                label=f"desired path, {_vehicle_label(scenario, i)}")
    order = np.argsort(scenario.offsets)  # formation line drawn across the offsets
    instants = np.unique(np.linspace(0, len(traj.t) - 1, 7).round().astype(int))
    for j, k in enumerate(instants):
        ax.plot(traj.x[k, order], traj.y[k, order], "-", color="0.35", lw=1.2, zorder=3,
                label="formation line" if j == 0 else None)
        ax.plot(traj.x[k], traj.y[k], ".", color="0.35", ms=5, zorder=3)
        ax.annotate(f"t = {traj.t[k]:.0f} s", (traj.x[k, 0], traj.y[k, 0]), fontsize=7,
                    xytext=(4, 4) if j else (-8, -14), textcoords="offset points",
                    color="0.25")
    for i in range(n):
        ax.plot(traj.x[:, i], traj.y[:, i], "-", color=col[i], lw=1.8,
                label=f"trajectory, {_vehicle_label(scenario, i)}")
        ax.plot(traj.x[0, i], traj.y[0, i], "o", color=col[i], ms=8, mec="k", zorder=4,
                label="start (arrow: initial heading)" if i == 0 else None)
        dx, dy = math.cos(traj.psi[0, i]), math.sin(traj.psi[0, i])
        ax.annotate("", (traj.x[0, i] + 4 * dx, traj.y[0, i] + 4 * dy),
                    (traj.x[0, i], traj.y[0, i]),
                    arrowprops={"arrowstyle": "->", "color": col[i], "lw": 1.5})
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (east)")
    ax.set_ylabel("y [m] (north)")
    ax.set_title(f"Desired paths and trajectories ({scenario.name}; cf. paper fig. 4)")
    ax.grid(alpha=0.3)
    fig.legend(loc="outside lower center", ncol=2, fontsize=7)  # off the data
    fig.savefig(out / filename, dpi=DPI)


def _mark_convergence(axes: Any, t_conv: float) -> None:
    if math.isfinite(t_conv):
        for ax in np.ravel(axes):
            ax.axvline(t_conv, color="0.5", ls=":", lw=1.0)


def _fig_errors(scenario: Scenario, traj: Trajectory, t_conv: float, out: FsPath) -> None:
    from matplotlib.figure import Figure

    n = traj.x.shape[1]
    col = _colors(n)
    fig = Figure(figsize=(7.5, 7.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (("s_e", "along-track error $s_e$ [m]"), ("y_e", "cross-track error $y_e$ [m]"),
            ("psi_e", r"heading error $\psi_e$ [rad]"))
    for ax, (name, label) in zip(axes, rows, strict=True):
        data = getattr(traj, name)
        for i in range(n):
            ax.plot(traj.t, data[:, i], color=col[i], lw=1.5, label=_vehicle_label(scenario, i))
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _mark_convergence(axes, t_conv)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
               ncol=min(n, 4), fontsize=8)
    axes[-1].set_xlabel("time t [s]" + (f"   (dotted: S7 convergence, t = {t_conv:.1f} s)"
                                         if math.isfinite(t_conv) else ""))
    axes[0].set_title("Errors with respect to the virtual targets (cf. paper fig. 5)")
    fig.savefig(out / "fig5_errors.png", dpi=DPI)


def _fig_speeds(scenario: Scenario, traj: Trajectory, out: FsPath) -> None:
    from matplotlib.figure import Figure

    n = traj.x.shape[1]
    col = _colors(n)
    fig = Figure(figsize=(7.5, 6.0), layout="constrained")
    ax_v, ax_r = fig.subplots(2, 1, sharex=True)
    for i in range(n):
        ax_v.plot(traj.t, traj.v[:, i], color=col[i], lw=1.6,
                  label=f"v, {_vehicle_label(scenario, i)}")
        ax_v.plot(traj.t, traj.v_d[:, i], "--", color=col[i], lw=1.0,
                  label=f"$v^d$, {_vehicle_label(scenario, i)}")
        ax_r.step(traj.t[:-1], traj.yaw_rate[:, i], where="post", color=col[i], lw=1.4,
                  label=_vehicle_label(scenario, i))
    ax_r.axhline(scenario.limits.r_max, color="0.5", ls=":", lw=1.0, label="$\\pm r_{max}$")
    ax_r.axhline(-scenario.limits.r_max, color="0.5", ls=":", lw=1.0)
    ax_v.set_ylabel("forward speed v [m/s]")
    ax_r.set_ylabel("yaw rate r [rad/s]")
    ax_r.set_xlabel("time t [s]")
    for ax in (ax_v, ax_r):
        ax.grid(alpha=0.3)
    handles, labels = ax_v.get_legend_handles_labels()
    r_handles, r_labels = ax_r.get_legend_handles_labels()
    fig.legend([*handles, r_handles[-1]], [*labels, r_labels[-1]], loc="outside lower center",
               ncol=min(2 * n + 1, 3), fontsize=7)  # r curves share the vehicles' colours
    ax_v.set_title("Forward and yaw speeds (applied commands; cf. paper fig. 6)")
    fig.savefig(out / "fig6_speeds.png", dpi=DPI)


def _fig_delta_s(scenario: Scenario, traj: Trajectory, t_conv: float, out: FsPath) -> None:
    from matplotlib.figure import Figure

    n = traj.x.shape[1]
    col = _colors(n)
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax, ax_log = fig.subplots(2, 1, sharex=True)
    for i in range(1, n):
        ax.plot(traj.t, traj.delta_s[:, i], color=col[i], lw=1.6,
                label=_vehicle_label(scenario, i))
        mag = np.maximum(np.abs(traj.delta_s[:, i]), 1e-12)
        ax_log.semilogy(traj.t, mag, color=col[i], lw=1.4)
    ax.axhline(0.0, color="k", lw=0.6)
    ax_log.axhline(CONVERGED_DELTA_S, color="0.5", ls="--", lw=1.0,
                   label=f"S7 threshold {CONVERGED_DELTA_S} m")
    ax.set_ylabel(r"$\Delta s$ [m]")
    ax_log.set_ylabel(r"$|\Delta s|$ [m] (log)")
    ax_log.set_xlabel("time t [s]")
    _mark_convergence((ax, ax_log), t_conv)
    for a in (ax, ax_log):
        a.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    t_handles, t_labels = ax_log.get_legend_handles_labels()
    fig.legend([*handles, *t_handles], [*labels, *t_labels], loc="outside lower center",
               ncol=min(n + 1, 4), fontsize=8)
    ax.set_title("Generalised along-path distance to the formation (cf. paper fig. 7)")
    fig.savefig(out / "fig7_delta_s.png", dpi=DPI)


def _json_ready(value: Any) -> Any:
    """Non-finite floats become null so that the file is strict JSON."""
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    if isinstance(value, float | np.floating) and not math.isfinite(value):
        return None
    return value


METRIC_ROWS = (
    ("formation_final", "m", "formation error at the end (max over vehicles)"),
    ("formation_rms", "m", "formation error, RMS"),
    ("formation_rms_last_half", "m", "formation error, RMS over the last half"),
    ("y_e_rms", "m", "cross-track |y_e|, RMS"),
    ("y_e_rms_last_half", "m", "cross-track |y_e|, RMS over the last half"),
    ("psi_e_rms", "rad", "heading |psi_e|, RMS"),
    ("psi_e_rms_last_half", "rad", "heading |psi_e|, RMS over the last half"),
    ("delta_s_rms", "m", "coordination |Delta s|, RMS"),
    ("delta_s_final", "m", "coordination |Delta s| at the end"),
    ("convergence_time", "s", "convergence time"),
    ("effort", "", "control effort, integral of a^2 + r^2"),
    ("saturation_fraction", "", "fraction of steps with a command at a bound"),
    ("success", "", "converged within the horizon"),
)


def metrics_table(metrics: dict[str, float], n_vehicles: int) -> str:
    """The S7 metrics as a small fixed-width table."""
    rows = [(key, unit, text, metrics[key]) for key, unit, text in METRIC_ROWS]
    rows += [(f"formation_final/{i}", "m", f"formation error at the end, vehicle {i}",
              metrics[f"formation_final/{i}"]) for i in range(n_vehicles)]
    width = max(len(text) for _, _, text, _ in rows)
    lines = [f"{'S7 metric':<{width}}  {'value':>12}  unit", "-" * (width + 20)]
    lines += [f"{text:<{width}}  {value:>12.4g}  {unit}" for _, unit, text, value in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``coordpf demo [--out DIR] [--scenario paper] [--gamma G] [--seed S]``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        gains = LyapunovGains(gamma=args.gamma)
    except ValueError as err:
        parser.error(str(err))

    def body() -> int:
        check_output_dir(args.out)
        require(("matplotlib",), "the demo's figures")
        return _run(args, gains)

    return run_command("coordpf demo", body, args.debug)


def _run(args: Any, gains: LyapunovGains) -> int:
    scenario = get_scenario(args.scenario)
    if not isinstance(scenario.vehicle, Kinematic):
        raise UsageError(f"--scenario {args.scenario!r} has a dynamic vehicle model (S9); its "
                         "figures come from `python -m baselines.dynamics_figures`")
    traj = simulate(scenario, LyapunovController(gains, limits=scenario.limits), seed=args.seed)
    metrics = episode_metrics(traj)
    out = FsPath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    traj.to_csv(out / "trajectory.csv")
    record = {
        "scenario": scenario_dict(scenario),
        "config_hash": config_hash(scenario),
        "gains": dataclasses.asdict(gains),
        "seed": args.seed,
        "converged": bool(metrics["success"]),
        "terminated": traj.terminated,
        "metrics": metrics,
    }
    (out / "metrics.json").write_text(
        json.dumps(_json_ready(record), indent=2, default=str, allow_nan=False) + "\n")
    t_conv = metrics["convergence_time"]
    _fig_paths(scenario, traj, out)
    _fig_errors(scenario, traj, t_conv, out)
    _fig_speeds(scenario, traj, out)
    _fig_delta_s(scenario, traj, t_conv, out)
    print(f"coordpf demo: scenario {scenario.name!r} (config {config_hash(scenario)}), "
          f"gains {dataclasses.asdict(gains)}")
    print(metrics_table(metrics, scenario.n_vehicles))
    print(f"wrote {', '.join((*FIGURES, 'trajectory.csv', 'metrics.json'))} to {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
