"""``coordpf tune``: a classical policy's gains tuned per scenario with Optuna (or Ray Tune).

    coordpf tune POLICY --scenario NAME [--trials N] [--cases K] [--out FILE]
                 [--objective formation_rms|formation_rms_last_half] [--effort-weight W]
                 [--last-half-weight W]
                 [--seed S] [--workers N | --ray [ADDRESS]] [--debug]

POLICY is ``lyapunov`` (the S5 law; on the S9 vehicle models the backstepping
controller built on it, whose S5 gains are the ones tuned) or ``ilos``; the gains searched
and their ranges are :data:`SPACES` (the coordination gain k_v is a scenario parameter,
S4, carried by the observation's v_d, not a policy gain, so it is not tuned).

Cases. Each trial runs the policy on the same K **training cases** of the scenario
(:func:`benchmarks.cases.training_case`): seeds below
:data:`benchmarks.cases.EVAL_SEED_MIN`, while every benchmark case's seed is at or above
it, so tuning never sees a benchmark episode. The objective is the mean over the cases
of the formation RMS (S7; or its last-half value), plus ``last_half_weight`` times the
mean last-half formation RMS (a steady-state term: gains tuned on the whole episode alone
may buy transient with a steady offset), plus ``effort_weight`` times the mean control
effort, plus the corridor width times the fraction of terminated episodes.

Search. Optuna's TPE sampler (multivariate, seeded), the default gains enqueued as the
first trial, so the result is never worse than the defaults on the training cases.
``--workers N`` evaluates N trials at a time in worker processes (ask N, evaluate, tell
them in order: the result depends on N, not on timing); ``--ray [ADDRESS]`` runs the
trials as Ray Tune trials through Ray Tune's Optuna searcher (the ``[tune]`` and
``[ray]`` extras; a local Ray, or the cluster at ADDRESS), at most N at a time, with the
same sampler: with one trial at a time it gives exactly the local search's trials.

Output: a tuned spec file (:mod:`baselines.tuned`; default ``tuned/<policy>/<scenario>.json``)
with the best gains, the objective, the training cases, every trial, the command and its
wall time. Load it as ``--policy lyapunov@FILE`` in ``coordpf eval``, ``coordpf bench``
and ``benchmarks.learners``.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from baselines.tuned import FORMAT, TUNABLE, inline_spec
from benchmarks.cases import (
    EVAL_SEED_MIN,
    SUITE_VERSION,
    TUNING_SEED,
    VERSION_DYNAMICS,
    VERSION_SCENARIOS,
    Case,
    training_case,
)
from coordpf_env.commandline import CommandParser, check_output_file, require, run_command
from coordpf_env.scenario import SCENARIOS, Scenario

#: the gains searched per policy: name -> (low, high, log scale); each inside its range
SPACES: dict[str, dict[str, tuple[float, float, bool]]] = {
    "lyapunov": {"k2": (0.05, 20.0, True), "k4": (0.05, 20.0, True),
                 "k_delta": (0.02, 5.0, True), "theta_a": (0.05, 1.5, False),
                 "gamma": (0.005, 10.0, True)},
    "ilos": {"delta": (0.3, 30.0, True), "sigma": (0.01, 5.0, True),
             "k_psi": (0.05, 20.0, True), "k4": (0.05, 20.0, True)},
}
#: objectives: the S7 metric averaged over the training cases
OBJECTIVES = ("formation_rms", "formation_rms_last_half")
DEFAULT_TRIALS = 60
DEFAULT_CASES = 6
#: ``--ray`` with no address: a new local Ray
RAY_LOCAL = "local"


def find_scenario(name: str) -> Scenario:
    """A scenario of the latest suite (full or dynamics, conditions included) or a preset."""
    for table in (VERSION_SCENARIOS[SUITE_VERSION], VERSION_DYNAMICS[SUITE_VERSION], SCENARIOS):
        if name in table:
            return table[name]
    allowed = sorted({*VERSION_SCENARIOS[SUITE_VERSION], *VERSION_DYNAMICS[SUITE_VERSION],
                      *SCENARIOS})
    raise ValueError(f"--scenario {name!r}: not a suite {SUITE_VERSION} scenario or preset; "
                     f"allowed: {allowed}")


def default_gains(policy: str, scenario: Scenario) -> dict[str, float]:
    """The searched gains' values in the policy the plain spec ``policy`` loads."""
    from agents.policies import load_policy

    p: Any = load_policy(policy, scenario)
    gains = p.gains.s5 if hasattr(p.gains, "s5") else p.gains  # backstepping: its S5 gains
    return {k: float(getattr(gains, k)) for k in SPACES[policy]}


