"""``coordpf bench``: every policy on the same held-out cases, with statistics and figures.

    coordpf bench [--suite full|mini|dynamics|comm] [--suite-version v1|v2] [--policy lyapunov]
                  [--policy lyapunov:gamma=0.1]
                  [--policy runs/NAME ...] [--policy ppo=runs/a,runs/b,runs/c] [--floors]
                  [--out bench_out/] [--workers K | --ray [ADDRESS]] [--seed S] [--trust]
                  [--debug]

Paired evaluation: each policy runs every case of :func:`benchmarks.cases.build_suite`
(same scenarios, same initial conditions). One job is one (policy run, scenario) pair:
all cases of the scenario are simulated together as the worlds of one
:class:`~coordpf_env.task.FleetTask` (the env's step rules; per case it reproduces
:func:`coordpf_env.simulate.simulate`: both are the one episode loop,
:func:`coordpf_env.episode.run_episodes`) and scored with
:func:`~coordpf_env.metrics.episode_metrics` (S7). Jobs run in a
``ProcessPoolExecutor``, or with ``--ray [ADDRESS]`` as Ray tasks (a local Ray, or a
cluster to scale out); a job's result depends only on the job, so the output does
not depend on the worker count, the order or where the jobs ran.

A policy spec is ``lyapunov`` / ``lyapunov:gamma=0.1,k2=2`` (the S5 controller with
gain overrides), ``ilos`` / ``ilos:delta=5`` (integral LOS, :mod:`baselines.ilos`),
``lyapunov@tuned`` / ``ilos@FILE`` (tuned gains, :mod:`baselines.tuned`), ``mpc`` /
``mpc:current=blind`` (the NMPC oracle, :mod:`baselines.mpc`; it reads the simulator
state too, which :func:`attach_state` gives it),
``zero``, ``random`` (seeded per case), ``ppo`` (the shipped :data:`PRETRAINED` policy),
a training run folder, or ``NAME=RUN1,RUN2,...``: several training seeds of one
configuration, aggregated as a group (IQM with stratified
bootstrap, probability of improvement over the reference, see
:mod:`benchmarks.stats`).

Outputs in ``--out``: ``results.md`` (tables), ``cases.csv`` (every per-case number,
byte-identical between runs), ``results.json`` (aggregates, versions, seeds, config
hashes), ``bars_<metric>.png``, ``curves_<scenario>.png`` and
``trajectories_<scenario>.png``; from suite v2 on also a ``condition`` column in
``cases.csv``, per-condition aggregates and ``bars_conditions_<metric>.png``.

Observation layouts: a scenario with a sigma_1 link appends the age of information to
the observation (:func:`coordpf_env.observation.observation_names`). A policy that
reads a shorter layout (a PPO model trained without the field, a controller built for
the base layout) gets the leading columns it was built for (:class:`LayoutAdapter`):
the extras come after the base layout, and the link still acts through the delta_s
and v_d it perturbs. A trained policy that :func:`agents.policies.load_policy` refuses
for a conditioned scenario's layout is loaded for the same scenario without its
conditions (:func:`load_for`), so a policy trained in the ideal world is benchmarked
under every condition.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from agents.policies import (
    PRETRAINED,
    TrainedPolicy,
    acting_scenario,
    fit_layout,
    load_for,
    load_policy,
    needed_modules,
    resolve_spec,
)
from benchmarks import stats
from benchmarks.cases import (
    MASTER_SEED,
    SUITE_VERSION,
    SUITE_VERSIONS,
    SUITES,
    Case,
    build_suite,
    has_condition_axis,
)
from benchmarks.records import METRICS, PLOT_CASES, CaseResult, PolicyEntry
from benchmarks.report import aggregate, write_cases_csv, write_markdown
from coordpf_env.commandline import (
    CommandParser,
    check_output_dir,
    check_ray_address,
    require,
    run_command,
    wants_debug,
)
from coordpf_env.core import FleetCore, FleetState
from coordpf_env.episode import run_episodes
from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.policy import Policy, RandomPolicy
from coordpf_env.scenario import SCENARIOS, Scenario, config_hash, scenario_dict
from coordpf_env.task import FleetTask

REFERENCE = "lyapunov"
DEFAULT_POLICIES = ("lyapunov", "lyapunov:gamma=0.1")
#: the dynamics suite's defaults: the S9 reference (backstepping on S5 with gamma = 0.1,
#: :class:`baselines.backstepping.BacksteppingGains`) and the same with the paper's gamma
DYNAMICS_POLICIES = ("lyapunov", "lyapunov:gamma=1")
FLOORS = ("zero", "random")

#: points kept of each error-over-time series
CURVE_POINTS = 400
N_BOOT = stats.N_BOOT
SOFTWARE = ("coordpf", "numpy", "gymnasium", "pettingzoo", "stable-baselines3", "torch",
            "matplotlib", "tqdm", "ray")


# --------------------------------------------------------------------------- policies
def parse_policy(text: str) -> PolicyEntry:
    """``SPEC`` or ``NAME=SPEC1,SPEC2,...`` (a group of training runs)."""
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"--policy must be a non-empty spec, got {text!r}")
    text = text.strip()
    head, sep, tail = text.partition("=")
    if sep and ":" not in head and "/" not in head and tail:
        runs = tuple(r.strip() for r in tail.split(",") if r.strip())
        if not runs:
            raise ValueError(f"--policy {text!r}: the group {head!r} names no run")
        return PolicyEntry(head, runs)
    return PolicyEntry(text, (text,))


def check_spec(spec: str, trust: bool = False) -> Policy:
    """Load a spec once before any job runs (the workers load it again), so a bad name,
    a missing path or a damaged model is reported before any work; returns the policy.
    The kinematic suites check on ``line``; the dynamics suite checks each of its
    scenarios instead (``parse_args``)."""
    return load_policy(spec, SCENARIOS["line"], trust=trust)


def _random_seed(case: Case, seed: int) -> int:
    """The random floor's action seed on a case, independent of the case's start draws."""
    return int(np.random.SeedSequence([case.seed, 1, seed]).generate_state(1)[0])


class PerWorldPolicy:
    """One policy per world of a batch; rows of the (W*N, D) observation go to their own."""

    def __init__(self, policies: Sequence[Policy], n_vehicles: int) -> None:
        self.policies = list(policies)
        self.n = n_vehicles

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation).reshape(len(self.policies), self.n, -1)
        acts = [np.asarray(p.predict(o, deterministic=deterministic)[0])
                for p, o in zip(self.policies, obs, strict=True)]
        return np.concatenate(acts, axis=0), state


def make_policy(spec: str, scenario: Scenario, cases: Sequence[Case],
                trust: bool = False) -> Policy:
    """The batch policy of ``spec`` for the cases of one scenario.

    Every spec goes through :func:`agents.policies.load_policy` (:func:`load_for`, and
    :func:`fit_layout`), except that the random floor gets one generator per case
    (seeded from the case, and from ``random:seed=S``), so a case's result does not
    depend on the others in its batch.
    """
    policy = load_for(spec, scenario, trust)
    if isinstance(policy, RandomPolicy):
        params = dict(p.split("=", 1) for p in spec.partition(":")[2].split(",") if p)
        base = int(float(params.get("seed", 0)))
        return PerWorldPolicy([RandomPolicy(_random_seed(c, base)) for c in cases],
                              scenario.n_vehicles)
    return fit_layout(policy, scenario)


# --------------------------------------------------------------------------- simulation
def _initial_state(task: FleetTask, cases: Sequence[Case]) -> FleetState:
    """Each case's own initial draw (as :func:`simulate` makes it), stacked as worlds."""
    base_hash = config_hash(task.scenario)
    parts = []
    for c in cases:
        if c.scenario.start == task.scenario.start:
            core = task.core
        else:
            same = dataclasses.replace(c.scenario, start=task.scenario.start)
            if config_hash(same) != base_hash:
                raise ValueError(f"case {c.case_id} differs from its scenario in more than "
                                 "its start; it cannot share a batch")
            core = FleetCore(c.scenario, 1)
        parts.append(core.initial_state(np.random.default_rng(c.seed), 1))
    return FleetState.concatenate(parts)


