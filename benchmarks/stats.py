"""Benchmark statistics, numpy only: bootstrap means, IQM, probability of improvement.

Scores are (runs, tasks) arrays: one row per training run (one row for a
deterministic controller), one column per task, where a task is one evaluation case;
every column carries a group label, its scenario. Following Agarwal et al. (2021),
"Deep RL at the edge of the statistical precipice" (the rliable library):

- Point estimates: the mean over cases (runs averaged); the interquartile mean (IQM),
  the mean of the middle 50% of all runs x cases scores pooled.
- Intervals: 95% percentile intervals of the **stratified bootstrap**. rliable
  resamples the runs with replacement within each task; because the cases are
  themselves a sample of initial conditions, each replicate here also resamples the
  cases within each scenario (``tasks=True``, the default). With one run and one
  scenario this is the plain percentile bootstrap over cases (:func:`bootstrap_mean`);
  ``tasks=False`` is rliable's ``StratifiedBootstrap`` exactly.
- Probability of improvement P(X < Y) for a lower-is-better metric: per case, the
  Mann-Whitney statistic over all pairs of runs of X and of Y on that case (ties count
  1/2), averaged over the cases of a scenario, then over scenarios. The comparison is
  paired: a replicate resamples the same cases for X and Y, and their runs
  independently.

Every bootstrap draws from its own seeded ``np.random.Generator``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

#: default number of bootstrap replicates and confidence level
N_BOOT = 2000
CONFIDENCE = 0.95

Statistic = Callable[[np.ndarray], np.ndarray]
ArrayLike = Sequence[float] | Sequence[Sequence[float]] | np.ndarray


class Estimate(NamedTuple):
    """A point estimate and its confidence interval."""

    value: float
    low: float
    high: float


# --------------------------------------------------------------------------- checks
def _as_1d(name: str, x: ArrayLike) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array of scores, got shape {arr.shape}")
    if np.isnan(arr).any():
        raise ValueError(f"{name} must not contain NaN, got {arr.tolist()}")
    return arr


def _as_runs_tasks(name: str, x: ArrayLike) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty (runs, tasks) array, got shape {arr.shape}")
    if np.isnan(arr).any():
        raise ValueError(f"{name} must not contain NaN")
    return arr


def _check_boot(n_boot: int, confidence: float) -> None:
    if not isinstance(n_boot, int | np.integer) or isinstance(n_boot, bool) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1, got {n_boot!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")


def _group_index(groups: Sequence[int | str] | np.ndarray | None, t: int) -> np.ndarray:
    """Integer group id per task (all zero for ``None``)."""
    if groups is None:
        return np.zeros(t, dtype=int)
    g = np.asarray(groups)
    if g.shape != (t,):
        raise ValueError(f"groups must hold one label per task ({t}), got shape {g.shape}")
    return np.unique(g, return_inverse=True)[1].reshape(t)


def _interval(point: float, reps: np.ndarray, confidence: float) -> Estimate:
    """Percentile interval of bootstrap replicates (order statistics if any is infinite)."""
    alpha = (1.0 - confidence) / 2.0
    if np.isinf(reps).any():
        s = np.sort(reps)
        lo = s[int(np.floor(alpha * (len(s) - 1)))]
        hi = s[int(np.ceil((1.0 - alpha) * (len(s) - 1)))]
        return Estimate(float(point), float(lo), float(hi))
    lo, hi = np.percentile(reps, [100.0 * alpha, 100.0 * (1.0 - alpha)])
    return Estimate(float(point), float(lo), float(hi))


# --------------------------------------------------------------------------- statistics
def batch_iqm(samples: np.ndarray) -> np.ndarray:
    """IQM of each replicate, ``samples`` (B, ...) -> (B,), trailing entries pooled: the
    mean after cutting ``floor(n/4)`` sorted scores from each end (as
    ``scipy.stats.trim_mean(x, 0.25)``, which rliable uses)."""
    flat = np.sort(samples.reshape(samples.shape[0], -1), axis=1)
    k = int(0.25 * flat.shape[1])
    return flat[:, k: flat.shape[1] - k].mean(axis=1)


def batch_mean(samples: np.ndarray) -> np.ndarray:
    """Mean of each replicate: ``samples`` (B, ...) -> (B,)."""
    return samples.reshape(samples.shape[0], -1).mean(axis=1)


def iqm(x: ArrayLike) -> float:
    """Interquartile mean of all scores in ``x`` (any shape, pooled)."""
    arr = _as_1d("x", np.ravel(np.asarray(x, dtype=np.float64)))
    return float(batch_iqm(arr[None])[0])


def bootstrap_mean(x: ArrayLike, n_boot: int = N_BOOT, confidence: float = CONFIDENCE,
                   seed: int = 0) -> Estimate:
    """Mean over cases with its percentile-bootstrap interval (cases resampled)."""
    arr = _as_1d("x", x)
    _check_boot(n_boot, confidence)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, arr.size, size=(n_boot, arr.size))
    return _interval(float(arr.mean()), arr[idx].mean(axis=1), confidence)


# --------------------------------------------------------------------------- bootstrap
def stratified_indices(shape: tuple[int, int], groups: np.ndarray, rng: np.random.Generator,
                       n_boot: int, tasks: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (rows, cols), each (n_boot, runs, tasks), of stratified replicates.

    Column j of a replicate is a task drawn with replacement from j's own group
    (``tasks=True``; else task j itself); its runs are drawn with replacement among
    the runs of that task, independently per task and replicate.
    """
    r, t = shape
    cols = np.broadcast_to(np.arange(t), (n_boot, t)).copy()
    if tasks:
        for g in np.unique(groups):
            members = np.flatnonzero(groups == g)
            cols[:, members] = members[rng.integers(0, members.size, size=(n_boot, members.size))]
    rows = rng.integers(0, r, size=(n_boot, r, t)) if r > 1 else np.zeros((n_boot, 1, t), int)
    return rows, np.broadcast_to(cols[:, None, :], rows.shape)