@dataclass(frozen=True)
class Objective:
    """What a trial scores: a policy's gains on the training cases of one scenario."""

    policy: str
    scenario_name: str
    cases: int = DEFAULT_CASES
    metric: str = "formation_rms"
    effort_weight: float = 0.0
    last_half_weight: float = 0.0
    master_seed: int = TUNING_SEED

    def __post_init__(self) -> None:
        if self.policy not in TUNABLE:
            raise ValueError(f"POLICY must be one of {list(TUNABLE)}, got {self.policy!r}")
        if self.metric not in OBJECTIVES:
            raise ValueError(f"--objective must be one of {list(OBJECTIVES)}, got {self.metric!r}")
        if isinstance(self.cases, bool) or not isinstance(self.cases, int) or self.cases < 1:
            raise ValueError(f"--cases must be an integer >= 1, got {self.cases!r}")
        for flag, w in (("--effort-weight", self.effort_weight),
                        ("--last-half-weight", self.last_half_weight)):
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0.0):
                raise ValueError(f"{flag} must be a finite number >= 0, got {w!r}")

    def training_cases(self) -> tuple[Case, ...]:
        sc = find_scenario(self.scenario_name)
        return tuple(training_case(self.scenario_name, sc, i, self.master_seed)
                     for i in range(self.cases))

    def __call__(self, gains: dict[str, float]) -> float:
        """The objective of ``gains`` (lower is better)."""
        from benchmarks.suite import Job, run_job

        sc = find_scenario(self.scenario_name)
        spec = inline_spec(self.policy, gains)
        results = run_job(Job(spec, 0, spec, sc, self.training_cases()))
        metric = np.mean([r.metrics[self.metric] for r in results])
        effort = np.mean([r.metrics["effort"] for r in results])
        terminated = np.mean([r.terminated for r in results])
        value = float(metric + self.effort_weight * effort + sc.corridor * terminated)
        if self.last_half_weight:  # only where asked (0 x a non-finite last half is NaN)
            value += self.last_half_weight * float(
                np.mean([r.metrics["formation_rms_last_half"] for r in results]))
        return value if math.isfinite(value) else float(sc.corridor * 10.0)

    def describe(self) -> dict[str, Any]:
        return {"metric": self.metric, "effort_weight": self.effort_weight,
                "last_half_weight": self.last_half_weight,
                "terminated_penalty": "corridor x fraction of terminated cases",
                "cases": self.cases, "master_seed": self.master_seed,
                "seeds": [c.seed for c in self.training_cases()],
                "seed_range": [0, EVAL_SEED_MIN]}


def _distributions(policy: str) -> dict[str, Any]:
    import optuna

    return {k: optuna.distributions.FloatDistribution(lo, hi, log=log)
            for k, (lo, hi, log) in SPACES[policy].items()}


def _sampler(seed: int) -> Any:
    import optuna

    return optuna.samplers.TPESampler(seed=seed, multivariate=True)


def _score(objective: Objective, gains: dict[str, float]) -> float:
    """A worker's trial (top level, so worker processes can run it)."""
    return objective(gains)


Trial = tuple[dict[str, float], float]