def run_batch(scenario: Scenario, cases: Sequence[Case], policy: Policy,
              minimal_obs: bool = False) -> list[Trajectory]:
    """Simulate ``cases`` (all of ``scenario``) as the worlds of one task; one Trajectory each.

    One call of the one episode loop (:func:`coordpf_env.episode.run_episodes`) from
    every case's own initial draw, so case k gives what ``simulate(case.scenario,
    policy, case.seed)`` gives.
    """
    task = FleetTask(scenario, len(cases), minimal_obs)
    initial = _initial_state(task, cases)
    return run_episodes(task, policy, initial, on_step=attach_state(policy, task, initial),
                        who=f"the policy on {scenario.name}")


def attach_state(policy: Policy, task: FleetTask, initial: FleetState
                 ) -> Callable[[Any], None] | None:
    """For a policy that reads the simulator state beside the observation (it has
    ``attach(core, state)``, e.g. :class:`baselines.mpc.MPCController`): attach it to the
    task's worlds from ``initial`` on, and return the episode loop's ``on_step`` that keeps
    it current; None for every other policy."""
    attach = getattr(policy, "attach", None)
    if not callable(attach):
        return None
    current = [initial]
    attach(task.core, lambda: current[0])

    def follow(res: Any) -> None:
        current[0] = res.state

    return follow


