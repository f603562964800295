"""Trajectory records and the S7 metrics every benchmark reports.

A :class:`Trajectory` holds one episode of one world: time (T+1,), per-vehicle
samples (T+1, N) at every step boundary and the commands applied over each step
(T, N). :func:`episode_metrics` turns it into the S7 numbers, per vehicle and per
fleet.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, fields
from pathlib import Path as FsPath

import numpy as np

from coordpf_env.paths import FloatArray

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

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0

    def to_csv(self, path: str | FsPath) -> None:
        """One row per step boundary and vehicle; commands are those applied after it."""
        names = [f.name for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)
                 and getattr(self, f.name).ndim == 2]
        steps, n = self.x.shape
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["step", "t", "vehicle", *names])
            for k in range(steps):
                for i in range(n):
                    row = []
                    for name in names:
                        arr = getattr(self, name)
                        row.append(repr(float(arr[k, i])) if k < arr.shape[0] else "")
                    w.writerow([k, repr(float(self.t[k])), i, *row])


def rms(values: FloatArray, axis: int = 0) -> FloatArray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(values), axis=axis))


def convergence_time(t: FloatArray, y_e: FloatArray, psi_e: FloatArray,
                     delta_s: FloatArray) -> float:
    """S7: first t after which every vehicle stays within the thresholds (inf if never)."""
    within = ((np.abs(y_e) < CONVERGED_Y_E) & (np.abs(psi_e) < CONVERGED_PSI_E)
              & (np.abs(delta_s) < CONVERGED_DELTA_S))
    ok = np.asarray(within.all(axis=1))
    if not ok[-1]:
        return math.inf
    bad = np.flatnonzero(~ok)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


def episode_metrics(traj: Trajectory) -> dict[str, float]:
    """The S7 set for one episode: fleet-level numbers plus per-vehicle entries.

    Keys (fleet level, RMS over time and vehicles unless said otherwise):
    ``formation_rms``, ``formation_rms_last_half``, ``formation_final`` (max over
    vehicles), ``y_e_rms``, ``y_e_rms_last_half``, ``psi_e_rms``,
    ``psi_e_rms_last_half``, ``delta_s_rms``, ``delta_s_final`` (max |.|),
    ``convergence_time`` [s], ``effort`` (sum over vehicles of the integral of
    a^2 + r^2), ``saturation_fraction``, ``return`` (sum of rewards over steps and
    agents), ``success`` (1 if converged within the horizon without termination);
    per vehicle ``formation_rms/i`` and ``formation_final/i``.
    """
    half = len(traj.t) // 2
    e = traj.formation_error
    out: dict[str, float] = {
        "formation_rms": float(rms(e.ravel())),
        "formation_rms_last_half": float(rms(e[half:].ravel())),
        "formation_final": float(np.max(e[-1])),
        "y_e_rms": float(rms(traj.y_e.ravel())),
        "y_e_rms_last_half": float(rms(traj.y_e[half:].ravel())),
        "psi_e_rms": float(rms(traj.psi_e.ravel())),
        "psi_e_rms_last_half": float(rms(traj.psi_e[half:].ravel())),
        "delta_s_rms": float(rms(traj.delta_s.ravel())),
        "delta_s_final": float(np.max(np.abs(traj.delta_s[-1]))),
        "convergence_time": convergence_time(traj.t, traj.y_e, traj.psi_e, traj.delta_s),
        "effort": float(np.sum(traj.accel**2 + traj.yaw_rate**2) * traj.dt),
        "saturation_fraction": float(np.mean(traj.saturated)) if traj.saturated.size else 0.0,
        "return": float(np.sum(traj.reward)),
    }
    out["success"] = float(math.isfinite(out["convergence_time"]) and not traj.terminated)
    for i in range(e.shape[1]):
        out[f"formation_rms/{i}"] = float(rms(e[:, i]))
        out[f"formation_final/{i}"] = float(e[-1, i])
    return out
