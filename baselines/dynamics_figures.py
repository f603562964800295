"""Figures like the paper's figs. 4-7 for the dynamic vehicle models (SPEC S9).

``python -m baselines.dynamics_figures --out docs/figures`` runs the backstepping
reference (:class:`~baselines.backstepping.BacksteppingController`) and, on the AUV
presets, the naive kinematic law (:class:`~baselines.backstepping.NaiveYawRateController`)
on ``paper_auv``, ``auv_pipeline`` and ``paper_dynamic``, and writes per preset:

* ``s9_<preset>_paths.png``    desired paths, trajectories, formation snapshots (fig. 4);
* ``s9_<preset>_errors.png``   y_e, course error psi_e and Delta s vs time (figs. 5, 7);
* ``s9_<preset>_speeds.png``   surge u, total speed v_t, v_d, yaw rate r; the AUV's
  sway v and sideslip beta (fig. 6);
* ``s9_<preset>_commands.png`` force [N] and torque [N m] with their bounds;
* ``s9_<preset>_naive.png``    (AUV presets) backstepping vs the naive law: paths and
  formation error;

and ``s9_metrics.json`` (S7 metrics of every run), and prints the formation errors.
The paths figure is the demo's (:mod:`baselines.demo`). Needs matplotlib.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from baselines.backstepping import BacksteppingController, NaiveYawRateController
from baselines.demo import DPI, _colors, _fig_paths, _json_ready, _path_sigma, _vehicle_label
from coordpf_env.commandline import CommandParser, check_output_dir, require, run_command
from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.observation import observation_names, unpack
from coordpf_env.offset import OffsetPath
from coordpf_env.scenario import Scenario, config_hash, get_scenario
from coordpf_env.simulate import simulate
from coordpf_env.vehicles import AUV3DOF

PRESETS = ("paper_auv", "auv_pipeline", "paper_dynamic")


@dataclass
class Recording:
    """A policy wrapper that keeps the observations it is shown (float32, as measured;
    the truth in the ideal world): the S9 fields r, sway, beta and v_t per step."""

    policy: Any
    names: tuple[str, ...]
    seen: list[np.ndarray] = field(default_factory=list)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        self.seen.append(np.array(observation, dtype=np.float64))
        return self.policy.predict(observation, state, episode_start, deterministic)

    def field(self, name: str) -> np.ndarray:
        """(T, N) of one observation field over the steps."""
        obs = unpack(np.stack(self.seen), self.names)
        return np.asarray(getattr(obs, name))


def run(scenario: Scenario, naive: bool = False, seed: int = 0) -> tuple[Trajectory, Recording]:
    """One episode of the backstepping reference (or the naive law) on ``scenario``."""
    ctrl = (NaiveYawRateController if naive else BacksteppingController)(scenario)
    rec = Recording(ctrl, observation_names(scenario))
    return simulate(scenario, rec, seed=seed), rec


def _legend(fig: Any, axes: Any, ncol: int = 4) -> None:
    handles, labels = [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=7)


def fig_errors(sc: Scenario, traj: Trajectory, out: FsPath) -> None:
    from matplotlib.figure import Figure

    n, col = sc.n_vehicles, _colors(sc.n_vehicles)
    fig = Figure(figsize=(7.5, 7.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (("y_e", "cross-track $y_e$ [m]", range(n)),
            ("psi_e", r"course error $\psi_e = \psi_W - \theta$ [rad]", range(n)),
            ("delta_s", r"coordination $\Delta s$ [m]", range(1, n)))
    for ax, (name, label, who) in zip(axes, rows, strict=True):
        for i in who:
            ax.plot(traj.t, getattr(traj, name)[:, i], color=col[i], lw=1.4,
                    label=_vehicle_label(sc, i))
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t [s]")
    axes[0].set_title(f"Errors, backstepping on {sc.name} (cf. paper figs. 5, 7)")
    _legend(fig, axes)
    fig.savefig(out / f"s9_{sc.name}_errors.png", dpi=DPI)


def fig_speeds(sc: Scenario, traj: Trajectory, rec: Recording, out: FsPath) -> None:
    from matplotlib.figure import Figure

    n, col = sc.n_vehicles, _colors(sc.n_vehicles)
    auv = isinstance(sc.vehicle, AUV3DOF)
    fig = Figure(figsize=(7.5, 8.5 if auv else 6.0), layout="constrained")
    axes = fig.subplots(4 if auv else 2, 1, sharex=True)
    t = traj.t[:-1]  # the observations the controller saw, one per step
    v_t, r = rec.field("v"), rec.field("r")
    for i in range(n):
        axes[0].plot(traj.t, traj.v[:, i], color=col[i], lw=1.5,
                     label=f"{'surge u' if auv else 'speed v'}, {_vehicle_label(sc, i)}")
        if auv:
            axes[0].plot(t, v_t[:, i], ":", color=col[i], lw=1.5, label="total speed $v_t$")
        axes[0].plot(traj.t, traj.v_d[:, i], "--", color=col[i], lw=1.0, label="$v^d$")
        axes[1].plot(t, r[:, i], color=col[i], lw=1.3)
    axes[0].set_ylabel("speed [m/s]")
    axes[1].set_ylabel("yaw rate r [rad/s]")
    if auv:
        sway, beta = rec.field("sway"), rec.field("beta")
        for i in range(n):
            axes[2].plot(t, sway[:, i], color=col[i], lw=1.3)
            axes[3].plot(t, np.degrees(beta[:, i]), color=col[i], lw=1.3)
        axes[2].set_ylabel("sway v [m/s]")
        axes[3].set_ylabel(r"sideslip $\beta$ [deg]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.5)
    axes[-1].set_xlabel("time t [s]")
    axes[0].set_title(f"Speeds{', sway and sideslip' if auv else ''}, backstepping on "
                      f"{sc.name} (cf. paper fig. 6)")
    _legend(fig, axes[0], ncol=3)
    fig.savefig(out / f"s9_{sc.name}_speeds.png", dpi=DPI)


def fig_commands(sc: Scenario, traj: Trajectory, out: FsPath) -> None:
    from matplotlib.figure import Figure

    n, col = sc.n_vehicles, _colors(sc.n_vehicles)
    f_max, n_max = sc.vehicle.input_bounds()
    fig = Figure(figsize=(7.5, 5.5), layout="constrained")
    ax_f, ax_n = fig.subplots(2, 1, sharex=True)
    for i in range(n):
        ax_f.step(traj.t[:-1], traj.accel[:, i], where="post", color=col[i], lw=1.2,
                  label=_vehicle_label(sc, i))
        ax_n.step(traj.t[:-1], traj.yaw_rate[:, i], where="post", color=col[i], lw=1.2)
    for ax, bound in ((ax_f, f_max), (ax_n, n_max)):
        for s in (1, -1):
            ax.axhline(s * bound, color="0.5", ls=":", lw=1.0,
                       label="input bounds" if s == 1 else None)
        ax.grid(alpha=0.3)
    ax_f.set_ylabel("surge force F [N]")
    ax_n.set_ylabel(r"yaw torque $\Gamma$ [N m]" if isinstance(sc.vehicle, AUV3DOF)
                    else "yaw torque N [N m]")
    ax_n.set_xlabel("time t [s]")
    ax_f.set_title(f"Applied commands, backstepping on {sc.name}")
    _legend(fig, (ax_f, ax_n))
    fig.savefig(out / f"s9_{sc.name}_commands.png", dpi=DPI)


def fig_naive(sc: Scenario, ref: Trajectory, naive: Trajectory, out: FsPath) -> None:
    """Backstepping vs the naive kinematic law on the AUV: paths and formation error."""
    from matplotlib.figure import Figure

    n, col = sc.n_vehicles, _colors(sc.n_vehicles)
    fig = Figure(figsize=(7.5, 9.0), layout="constrained")
    ax_p, ax_e = fig.subplots(2, 1, height_ratios=(1.3, 1.0))
    sig = _path_sigma(sc, ref)
    for i in range(n):
        p = OffsetPath(sc.path, sc.offsets[i], i).at_sigma(sig)
        ax_p.plot(p.x, p.y, color="0.75", lw=1.0, label="desired paths" if i == 0 else None)
        ax_p.plot(ref.x[:, i], ref.y[:, i], color=col[i], lw=1.4,
                  label=f"backstepping, {_vehicle_label(sc, i)}")
        ax_p.plot(naive.x[:, i], naive.y[:, i], "--", color=col[i], lw=1.1,
                  label=f"naive law, {_vehicle_label(sc, i)}")
        ax_e.semilogy(ref.t, np.maximum(ref.formation_error[:, i], 1e-9), color=col[i],
                      lw=1.4)
        ax_e.semilogy(naive.t, np.maximum(naive.formation_error[:, i], 1e-9), "--",
                      color=col[i], lw=1.1)
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_xlabel("x [m] (east)")
    ax_p.set_ylabel("y [m] (north)")
    ax_p.grid(alpha=0.3)
    ax_e.set_xlabel("time t [s]")
    ax_e.set_ylabel("formation error (S7) [m] (log)")
    ax_e.grid(alpha=0.3, which="both")
    ax_p.set_title(f"{sc.name}: backstepping (solid) vs the naive kinematic law (dashed)")
    _legend(fig, ax_p, ncol=2)
    fig.savefig(out / f"s9_{sc.name}_naive.png", dpi=DPI)


def _summary(traj: Trajectory) -> dict[str, Any]:
    m = episode_metrics(traj)
    half = len(traj.t) // 2
    return {"formation_final": m["formation_final"],
            "formation_rms_last_half": m["formation_rms_last_half"],
            "formation_mean_last_half": float(traj.formation_error[half:].mean()),
            "terminated": traj.terminated, "metrics": m}


def make_figures(out: FsPath, presets: tuple[str, ...] = PRESETS, seed: int = 0
                 ) -> dict[str, Any]:
    """Run every preset, write its figures to ``out`` and return the measured metrics."""
    out.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {}
    for name in presets:
        sc = get_scenario(name)
        traj, rec = run(sc, seed=seed)
        _fig_paths(sc, traj, out, filename=f"s9_{name}_paths.png")
        fig_errors(sc, traj, out)
        fig_speeds(sc, traj, rec, out)
        fig_commands(sc, traj, out)
        entry = {"config_hash": config_hash(sc), "backstepping": _summary(traj)}
        if isinstance(sc.vehicle, AUV3DOF):
            naive, _ = run(sc, naive=True, seed=seed)
            fig_naive(sc, traj, naive, out)
            entry["naive"] = _summary(naive)
        record[name] = entry
    (out / "s9_metrics.json").write_text(
        json.dumps(_json_ready(record), indent=2, default=str, allow_nan=False) + "\n")
    return record


def table(record: dict[str, Any]) -> str:
    """Formation errors per preset and law (final: max over vehicles) [m]."""
    lines = [f"{'preset':<14} {'law':<13} {'final [m]':>11} {'RMS last half [m]':>18}"]
    for name, entry in record.items():
        for law in ("backstepping", "naive"):
            if law in entry:
                e = entry[law]
                lines.append(f"{name:<14} {law:<13} {e['formation_final']:>11.3g} "
                             f"{e['formation_rms_last_half']:>18.3g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m baselines.dynamics_figures [--out DIR] [--scenarios ...] [--seed S]``."""
    p = CommandParser(prog="python -m baselines.dynamics_figures",
                      description="Figures like the paper's figs. 4-7 for the S9 vehicle "
                                  "models (backstepping reference; naive law on the AUV).")
    p.add_argument("--out", default="dynamics_out", help="output folder")
    p.add_argument("--scenarios", nargs="+", default=list(PRESETS), choices=PRESETS,
                   help=f"presets (default: {' '.join(PRESETS)})")
    p.add_argument("--seed", type=int, default=0, help="seed (the presets start fixed)")
    args = p.parse_args(argv)

    def body() -> int:
        check_output_dir(args.out)
        require(("matplotlib",), "the figures")
        record = make_figures(FsPath(args.out), tuple(args.scenarios), args.seed)
        print(table(record))
        print(f"wrote the s9_* figures and s9_metrics.json to {args.out}/")
        return 0

    return run_command("dynamics_figures", body, args.debug)


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["PRESETS", "Recording", "make_figures", "run", "table"]