@dataclass(frozen=True)
class Job:
    """One policy run on all cases of one scenario."""

    label: str
    run: int
    spec: str
    scenario: Scenario
    cases: tuple[Case, ...]
    trust: bool = False


def _curve(scenario: Scenario, traj: Trajectory) -> tuple[np.ndarray, ...]:
    """Fleet RMS formation and |delta_s| on the horizon's grid; after a termination
    the last value is held."""
    total = scenario.max_steps + 1
    stride = max(1, math.ceil(total / CURVE_POINTS))
    idx = np.arange(0, total, stride)
    t = idx * scenario.dt
    series = []
    for arr in (traj.formation_error, traj.delta_s):
        fleet = np.sqrt(np.mean(np.square(arr), axis=1))
        series.append(fleet[np.minimum(idx, len(fleet) - 1)].astype(np.float32))
    return t.astype(np.float32), series[0], series[1]


def run_job(job: Job) -> list[CaseResult]:
    """Simulate and score one job (top level, so worker processes can run it)."""
    policy = make_policy(job.spec, job.scenario, job.cases, job.trust)
    if "torch" in sys.modules:  # one thread per worker process
        sys.modules["torch"].set_num_threads(1)
    minimal = bool(getattr(policy, "minimal_obs", False))
    scenario = acting_scenario(policy, job.scenario)  # a task v1 policy at v1's period
    cases = [c if scenario is job.scenario else
             dataclasses.replace(c, scenario=acting_scenario(policy, c.scenario))
             for c in job.cases]  # the same starts and seeds, posed as the policy acts
    trajs = run_batch(scenario, cases, policy, minimal)
    out = []
    for case, traj in zip(job.cases, trajs, strict=True):
        m = episode_metrics(traj, scenario.separation)
        m["terminated"] = float(traj.terminated)
        ct, cf, cd = _curve(scenario, traj)
        xy = None
        if case.index < PLOT_CASES:
            stride = max(1, len(traj.t) // 1000)
            xy = np.stack([traj.x, traj.y, traj.target_x, traj.target_y], axis=-1)[::stride]
        out.append(CaseResult(job.label, job.run, job.spec, case.scenario_name, case.index,
                              case.seed, len(traj.t) - 1, bool(traj.terminated), m, ct, cf, cd,
                              xy))
    return out


# --------------------------------------------------------------------------- progress
class _Counter:
    """Plain progress counter (used when tqdm is missing)."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.desc, self.n = total, desc, 0

    def update(self, k: int = 1) -> None:
        self.n += k
        print(f"{self.desc}: {self.n}/{self.total}", file=sys.stderr, flush=True)

    def close(self) -> None:
        pass


class _Silent:
    def update(self, k: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, desc: str, enabled: bool) -> Any:
    """A tqdm bar if installed, else a plain counter; nothing when disabled."""
    if not enabled:
        return _Silent()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the [rl] extra
        return _Counter(total, desc)
    return tqdm(total=total, desc=desc, unit="job", file=sys.stderr)


# --- coordpf bench --ray: the jobs as Ray tasks (the [ray] extra)
#: ``--ray`` with no address: start a new local Ray (Ray's own address ``"local"``)
RAY_LOCAL = "local"


def _run_jobs_ray(jobs: Sequence[Job], address: str, bar: Any) -> list[CaseResult]:
    """Each job as one Ray task running :func:`run_job` (one CPU each) on a local Ray
    (``address == RAY_LOCAL``) or the cluster at ``address``; unsorted results."""
    try:
        import ray
    except ImportError:
        raise ValueError("--ray needs ray: pip install 'coordpf[ray]'") from None
    started = not ray.is_initialized()
    if started:
        # "local" always starts a new local Ray (never joins a running cluster by accident)
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(run_job)
        pending = [task.remote(job) for job in jobs]
        results: list[CaseResult] = []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            results.extend(ray.get(done[0]))
            bar.update(1)
        return results
    finally:
        if started:
            ray.shutdown()
# --- end --ray


def run_jobs(jobs: Sequence[Job], workers: int, progress: bool = True,
             ray_address: str | None = None) -> list[CaseResult]:
    """All jobs, in a process pool of ``workers`` (1: in this process), or as Ray tasks
    when ``ray_address`` is given (:data:`RAY_LOCAL` or a cluster address); sorted results."""
    bar = _progress(len(jobs), "coordpf bench", progress)
    results: list[CaseResult] = []
    try:
        if ray_address is not None:
            results = _run_jobs_ray(jobs, ray_address, bar)
        elif workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                results.extend(run_job(job))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
                futures = [pool.submit(run_job, job) for job in jobs]
                for fut in as_completed(futures):
                    results.extend(fut.result())
                    bar.update(1)
    finally:
        bar.close()
    order = {(j.label, j.run, c.scenario_name, c.index): i
             for i, j in enumerate(jobs) for c in j.cases}
    results.sort(key=lambda r: order[(r.label, r.run, r.scenario_name, r.index)])
    return results


def software_versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on."""
    out = {"python": platform.python_version()}
    for name in SOFTWARE:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _run_files(spec: str) -> dict[str, str]:
    """sha256 (12 hex) of the files of a run folder, so a result names its weights."""
    p = FsPath(resolve_spec(spec))
    if not p.is_dir():
        return {}
    files = [f for f in sorted(p.rglob("*")) if f.is_file()
             and f.relative_to(p).parts[0] not in ("tb", "checkpoints")]
    return {str(f.relative_to(p)): hashlib.sha256(f.read_bytes()).hexdigest()[:12]
            for f in files if f.stat().st_size < 50_000_000}


# --------------------------------------------------------------------------- main
@dataclass
class BenchConfig:
    """Parsed ``coordpf bench`` options."""

    suite: str = "full"
    entries: list[PolicyEntry] = field(default_factory=list)
    out: FsPath = FsPath("bench_out")
    workers: int = 1
    seed: int = MASTER_SEED
    reference: str = REFERENCE
    cases: int | None = None
    scenarios: tuple[str, ...] | None = None
    figures: bool = True
    progress: bool = True
    n_boot: int = N_BOOT
    trust: bool = False
    #: ``spec: loaded FILE (N training steps ...)`` of each trained policy (printed)
    loaded: list[str] = field(default_factory=list)
    ray_address: str | None = None
    version: str = SUITE_VERSION


def positive_int(name: str) -> Callable[[str], int]:
    """An argparse type: an integer >= 1, a one-line error naming ``name`` otherwise."""
    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = 0
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= 1, got {text!r}")
        return v
    return conv


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed must be an integer >= 0, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="coordpf bench", description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter,
                      epilog="Run folders of coordpf train load without unpickling; a legacy "
                             "SB3 folder (*.zip, *.pkl) needs --trust (loading it runs code "
                             "stored in its files).")
    p.add_argument("--suite", choices=SUITES, default="full",
                   help="evaluation suite: full, the few cases CI runs (mini), the vehicle "
                        "dynamics presets of SPEC S9 (dynamics, v2; the policies must act on "
                        "force/torque models: lyapunov is backstepping there), or the "
                        "communication graphs of SPEC S10 (comm, v2: star/chain/ring x "
                        "per-edge loss 0/30/60 %% x N = 3/5/8) (default full)")
    p.add_argument("--suite-version", choices=SUITE_VERSIONS, default=SUITE_VERSION,
                   help=f"suite version (default {SUITE_VERSION}, the latest; v1 is "
                        "reproduced byte for byte)")
    p.add_argument("--policy", action="append", default=[], metavar="SPEC",
                   help="lyapunov[:gamma=0.1,...] | ilos[:delta=5,...] | lyapunov@tuned | "
                        "mpc[:current=blind] | zero | random | ppo | "
                        "RUN_DIR | "
                        "NAME=RUN1,RUN2,... (repeatable; default: lyapunov, "
                        "lyapunov:gamma=0.1 and ppo if shipped)")
    p.add_argument("--floors", action="store_true", help="add the zero and random floors")
    p.add_argument("--reference", default=REFERENCE,
                   help="label of the reference policy (default lyapunov)")
    p.add_argument("--out", type=FsPath, default=None,
                   help="results folder (default: bench_out for the full suite of the latest "
                        "version, bench_out_<suite>[_<version>] otherwise, so no run "
                        "replaces another's results)")
    p.add_argument("--workers", type=positive_int("--workers"), default=os.cpu_count() or 1,
                   help="worker processes (default: all cores)")
    p.add_argument("--seed", type=_nonneg_int, default=MASTER_SEED,
                   help=f"master seed of the cases and bootstraps (default {MASTER_SEED})")
    p.add_argument("--cases", type=positive_int("--cases"), default=None,
                   help="cases per scenario (full suite; fewer for a quick look)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated scenario names (a subset of the full suite)")
    p.add_argument("--n-boot", type=positive_int("--n-boot"), default=N_BOOT,
                   help=f"bootstrap resamples (default {N_BOOT})")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--trust", action="store_true",
                   help="allow loading legacy SB3 folders (unpickles: runs code in their files)")
    p.add_argument("--ray", nargs="?", const=RAY_LOCAL, default=None, metavar="ADDRESS",
                   help="run the jobs as Ray tasks: on a local Ray, or on the cluster at "
                        "ADDRESS (e.g. 10.0.0.1:6379 or auto); needs the [ray] extra; "
                        "--workers is then unused")
    return p


