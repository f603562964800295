"""Trajectory records and the S7 metrics every benchmark reports.

A :class:`Trajectory` holds one episode of one world: time (T+1,), per-vehicle
samples (T+1, N) at every step boundary and the commands applied over each step
(T, N). :func:`episode_metrics` turns it into the S7 numbers, per vehicle and per
fleet.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields
from pathlib import Path as FsPath

import numpy as np

from coordpf_env.arraytypes import FloatArray

#: S7 convergence thresholds (also the "converged" criterion of the tests).
CONVERGED_Y_E = 0.1  # m
CONVERGED_PSI_E = 0.05  # rad
CONVERGED_DELTA_S = 0.1  # m


@dataclass
class Trajectory:
    """One episode of one world. Samples: (T+1, N); commands and rewards: (T, N)."""

    t: FloatArray
    x: FloatArray
    y: FloatArray
    psi: FloatArray
    v: FloatArray
    s_e: FloatArray
    y_e: FloatArray
    psi_e: FloatArray
    delta_s: FloatArray
    v_d: FloatArray
    formation_error: FloatArray
    target_x: FloatArray
    target_y: FloatArray
    accel: FloatArray  # applied (clipped) commands
    yaw_rate: FloatArray
    saturated: np.ndarray  # bool: a command component at its bound
    reward: FloatArray
    terminated: bool = False
    truncated: bool = False
    #: the realised operating conditions (S8) at each step boundary, (T+1, N) each, keyed
    #: as in the infos (:meth:`coordpf_env.infos.InfoSchema.conditions`); empty without them
    conditions: dict[str, FloatArray] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0

    def to_csv(self, path: str | FsPath) -> None:
        """One row per step boundary and vehicle; commands are those applied after it."""
        columns = {f.name: getattr(self, f.name) for f in fields(self)
                   if isinstance(getattr(self, f.name), np.ndarray)
                   and getattr(self, f.name).ndim == 2}
        columns.update(self.conditions)
        names = list(columns)
        steps, n = self.x.shape
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["step", "t", "vehicle", *names])
            for k in range(steps):
                for i in range(n):
                    row = []
                    for name in names:
                        arr = columns[name]
                        row.append(repr(float(arr[k, i])) if k < arr.shape[0] else "")
                    w.writerow([k, repr(float(self.t[k])), i, *row])


def rms(values: FloatArray, axis: int = 0) -> FloatArray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(values), axis=axis))


def _settled_mask(y_e: FloatArray, psi_e: FloatArray, delta_s: FloatArray) -> np.ndarray:
    """(T+1, N) bool: each vehicle inside the S7 thresholds at each sample."""
    return ((np.abs(y_e) < CONVERGED_Y_E) & (np.abs(psi_e) < CONVERGED_PSI_E)
            & (np.abs(delta_s) < CONVERGED_DELTA_S))


def _first_settled(t: FloatArray, ok: np.ndarray) -> float:
    """First t after which ``ok`` (T+1,) holds to the end (inf if it fails at the end)."""
    if not ok[-1]:
        return math.inf
    bad = np.flatnonzero(~ok)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


def convergence_time(t: FloatArray, y_e: FloatArray, psi_e: FloatArray,
                     delta_s: FloatArray) -> float:
    """S7: first t after which every vehicle stays within the thresholds (inf if never)."""
    return _first_settled(t, np.asarray(_settled_mask(y_e, psi_e, delta_s).all(axis=1)))


#: Per-vehicle S7 metrics (``name/i`` keys of :func:`episode_metrics`).
PER_VEHICLE = ("formation_rms", "formation_rms_last_half", "formation_final", "y_e_rms",
               "y_e_rms_last_half", "psi_e_rms", "psi_e_rms_last_half", "delta_s_rms",
               "delta_s_final", "convergence_time", "effort", "saturation_fraction")


def _per_vehicle(traj: Trajectory) -> dict[str, FloatArray]:
    """Every S7 metric of every vehicle, (N,) each."""
    half = len(traj.t) // 2
    ok = _settled_mask(traj.y_e, traj.psi_e, traj.delta_s)
    n = traj.x.shape[1]
    sat = traj.saturated
    return {
        "formation_rms": rms(traj.formation_error),
        "formation_rms_last_half": rms(traj.formation_error[half:]),
        "formation_final": traj.formation_error[-1].astype(np.float64),
        "y_e_rms": rms(traj.y_e),
        "y_e_rms_last_half": rms(traj.y_e[half:]),
        "psi_e_rms": rms(traj.psi_e),
        "psi_e_rms_last_half": rms(traj.psi_e[half:]),
        "delta_s_rms": rms(traj.delta_s),
        "delta_s_final": np.abs(traj.delta_s[-1]).astype(np.float64),
        "convergence_time": np.array([_first_settled(traj.t, ok[:, i]) for i in range(n)]),
        "effort": np.sum(traj.accel**2 + traj.yaw_rate**2, axis=0) * traj.dt,
        "saturation_fraction": (np.mean(sat, axis=0) if sat.size else np.zeros(n)),
    }


def separation(x: FloatArray, y: FloatArray) -> FloatArray:
    """S10: d_min(t) = min over i != j of |p_i - p_j| (T+1,) [m] for positions (T+1, N)
    (inf for a fleet of one)."""
    n = x.shape[1]
    if n < 2:
        return np.full(x.shape[0], math.inf)
    i, j = np.triu_indices(n, k=1)
    return np.min(np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]), axis=1)


def episode_metrics(traj: Trajectory, separation_radius: float = 0.0) -> dict[str, float]:
    """The S7 set for one episode: fleet-level numbers plus every metric per vehicle.

    Fleet keys (RMS pooled over time and the vehicles it covers): ``formation_rms``,
    ``formation_rms_last_half``, ``formation_final`` (max over vehicles), ``y_e_rms``,
    ``y_e_rms_last_half``, ``psi_e_rms``, ``psi_e_rms_last_half``; the coordination
    metrics ``delta_s_rms`` and ``delta_s_final`` (max |.|) run over the **followers
    only** (the leader's Delta s is 0 by definition; 0 for a fleet of one);
    ``convergence_time`` [s] (every vehicle settled), ``effort`` (sum over vehicles of
    the integral of a^2 + r^2), ``saturation_fraction`` (the vehicles' mean fraction of
    steps with a command at a bound), ``return`` (sum of rewards over steps and agents), ``success``
    (1 if converged within the horizon without termination); ``min_separation`` [m]
    (min over t of :func:`separation`) and ``separation_losses`` (steps with d_min <
    ``separation_radius``, the scenario's ``separation``; 0 when it is 0). Per vehicle ``i``:
    ``<name>/i`` for every name of :data:`PER_VEHICLE` (the leader's ``delta_s_*/0``
    is 0) and ``return/i``.
    """
    half = len(traj.t) // 2
    e = traj.formation_error
    followers = traj.delta_s[:, 1:]
    out: dict[str, float] = {
        "formation_rms": float(rms(e.ravel())),
        "formation_rms_last_half": float(rms(e[half:].ravel())),
        "formation_final": float(np.max(e[-1])),
        "y_e_rms": float(rms(traj.y_e.ravel())),
        "y_e_rms_last_half": float(rms(traj.y_e[half:].ravel())),
        "psi_e_rms": float(rms(traj.psi_e.ravel())),
        "psi_e_rms_last_half": float(rms(traj.psi_e[half:].ravel())),
        "delta_s_rms": float(rms(followers.ravel())) if followers.size else 0.0,
        "delta_s_final": float(np.max(np.abs(followers[-1]))) if followers.size else 0.0,
        "convergence_time": convergence_time(traj.t, traj.y_e, traj.psi_e, traj.delta_s),
        "effort": float(np.sum(traj.accel**2 + traj.yaw_rate**2) * traj.dt),
        "saturation_fraction": float(np.mean(traj.saturated)) if traj.saturated.size else 0.0,
        "return": float(np.sum(traj.reward)),
    }
    out["success"] = float(math.isfinite(out["convergence_time"]) and not traj.terminated)
    d_min = separation(traj.x, traj.y)
    out["min_separation"] = float(np.min(d_min))
    out["separation_losses"] = float(np.count_nonzero(d_min < separation_radius))
    per = _per_vehicle(traj)
    returns = np.sum(traj.reward, axis=0)
    for i in range(e.shape[1]):
        for name in PER_VEHICLE:
            out[f"{name}/{i}"] = float(per[name][i])
        out[f"return/{i}"] = float(returns[i])
    return out