def stratified_bootstrap(scores: ArrayLike, statistic: Statistic = batch_iqm,
                         groups: Sequence[int | str] | np.ndarray | None = None,
                         n_boot: int = N_BOOT, confidence: float = CONFIDENCE, seed: int = 0,
                         tasks: bool = True) -> Estimate:
    """``statistic`` of (runs, tasks) scores with its stratified-bootstrap interval.

    Args:
        scores: (runs, tasks) array.
        statistic: maps replicates (B, runs, tasks) to (B,), e.g. :func:`batch_iqm`.
        groups: a label per task (its scenario); ``None``: one group.
        n_boot, confidence, seed: replicates, level and the generator's seed.
        tasks: also resample the tasks within each group (see module docstring).
    """
    arr = _as_runs_tasks("scores", scores)
    g = _group_index(groups, arr.shape[1])
    _check_boot(n_boot, confidence)
    rows, cols = stratified_indices(arr.shape, g, np.random.default_rng(seed), n_boot, tasks)
    return _interval(float(statistic(arr[None])[0]), statistic(arr[rows, cols]), confidence)


def iqm_ci(scores: ArrayLike, groups: Sequence[int | str] | np.ndarray | None = None,
           n_boot: int = N_BOOT, confidence: float = CONFIDENCE, seed: int = 0,
           tasks: bool = True) -> Estimate:
    """IQM over runs x tasks with its 95% stratified-bootstrap interval."""
    return stratified_bootstrap(scores, batch_iqm, groups, n_boot, confidence, seed, tasks)


def mean_ci(scores: ArrayLike, groups: Sequence[int | str] | np.ndarray | None = None,
            n_boot: int = N_BOOT, confidence: float = CONFIDENCE, seed: int = 0,
            tasks: bool = True) -> Estimate:
    """Mean over runs x tasks with its 95% stratified-bootstrap interval."""
    return stratified_bootstrap(scores, batch_mean, groups, n_boot, confidence, seed, tasks)


# --------------------------------------------------------------------------- improvement
def prob_less(x: ArrayLike, y: ArrayLike) -> float:
    """Mann-Whitney P(X < Y) over all pairs of two 1-D samples, ties counted 1/2."""
    xa, ya = _as_1d("x", x)[:, None], _as_1d("y", y)[None, :]
    return float(np.mean((xa < ya) + 0.5 * (xa == ya)))


def _poi(x: np.ndarray, y: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per-task P(X < Y) of replicates x (B, Rx, T) and y (B, Ry, T), weighted over tasks."""
    xa, ya = x[:, :, None, :], y[:, None, :, :]
    per_task = np.mean((xa < ya) + 0.5 * (xa == ya), axis=(1, 2))  # (B, T)
    return per_task @ weights


def probability_of_improvement(x: ArrayLike, y: ArrayLike,
                               groups: Sequence[int | str] | np.ndarray | None = None,
                               n_boot: int = N_BOOT, confidence: float = CONFIDENCE,
                               seed: int = 0, tasks: bool = True) -> Estimate:
    """P(X < Y) for a lower-is-better metric (pass negated scores for higher-is-better).

    Args:
        x: (runs_x, tasks) scores of the candidate (e.g. PPO training seeds x cases).
        y: (runs_y, tasks) scores of the baseline on the same tasks (one row for a
            deterministic controller).
        groups: a label per task (its scenario); the per-task probabilities are
            averaged within each group, then over groups. ``None``: one group.
        n_boot, confidence, seed, tasks: the paired stratified bootstrap.
    """
    xa = _as_runs_tasks("x", x)
    ya = _as_runs_tasks("y", y)
    if xa.shape[1] != ya.shape[1]:
        raise ValueError(f"x and y must score the same tasks, got {xa.shape[1]} and "
                         f"{ya.shape[1]} columns")
    t = xa.shape[1]
    g = _group_index(groups, t)
    _check_boot(n_boot, confidence)
    counts = np.bincount(g)
    weights = 1.0 / (counts[g] * len(counts))  # (T,): equal weight per group
    rng = np.random.default_rng(seed)
    rx, cols = stratified_indices(xa.shape, g, rng, n_boot, tasks)
    ry = rng.integers(0, ya.shape[0], size=(n_boot, ya.shape[0], t))
    cy = np.broadcast_to(cols[:, :1, :], ry.shape)
    point = float(_poi(xa[None], ya[None], weights)[0])
    return _interval(point, _poi(xa[rx, cols], ya[ry, cy], weights), confidence)


__all__ = ["CONFIDENCE", "Estimate", "N_BOOT", "Statistic", "batch_iqm", "batch_mean",
           "bootstrap_mean", "iqm", "iqm_ci", "mean_ci", "prob_less",
           "probability_of_improvement", "stratified_bootstrap", "stratified_indices"]