def search_local(objective: Objective, trials: int, seed: int, workers: int = 1,
                 progress: Callable[[int, float], None] | None = None) -> list[Trial]:
    """Optuna TPE over :data:`SPACES`, ``workers`` trials at a time; every (gains, value)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    dist = _distributions(objective.policy)
    study = optuna.create_study(direction="minimize", sampler=_sampler(seed))
    study.enqueue_trial(default_gains(objective.policy, find_scenario(objective.scenario_name)))
    out: list[Trial] = []
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        while len(out) < trials:
            batch = [study.ask(dist) for _ in range(min(workers, trials - len(out)))]
            params = [{k: float(v) for k, v in t.params.items()} for t in batch]
            if pool is None:
                values = [objective(p) for p in params]
            else:
                values = list(pool.map(_score, [objective] * len(params), params))
            for t, p, v in zip(batch, params, values, strict=True):
                study.tell(t, v)
                out.append((p, v))
                if progress is not None:
                    progress(len(out), min(val for _, val in out))
    finally:
        if pool is not None:
            pool.shutdown()
    return out


# --- coordpf tune --ray: the trials as Ray Tune trials (the [ray] and [tune] extras)
def _ray_trial(config: dict[str, float], objective: Objective) -> None:
    from ray import tune

    tune.report({"objective": objective({k: float(v) for k, v in config.items()})})


def search_ray(objective: Objective, trials: int, seed: int, workers: int = 1,
               address: str = RAY_LOCAL, storage: str | None = None) -> list[Trial]:
    """The search of :func:`search_local` as Ray Tune trials (Ray Tune's ``OptunaSearch``
    with the same sampler, space and first trial), at most ``workers`` at a time, on a
    local Ray (``address == RAY_LOCAL``) or the cluster at ``address``."""
    import tempfile

    try:
        import ray
        from ray import tune
        from ray.tune.search import ConcurrencyLimiter
        from ray.tune.search.optuna import OptunaSearch
    except ImportError:
        raise ValueError("--ray needs ray[tune]: pip install 'coordpf[ray,tune]'") from None
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    first = default_gains(objective.policy, find_scenario(objective.scenario_name))
    started = not ray.is_initialized()
    if started:  # "local" always starts a new local Ray (never joins a cluster by accident)
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        searcher = OptunaSearch(space=_distributions(objective.policy), metric="objective",
                                mode="min", sampler=_sampler(seed), points_to_evaluate=[first])
        limited = ConcurrencyLimiter(searcher, max_concurrent=workers)
        trainable = tune.with_resources(tune.with_parameters(_ray_trial, objective=objective),
                                        {"cpu": 1})
        with tempfile.TemporaryDirectory(prefix="coordpf-tune-") as tmp:
            tuner = tune.Tuner(
                trainable,
                tune_config=tune.TuneConfig(search_alg=limited, num_samples=trials),
                run_config=tune.RunConfig(storage_path=storage or tmp, name="coordpf_tune",
                                          verbose=0))
            grid = tuner.fit()
            rows = []
            for r in grid:
                if r.error is not None:
                    raise ValueError(f"a Ray Tune trial failed: {r.error}")
                rows.append((r.metrics["trial_id"],
                             {k: float(v) for k, v in r.config.items()},
                             float(r.metrics["objective"])))
    finally:
        if started:
            ray.shutdown()
    rows.sort(key=lambda row: row[0])  # trial ids are assigned in order of creation
    return [(g, v) for _, g, v in rows]
# --- end --ray


def software() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for name in ("coordpf", "numpy", "optuna", "ray"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def tuned_document(objective: Objective, trials: list[Trial], search: dict[str, Any],
                   command: str, wall_s: float) -> dict[str, Any]:
    """The tuned spec file's content (:data:`baselines.tuned.FORMAT`)."""
    best = min(range(len(trials)), key=lambda k: trials[k][1])
    gains, value = trials[best]
    return {
        "format": FORMAT, "policy": objective.policy, "scenario": objective.scenario_name,
        "gains": gains, "spec": inline_spec(objective.policy, gains),
        "objective": {**objective.describe(), "value": value, "default_value": trials[0][1],
                      "ratio_to_default": value / trials[0][1] if trials[0][1] else None,
                      "best_trial": best},
        "search": search, "command": command, "wall_s": round(wall_s, 1),
        "software": software(),
        "trials": [{"gains": g, "objective": v} for g, v in trials],
    }