def default_out(suite: str, version: str) -> FsPath:
    """The results folder of a run without ``--out``: one per suite and version."""
    name = "bench_out" + ("" if suite == "full" else f"_{suite}")
    return FsPath(name + ("" if version == SUITE_VERSION else f"_{version}"))


def parse_args(argv: Sequence[str]) -> BenchConfig:
    """Command line -> :class:`BenchConfig` (argparse exits with status 2 on bad input)."""
    parser = build_parser()
    a = parser.parse_args(list(argv))
    if a.suite == "dynamics":  # backstepping (gamma = 0.1 by default there) and gamma = 1
        specs = list(a.policy) or list(DYNAMICS_POLICIES)
    else:
        specs = list(a.policy) or [*DEFAULT_POLICIES, *(["ppo"] if PRETRAINED.is_dir() else [])]
    if a.floors:
        specs += [f for f in FLOORS if f not in specs]
    loaded: list[str] = []
    if a.out is None:
        a.out = default_out(a.suite, a.suite_version)
    try:
        check_output_dir(a.out)
        if not a.no_figures:
            require(("matplotlib",), "the figures (or pass --no-figures)")
        entries = [parse_policy(s) for s in specs]
        runs = [r for e in entries for r in e.runs]
        for r in runs:
            require(needed_modules(r), f"policy {r!r}" + (
                "" if list(a.policy) else " (a default; choose others with --policy)"))
        scen = None
        if a.scenarios is not None:
            scen = tuple(s.strip() for s in a.scenarios.split(",") if s.strip())
            if not scen:
                raise ValueError(f"--scenarios must name at least one scenario, got "
                                 f"{a.scenarios!r}")
        if a.ray is not None:
            check_ray_address(a.ray, "--ray")
        for r in runs:
            if a.suite == "dynamics":  # every policy must act on every vehicle model (S9)
                suite = build_suite("dynamics", a.seed, 1, scen, a.suite_version)
                for name, sc in suite.scenarios.items():
                    try:
                        policy = load_for(r, sc, a.trust)
                    except ValueError as exc:
                        raise ValueError(f"policy {r!r} cannot act on dynamics scenario "
                                         f"{name!r}: {exc}") from None
            else:
                policy = check_spec(r, a.trust)
            if isinstance(policy, TrainedPolicy):
                loaded.append(f"{r}: {policy.describe()}")
    except ValueError as exc:
        if a.debug:
            raise
        parser.error(str(exc))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        parser.error(f"--policy labels must be unique, got {labels}")
    reference = a.reference
    if reference not in labels:
        if a.reference != REFERENCE:
            parser.error(f"--reference {reference!r} is not one of the policies {labels}")
        reference = labels[0]
    if scen is not None:
        try:
            build_suite(a.suite, a.seed, 1, scen, a.suite_version)
        except ValueError as exc:
            parser.error(f"--scenarios: {exc}")
    return BenchConfig(a.suite, entries, a.out, a.workers, a.seed, reference, a.cases, scen,
                       not a.no_figures, not a.no_progress, a.n_boot, a.trust, loaded,
                       a.ray, a.suite_version)