# --------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="coordpf tune", description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("policy", metavar="POLICY", help=f"one of {list(TUNABLE)}")
    p.add_argument("--scenario", required=True, help="suite scenario or preset name")
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                   help=f"trials (default {DEFAULT_TRIALS}; the first is the default gains)")
    p.add_argument("--cases", type=int, default=DEFAULT_CASES,
                   help=f"training cases per trial (default {DEFAULT_CASES})")
    p.add_argument("--objective", default="formation_rms", choices=OBJECTIVES,
                   help="S7 metric averaged over the cases (default formation_rms)")
    p.add_argument("--effort-weight", type=float, default=0.0,
                   help="adds this times the mean control effort to the objective (default 0)")
    p.add_argument("--last-half-weight", type=float, default=0.0,
                   help="adds this times the mean last-half formation RMS (a steady-state "
                        "term) to the objective (default 0)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--workers", type=int, default=1,
                   help="trials evaluated at a time (processes, or Ray Tune's concurrency)")
    p.add_argument("--ray", nargs="?", const=RAY_LOCAL, default=None, metavar="ADDRESS",
                   help="run the trials with Ray Tune on a local Ray or the cluster at ADDRESS")
    p.add_argument("--out", type=FsPath, default=None,
                   help="tuned spec file (default tuned/<policy>/<scenario>.json)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``coordpf tune``."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    a = build_parser().parse_args(args_list)

    def body() -> int:
        require(("optuna",), "coordpf tune")
        if a.trials < 1:
            raise ValueError(f"--trials must be an integer >= 1, got {a.trials}")
        if a.workers < 1:
            raise ValueError(f"--workers must be an integer >= 1, got {a.workers}")
        if a.seed < 0:
            raise ValueError(f"--seed must be an integer >= 0, got {a.seed}")
        objective = Objective(a.policy, a.scenario, a.cases, a.objective, a.effort_weight,
                              a.last_half_weight)
        sc = find_scenario(a.scenario)
        default_gains(a.policy, sc)  # the policy must act on this scenario (ilos: kinematic)
        out = a.out or FsPath("tuned") / a.policy / f"{a.scenario}.json"
        check_output_file(out, "--out")
        t0 = time.perf_counter()

        def progress(k: int, best: float) -> None:
            if not a.quiet:
                print(f"coordpf tune: trial {k}/{a.trials}, best objective {best:.6g}",
                      file=sys.stderr, flush=True)

        if a.ray is not None:
            trials = search_ray(objective, a.trials, a.seed, a.workers, a.ray)
        else:
            trials = search_local(objective, a.trials, a.seed, a.workers, progress)
        wall = time.perf_counter() - t0
        search = {"library": "optuna", "sampler": "TPESampler(multivariate=True)",
                  "seed": a.seed, "trials": a.trials, "workers": a.workers,
                  "ray": a.ray, "space": {k: {"low": lo, "high": hi, "log": log}
                                          for k, (lo, hi, log) in SPACES[a.policy].items()}}
        doc = tuned_document(objective, trials, search,
                             shlex.join(["coordpf", "tune", *args_list]), wall)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1) + "\n")
        o = doc["objective"]
        print(f"coordpf tune: {a.policy} on {a.scenario}: objective {o['value']:.6g} "
              f"({o['ratio_to_default']:.3f} x the default gains' {o['default_value']:.6g}) "
              f"in {wall:.1f} s -> {out}\n  {doc['spec']}")
        return 0

    return run_command("coordpf tune", body, "--debug" in args_list)


__all__ = ["OBJECTIVES", "Objective", "SPACES", "default_gains", "find_scenario", "main",
           "search_local", "search_ray", "tuned_document"]

if __name__ == "__main__":
    sys.exit(main())