def bench(cfg: BenchConfig) -> dict[str, Any]:
    """Run a benchmark and write its results folder; returns the results.json content."""
    t0 = time.perf_counter()
    kw: dict[str, Any] = {"master_seed": cfg.seed, "scenarios": cfg.scenarios,
                          "version": cfg.version}
    if cfg.cases is not None:
        kw["cases_per_scenario"] = cfg.cases
    suite = build_suite(cfg.suite, **kw)
    if not suite.cases:
        raise ValueError(f"suite {cfg.suite!r} with scenarios {cfg.scenarios} holds no case")
    by = suite.by_scenario()
    jobs = [Job(e.label, k, spec, suite.scenarios[name], cases, cfg.trust)
            for e in cfg.entries for k, spec in enumerate(e.runs) for name, cases in by.items()]
    results = run_jobs(jobs, cfg.workers, cfg.progress, cfg.ray_address)
    report = aggregate(results, cfg.entries, suite, cfg.reference, cfg.seed, cfg.n_boot)
    cfg.out.mkdir(parents=True, exist_ok=True)
    write_cases_csv(cfg.out / "cases.csv", results, suite)
    figures: list[FsPath] = []
    if cfg.figures:
        from benchmarks.plots import plot_bars, plot_curves, plot_trajectories

        ideal = [k for k in report["aggregates"] if "@" not in k]  # v2: one panel per condition
        figures += plot_bars(cfg.out, report["aggregates"], cfg.entries, ideal)
        if report.get("condition_aggregates"):
            figures += plot_bars(cfg.out, report["condition_aggregates"], cfg.entries,
                                 prefix="bars_conditions")
        figures += plot_curves(cfg.out, results, cfg.entries, suite)
        figures += plot_trajectories(cfg.out, results, cfg.entries, suite)
    wall = time.perf_counter() - t0
    doc = {
        "suite": suite.name, "suite_version": suite.version, "master_seed": suite.master_seed,
        "cases": len(suite.cases), "reference": cfg.reference, "n_boot": cfg.n_boot,
        "confidence": stats.CONFIDENCE, "metrics": METRICS,
        "software": software_versions(),
        "scenarios": {k: {"config_hash": config_hash(s), "n_vehicles": s.n_vehicles,
                          "cases": len(by[k]), "seeds": [c.seed for c in by[k]],
                          **({"condition": by[k][0].condition}
                             if has_condition_axis(suite.version) else {}),
                          "config": scenario_dict(s)} for k, s in suite.scenarios.items()},
        "policies": {e.label: {"runs": list(e.runs), "group": e.is_group,
                               "files": {r: _run_files(r) for r in e.runs}}
                     for e in cfg.entries},
        **report,
        "figures": [f.name for f in figures],
        "run": {"wall_s": round(wall, 1), "workers": cfg.workers, "ray": cfg.ray_address,
                "argv": list(sys.argv[1:]), "loaded": list(cfg.loaded)},
    }
    (cfg.out / "results.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    write_markdown(cfg.out / "results.md", doc, cfg.entries, suite, cfg.reference)
    return doc


def main(argv: list[str] | None = None) -> int:
    """``coordpf bench`` entry point."""
    args = list(sys.argv[1:] if argv is None else argv)
    cfg = parse_args(args)
    for line in cfg.loaded:
        print(f"coordpf bench: {line}")
    doc: dict[str, Any] = {}

    def body() -> int:
        doc.update(bench(cfg))
        return 0

    if run_command("coordpf bench", body, wants_debug(args)) != 0:
        return 2
    suite = doc["aggregates"]["suite"]
    where = f"Ray {cfg.ray_address}" if cfg.ray_address else f"{cfg.workers} workers"
    print(f"coordpf bench: {doc['cases']} cases x {len(cfg.entries)} policies in "
          f"{doc['run']['wall_s']:.1f} s ({where}) -> {cfg.out}/results.md")
    ref = suite[cfg.reference]["formation_rms"]["mean"]
    for e in cfg.entries:
        c = suite[e.label]["formation_rms"]
        for key in ("mean", "iqm") if e.is_group else ("mean",):
            print(f"  {e.label:24s} formation_rms {key:4s} {c[key]:.4g} "
                  f"[{c[key + '_lo']:.4g}, {c[key + '_hi']:.4g}] m"
                  + (f"  ({c[key] / ref:.3f} x reference mean)" if key == "mean" else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
