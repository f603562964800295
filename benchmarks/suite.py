"""``coordpf bench``: every policy on the same held-out cases, with statistics and figures.

    coordpf bench [--suite full|mini] [--policy lyapunov] [--policy lyapunov:gamma=0.1]
                  [--policy runs/NAME ...] [--policy ppo=runs/a,runs/b,runs/c] [--floors]
                  [--out bench_out/] [--workers K] [--seed S]

Paired evaluation: each policy runs every case of :func:`benchmarks.cases.build_suite`
(same scenarios, same initial conditions). One job is one (policy run, scenario) pair:
all cases of the scenario are simulated together as the worlds of one
:class:`~coordpf_env.task.FleetTask` (the env's step rules; per case it reproduces
:func:`coordpf_env.simulate.simulate`), recorded with its
:class:`~coordpf_env.simulate.Recorder` and scored with
:func:`~coordpf_env.metrics.episode_metrics` (S7). Jobs run in a
``ProcessPoolExecutor``; a job's result depends only on the job, so the output does
not depend on the worker count or order.

A policy spec is ``lyapunov`` / ``lyapunov:gamma=0.1,k2=2`` (the S5 controller with
gain overrides), ``zero``, ``random`` (seeded per case), ``ppo`` (the shipped
:data:`PRETRAINED` policy), a training run folder, or ``NAME=RUN1,RUN2,...``: several
training seeds of one configuration, aggregated as a group (IQM with stratified
bootstrap, probability of improvement over the reference, see
:mod:`benchmarks.stats`).

Outputs in ``--out``: ``results.md`` (tables), ``cases.csv`` (every per-case number,
byte-identical between runs), ``results.json`` (aggregates, versions, seeds, config
hashes), ``bars_<metric>.png``, ``curves_<scenario>.png`` and
``trajectories_<scenario>.png``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import platform
import sys
import time
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks import stats
from benchmarks.cases import MASTER_SEED, SUITE_VERSION, SUITES, Case, Suite, build_suite
from coordpf_env.core import FleetCore, FleetState
from coordpf_env.metrics import Trajectory, episode_metrics
from coordpf_env.policy import Policy, RandomPolicy
from coordpf_env.scenario import SCENARIOS, Scenario, config_hash, scenario_dict
from coordpf_env.simulate import Recorder
from coordpf_env.task import FleetTask, check_action

#: The shipped PPO policy (``--policy ppo``).
PRETRAINED = FsPath(__file__).resolve().parent.parent / "agents" / "pretrained" / "ppo_v0"
REFERENCE = "lyapunov"
DEFAULT_POLICIES = ("lyapunov", "lyapunov:gamma=0.1")
FLOORS = ("zero", "random")

#: Per-case fleet metrics (S7 plus ``terminated``) and their order: "lower" or
#: "higher" is better; None: descriptive only (a zero action has zero effort).
METRICS: dict[str, str | None] = {
    "formation_rms": "lower",
    "formation_rms_last_half": "lower",
    "formation_final": "lower",
    "y_e_rms": "lower",
    "y_e_rms_last_half": "lower",
    "psi_e_rms": "lower",
    "psi_e_rms_last_half": "lower",
    "delta_s_rms": "lower",
    "delta_s_final": "lower",
    "convergence_time": "lower",
    "success": "higher",
    "terminated": "lower",
    "return": "higher",
    "effort": None,
    "saturation_fraction": None,
}
#: Metrics in the markdown tables, bar charts and the probability-of-improvement table.
TABLE_METRICS = ("formation_rms", "formation_rms_last_half", "formation_final", "y_e_rms",
                 "psi_e_rms", "delta_s_rms", "delta_s_final", "convergence_time", "success",
                 "return", "effort", "saturation_fraction")
BAR_METRICS = ("formation_rms", "formation_rms_last_half", "formation_final", "delta_s_rms",
               "convergence_time", "success", "effort")
POI_METRICS = ("formation_rms", "formation_rms_last_half", "formation_final", "delta_s_rms",
               "convergence_time", "success", "return")
#: cases per scenario drawn in ``trajectories_<scenario>.png``
PLOT_CASES = 3
#: points kept of each error-over-time series
CURVE_POINTS = 400
N_BOOT = stats.N_BOOT
SOFTWARE = ("coordpf", "numpy", "gymnasium", "pettingzoo", "stable-baselines3", "torch",
            "matplotlib", "tqdm")


# --------------------------------------------------------------------------- policies
@dataclass(frozen=True)
class PolicyEntry:
    """A table row: a label and its training runs (one spec each; one for a controller)."""

    label: str
    runs: tuple[str, ...]

    @property
    def is_group(self) -> bool:
        return len(self.runs) > 1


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


def resolve_spec(spec: str) -> str:
    """``ppo`` -> the shipped policy folder :data:`PRETRAINED`; other specs unchanged."""
    return str(PRETRAINED) if spec == "ppo" else spec


def check_spec(spec: str) -> None:
    """Raise ValueError for a spec that names no policy (checked before any job runs;
    a trained run is only checked to exist, it is loaded in the workers)."""
    from agents.policies import NAMED, load_policy

    spec = resolve_spec(spec)
    if spec.partition(":")[0] in NAMED:
        load_policy(spec, SCENARIOS["line"])
    elif not FsPath(spec).exists():
        raise ValueError(f"policy {spec!r} is neither lyapunov[:gain=value,...], zero, random, "
                         "ppo nor an existing training run folder / model .zip")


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


def make_policy(spec: str, scenario: Scenario, cases: Sequence[Case]) -> Policy:
    """The batch policy of ``spec`` for the cases of one scenario.

    Every spec goes through :func:`agents.policies.load_policy`, except that the
    random floor gets one generator per case (seeded from the case, and from
    ``random:seed=S``), so a case's result does not depend on the others in its batch.
    """
    from agents.policies import load_policy

    spec = resolve_spec(spec)
    policy = load_policy(spec, scenario)
    if isinstance(policy, RandomPolicy):
        params = dict(p.split("=", 1) for p in spec.partition(":")[2].split(",") if p)
        base = int(float(params.get("seed", 0)))
        return PerWorldPolicy([RandomPolicy(_random_seed(c, base)) for c in cases],
                              scenario.n_vehicles)
    return policy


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
    return FleetState(np.concatenate([p.q for p in parts], axis=1),
                      np.concatenate([p.t for p in parts]),
                      np.concatenate([p.steps for p in parts]))


def run_batch(scenario: Scenario, cases: Sequence[Case], policy: Policy,
              minimal_obs: bool = False) -> list[Trajectory]:
    """Simulate ``cases`` (all of ``scenario``) as the worlds of one task; one Trajectory each.

    The step rules are :class:`FleetTask`'s and the recording is :class:`Recorder`'s
    (on all worlds at once), so case k gives what ``simulate(case.scenario, policy,
    case.seed)`` gives. A world that terminates early is re-drawn (and ignored) so
    the batch keeps its shape and stays finite.
    """
    w = len(cases)
    task = FleetTask(scenario, w, minimal_obs)
    n = task.n_vehicles
    state = _initial_state(task, cases)
    frame = task.core.frame(state)
    obs = task.observe(frame)
    rec = Recorder()
    rec.sample(task.core, state, frame, world=slice(None))
    end = np.full(w, -1)  # control steps at each world's episode end
    terminated = np.zeros(w, dtype=bool)
    spare = np.random.default_rng(0)  # draws of the ignored re-started worlds
    k = 0
    while (end < 0).any():
        action, _ = policy.predict(obs.reshape(w * n, -1), deterministic=True)
        check_action(action, f"the policy on {scenario.name}")
        res = task.step(state, np.asarray(action).reshape(w, n, 2))
        k += 1
        rec.command(res.action, res.accel, res.yaw_rate, res.reward,
                    world=slice(None))
        rec.sample(task.core, res.state, res.frame, world=slice(None))
        done = (res.terminated | res.truncated) & (end < 0)
        end[done] = k
        terminated[done] = res.terminated[done]
        state, frame, obs = res.state, res.frame, res.obs
        again = res.terminated
        if again.any():  # keep finished worlds finite (a fresh copy: records hold views)
            state = state.copy()
            task.core.reset_worlds(state, again, spare)
            frame = task.core.frame(state)
            obs = task.observe(frame)
    rows = {key: np.asarray(v) for key, v in rec.rows.items()}
    out = []
    for j in range(w):
        kj = int(end[j])
        arrays = {key: (a[: kj + 1, j] if a.shape[0] == k + 1 else a[:kj, j])  # samples
                  for key, a in rows.items()}  # have k + 1 rows, commands k
        out.append(Trajectory(**arrays, terminated=bool(terminated[j]),
                              truncated=not bool(terminated[j])))
    return out


@dataclass(frozen=True)
class Job:
    """One policy run on all cases of one scenario."""

    label: str
    run: int
    spec: str
    scenario: Scenario
    cases: tuple[Case, ...]


@dataclass
class CaseResult:
    """What a job returns per case."""

    label: str
    run: int
    spec: str
    scenario_name: str
    index: int
    seed: int
    steps: int
    terminated: bool
    metrics: dict[str, float]
    curve_t: np.ndarray  # (P,) time [s]
    curve_formation: np.ndarray  # (P,) fleet RMS formation error [m]
    curve_delta_s: np.ndarray  # (P,) fleet RMS |delta_s| [m]
    xy: np.ndarray | None = None  # (T', N, 4): x, y, target_x, target_y (plotted cases)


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
    policy = make_policy(job.spec, job.scenario, job.cases)
    if "torch" in sys.modules:  # one thread per worker process
        sys.modules["torch"].set_num_threads(1)
    minimal = bool(getattr(policy, "minimal_obs", False))
    trajs = run_batch(job.scenario, job.cases, policy, minimal)
    out = []
    for case, traj in zip(job.cases, trajs, strict=True):
        m = episode_metrics(traj)
        m["terminated"] = float(traj.terminated)
        ct, cf, cd = _curve(job.scenario, traj)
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


def run_jobs(jobs: Sequence[Job], workers: int, progress: bool = True) -> list[CaseResult]:
    """All jobs, in a process pool of ``workers`` (1: in this process); sorted results."""
    bar = _progress(len(jobs), "coordpf bench", progress)
    results: list[CaseResult] = []
    try:
        if workers <= 1 or len(jobs) <= 1:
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


# --------------------------------------------------------------------------- aggregation
def _boot_seed(seed: int, *names: str) -> int:
    """One bootstrap seed per (scenario, metric): every policy resamples the same cases."""
    key = [seed, *(zlib.crc32(n.encode()) for n in names)]
    return int(np.random.SeedSequence(key).generate_state(1)[0])


def score_matrix(results: Sequence[CaseResult], label: str, metric: str,
                 cases: Sequence[Case]) -> np.ndarray:
    """(runs, cases) scores of ``label``; convergence time is censored at the horizon."""
    pos = {(c.scenario_name, c.index): j for j, c in enumerate(cases)}
    horizon = np.array([c.scenario.horizon for c in cases])
    runs = sorted({r.run for r in results if r.label == label})
    out = np.full((len(runs), len(cases)), np.nan)
    for r in results:
        key = (r.scenario_name, r.index)
        if r.label == label and key in pos:
            out[runs.index(r.run), pos[key]] = r.metrics[metric]
    if metric == "convergence_time":
        out = np.minimum(out, horizon[None, :])
    return out


def aggregate(results: Sequence[CaseResult], entries: Sequence[PolicyEntry], suite: Suite,
              reference: str, seed: int, n_boot: int = N_BOOT) -> dict[str, Any]:
    """Per scenario and at suite level, for every policy and metric: the mean and the IQM
    over runs x cases with 95% stratified-bootstrap intervals (cases resampled within
    each scenario, runs within each case; :mod:`benchmarks.stats`), and the paired
    probability of improvement over ``reference`` for the ordered metrics."""
    groups = {"suite": list(suite.cases), **{k: list(v) for k, v in suite.by_scenario().items()}}
    agg: dict[str, Any] = {}
    poi: dict[str, Any] = {}
    for gname, cases in groups.items():
        labels = [str(c.scenario_name) for c in cases]
        agg[gname] = {}
        for metric in METRICS:
            bseed = _boot_seed(seed, gname, metric)
            ref = score_matrix(results, reference, metric, cases)
            for e in entries:
                s = score_matrix(results, e.label, metric, cases)
                mean = stats.mean_ci(s, labels, n_boot, seed=bseed)
                q = stats.iqm_ci(s, labels, n_boot, seed=bseed)
                cell: dict[str, Any] = {"mean": mean.value, "mean_lo": mean.low,
                                        "mean_hi": mean.high, "iqm": q.value, "iqm_lo": q.low,
                                        "iqm_hi": q.high, "runs": int(s.shape[0]),
                                        "cases": int(s.shape[1])}
                agg[gname].setdefault(e.label, {})[metric] = cell
                order = METRICS[metric]
                if order is None or e.label == reference or metric not in POI_METRICS:
                    continue
                sign = 1.0 if order == "lower" else -1.0
                p = stats.probability_of_improvement(sign * s, sign * ref, labels, n_boot,
                                                     seed=bseed)
                poi.setdefault(e.label, {}).setdefault(gname, {})[metric] = {
                    "p": p.value, "lo": p.low, "hi": p.high}
    return {"aggregates": agg, "probability_of_improvement": poi}


# --------------------------------------------------------------------------- writers
def _fmt(x: float) -> str:
    return repr(float(x))


def write_cases_csv(path: FsPath, results: Sequence[CaseResult], suite: Suite) -> None:
    """Every per-case number; floats as ``repr`` so equal runs give equal bytes."""
    hashes = suite.config_hashes()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["suite", "suite_version", "policy", "run", "run_spec", "scenario", "case", "seed",
                "config_hash", "n_vehicles", "steps", *METRICS,
                "formation_rms_per_vehicle", "formation_final_per_vehicle"])
    for r in results:
        n = suite.scenarios[r.scenario_name].n_vehicles
        per = [" ".join(_fmt(r.metrics[f"{k}/{i}"]) for i in range(n))
               for k in ("formation_rms", "formation_final")]
        spec = os.path.relpath(r.spec) if os.path.isabs(r.spec) else r.spec
        w.writerow([suite.name, suite.version, r.label, r.run, spec, r.scenario_name,
                    r.index, r.seed, hashes[r.scenario_name], n, r.steps,
                    *(_fmt(r.metrics[m]) for m in METRICS), *per])
    path.write_text(buf.getvalue())


def _cell(c: dict[str, Any], key: str) -> str:
    return f"{_short(c[key])} [{_short(c[key + '_lo'])}, {_short(c[key + '_hi'])}]"


def _short(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.0f}"


def _best(cells: dict[str, dict[str, Any]], metric: str, entries: Sequence[PolicyEntry]) -> str:
    """Label with the best mean of an ordered metric ('' for a descriptive one)."""
    order = METRICS[metric]
    if order is None:
        return ""
    vals = {e.label: cells[e.label][metric]["mean"] for e in entries}
    pick = min if order == "lower" else max
    return pick(vals, key=lambda k: vals[k])


def _table(cells: dict[str, dict[str, Any]], entries: Sequence[PolicyEntry],
           reference: str) -> list[str]:
    """One row per policy with means; a group of runs gets a second row with IQMs."""
    head = ["policy", "stat", *TABLE_METRICS, "formation_rms / ref"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    best = {m: _best(cells, m, entries) for m in TABLE_METRICS}
    for e in entries:
        c = cells[e.label]
        for key in ("mean", "iqm") if e.is_group else ("mean",):
            vals = []
            for m in TABLE_METRICS:
                text = _cell(c[m], key)
                vals.append(f"**{text}**" if key == "mean" and best[m] == e.label else text)
            ref = cells[reference]["formation_rms"][key]
            ratio = c["formation_rms"][key] / ref if ref > 0 else math.nan
            stat = "IQM" if key == "iqm" else "mean"
            lines.append(f"| {e.label} | {stat} | " + " | ".join(vals) + f" | {ratio:.3f} |")
    return lines


def write_markdown(path: FsPath, report: dict[str, Any], entries: Sequence[PolicyEntry],
                   suite: Suite, reference: str) -> None:
    """``results.md``: the suite-level table, probabilities of improvement, per-scenario tables."""
    agg, poi = report["aggregates"], report["probability_of_improvement"]
    by = suite.by_scenario()
    lines = [f"# coordpf benchmark: suite `{suite.name}` ({suite.version})", "",
             f"- master seed {suite.master_seed}; {len(suite.cases)} cases over "
             f"{len(by)} scenarios; reference: `{reference}`",
             "- policies: " + "; ".join(f"`{e.label}` = " + ", ".join(f"`{r}`" for r in e.runs)
                                         for e in entries),
             "- cells: the mean over cases (and training runs); a group of training runs "
             "also gets the IQM over runs x cases (Agarwal et al., 2021); [95% stratified "
             f"bootstrap, {report['n_boot']} resamples: cases within each scenario, runs "
             "within each case]. `formation_rms / ref` compares the same statistic of the "
             f"reference. Convergence time is censored at the horizon; bold: best mean of "
             "an ordered metric (effort and saturation fraction are descriptive).",
             "- metrics of a terminated episode (left the corridor) cover the time before "
             "termination; see the `terminated` column of `cases.csv`.", "",
             "## Suite level", "", *_table(agg["suite"], entries, reference), ""]
    if poi:
        lines += [f"## Probability of improvement over `{reference}` (suite level)", "",
                  "P(policy better than the reference on a case), averaged over cases of a "
                  "scenario, then over scenarios [95% stratified bootstrap]; 0.5 = no "
                  "difference.", "",
                  "| policy | " + " | ".join(POI_METRICS) + " |",
                  "|" + "---|" * (1 + len(POI_METRICS))]
        for label, per in poi.items():
            cells = [f"{v['p']:.2f} [{v['lo']:.2f}, {v['hi']:.2f}]"
                     for v in (per["suite"][m] for m in POI_METRICS)]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    hashes = suite.config_hashes()
    lines += ["## Per scenario", ""]
    for name, cases in by.items():
        sc = suite.scenarios[name]
        lines += [f"### {name}", "",
                  f"N = {sc.n_vehicles}, {len(cases)} cases, horizon {sc.horizon:g} s, "
                  f"config `{hashes[name]}`; figures `curves_{name}.png`, "
                  f"`trajectories_{name}.png`", "", *_table(agg[name], entries, reference), ""]
    if "run" in report:
        run = report["run"]
        lines += [f"_Wall time {run['wall_s']:.1f} s with {run['workers']} worker(s)._", ""]
    path.write_text("\n".join(lines))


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
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest()[:12]
            for f in sorted(p.iterdir()) if f.is_file() and f.stat().st_size < 50_000_000}


# --------------------------------------------------------------------------- figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(k: int) -> tuple[int, int]:
    cols = min(k, 4)
    return math.ceil(k / cols), cols


def plot_bars(out: FsPath, agg: dict[str, Any], entries: Sequence[PolicyEntry]) -> list[FsPath]:
    """``bars_<metric>.png``: one panel per scenario (and the suite), bars with 95% CIs."""
    plt = _plt()
    files = []
    panels = list(agg)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for metric in BAR_METRICS:
        rows, cols = _grid(len(panels))
        fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
        for ax, name in zip(axes.ravel(), panels, strict=False):
            for i, e in enumerate(entries):
                c = agg[name][e.label][metric]
                v, lo, hi = c["mean"], c["mean_lo"], c["mean_hi"]
                ax.bar(i, v, color=colors[i % len(colors)], label=e.label)
                ax.errorbar(i, v, yerr=[[max(v - lo, 0.0)], [max(hi - v, 0.0)]], color="k",
                            capsize=3, lw=1)
            vals = [agg[name][e.label][metric]["mean"] for e in entries]
            if min(vals) > 0 and max(vals) > 10 * min(vals):
                ax.set_yscale("log")
            ax.set_title(name, fontsize=9)
            ax.set_xticks([])
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[len(panels):]:
            ax.axis("off")
        handles, names = axes.ravel()[0].get_legend_handles_labels()
        fig.legend(handles, names, loc="lower center", ncol=min(len(entries), 5), fontsize=8)
        fig.suptitle(f"{metric}: mean over cases (and runs), 95% CI", fontsize=10)
        fig.tight_layout(rect=(0, 0.06, 1, 0.96))
        f = out / f"bars_{metric}.png"
        fig.savefig(f, dpi=90)
        plt.close(fig)
        files.append(f)
    return files


def plot_curves(out: FsPath, results: Sequence[CaseResult], entries: Sequence[PolicyEntry],
                suite: Suite) -> list[FsPath]:
    """``curves_<scenario>.png``: fleet formation and |delta_s| RMS over time, median and
    interquartile band over cases (and runs) per policy."""
    plt = _plt()
    files = []
    for name in suite.by_scenario():
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
        for e in entries:
            rs = [r for r in results if r.label == e.label and r.scenario_name == name]
            t = rs[0].curve_t
            for ax, key in zip(axes, ("curve_formation", "curve_delta_s"), strict=True):
                arr = np.stack([getattr(r, key) for r in rs]).astype(np.float64)
                q25, q50, q75 = np.percentile(arr, [25, 50, 75], axis=0)
                (line,) = ax.plot(t, q50, lw=1.3, label=e.label)
                ax.fill_between(t, q25, q75, color=line.get_color(), alpha=0.2, lw=0)
        for ax, title in zip(axes, ("formation error RMS [m]", "|delta_s| RMS [m]"), strict=True):
            ax.set_yscale("symlog", linthresh=1e-3)
            ax.set_xlabel("t [s]")
            ax.set_title(title, fontsize=9)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{name}: median and interquartile band over cases", fontsize=10)
        fig.tight_layout()
        f = out / f"curves_{name}.png"
        fig.savefig(f, dpi=90)
        plt.close(fig)
        files.append(f)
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
                                 figsize=(3.3 * len(shown), 3.0 * len(entries)), squeeze=False)
        for i, e in enumerate(entries):
            for j, idx in enumerate(shown):
                ax = axes[i, j]
                r = next(r for r in results if r.label == e.label and r.scenario_name == name
                         and r.index == idx and r.run == 0)
                assert r.xy is not None
                if base is not None:
                    ax.plot(*base, color="0.8", lw=0.8)
                for v in range(r.xy.shape[1]):
                    (line,) = ax.plot(r.xy[:, v, 0], r.xy[:, v, 1], lw=1.0)
                    ax.plot(r.xy[:, v, 2], r.xy[:, v, 3], ls="--", lw=0.6, color=line.get_color())
                    ax.plot(r.xy[0, v, 0], r.xy[0, v, 1], "o", ms=3, color=line.get_color())
                ax.set_aspect("equal", adjustable="datalim")
                ax.tick_params(labelsize=6)
                end = "terminated" if r.terminated else f"e_rms {r.metrics['formation_rms']:.2f} m"
                ax.set_title(f"{e.label} / case {idx}: {end}", fontsize=7)
        fig.suptitle(f"{name}: vehicles (solid), targets on own paths (dashed)", fontsize=9)
        fig.tight_layout(rect=(0, 0, 1, 1 - 0.25 / (3.0 * len(entries))))
        f = out / f"trajectories_{name}.png"
        fig.savefig(f, dpi=80)
        plt.close(fig)
        files.append(f)
    return files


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


def _positive_int(name: str) -> Callable[[str], int]:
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
    p = argparse.ArgumentParser(prog="coordpf bench", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", choices=SUITES, default="full", help="evaluation suite (v0)")
    p.add_argument("--policy", action="append", default=[], metavar="SPEC",
                   help="lyapunov[:gamma=0.1,...] | zero | random | ppo | RUN_DIR | "
                        "NAME=RUN1,RUN2,... (repeatable; default: lyapunov, "
                        "lyapunov:gamma=0.1 and ppo if shipped)")
    p.add_argument("--floors", action="store_true", help="add the zero and random floors")
    p.add_argument("--reference", default=REFERENCE,
                   help="label of the reference policy (default lyapunov)")
    p.add_argument("--out", type=FsPath, default=FsPath("bench_out"), help="results folder")
    p.add_argument("--workers", type=_positive_int("--workers"), default=os.cpu_count() or 1,
                   help="worker processes (default: all cores)")
    p.add_argument("--seed", type=_nonneg_int, default=MASTER_SEED,
                   help=f"master seed of the cases and bootstraps (default {MASTER_SEED})")
    p.add_argument("--cases", type=_positive_int("--cases"), default=None,
                   help="cases per scenario (full suite; fewer for a quick look)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated scenario names (a subset of the full suite)")
    p.add_argument("--n-boot", type=_positive_int("--n-boot"), default=N_BOOT,
                   help=f"bootstrap resamples (default {N_BOOT})")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def parse_args(argv: Sequence[str]) -> BenchConfig:
    """Command line -> :class:`BenchConfig` (argparse exits with status 2 on bad input)."""
    parser = build_parser()
    a = parser.parse_args(list(argv))
    specs = list(a.policy) or [*DEFAULT_POLICIES, *(["ppo"] if PRETRAINED.is_dir() else [])]
    if a.floors:
        specs += [f for f in FLOORS if f not in specs]
    try:
        entries = [parse_policy(s) for s in specs]
        for e in entries:
            for r in e.runs:
                check_spec(r)
    except ValueError as exc:
        parser.error(str(exc))
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        parser.error(f"--policy labels must be unique, got {labels}")
    reference = a.reference
    if reference not in labels:
        if a.reference != REFERENCE:
            parser.error(f"--reference {reference!r} is not one of the policies {labels}")
        reference = labels[0]
    scen = tuple(s.strip() for s in a.scenarios.split(",")) if a.scenarios else None
    return BenchConfig(a.suite, entries, a.out, a.workers, a.seed, reference, a.cases, scen,
                       not a.no_figures, not a.no_progress, a.n_boot)


def bench(cfg: BenchConfig) -> dict[str, Any]:
    """Run a benchmark and write its results folder; returns the results.json content."""
    t0 = time.perf_counter()
    kw: dict[str, Any] = {"master_seed": cfg.seed, "scenarios": cfg.scenarios}
    if cfg.cases is not None:
        kw["cases_per_scenario"] = cfg.cases
    suite = build_suite(cfg.suite, **kw)
    if not suite.cases:
        raise ValueError(f"suite {cfg.suite!r} with scenarios {cfg.scenarios} holds no case")
    by = suite.by_scenario()
    jobs = [Job(e.label, k, spec, suite.scenarios[name], cases)
            for e in cfg.entries for k, spec in enumerate(e.runs) for name, cases in by.items()]
    results = run_jobs(jobs, cfg.workers, cfg.progress)
    report = aggregate(results, cfg.entries, suite, cfg.reference, cfg.seed, cfg.n_boot)
    cfg.out.mkdir(parents=True, exist_ok=True)
    write_cases_csv(cfg.out / "cases.csv", results, suite)
    figures: list[FsPath] = []
    if cfg.figures:
        figures += plot_bars(cfg.out, report["aggregates"], cfg.entries)
        figures += plot_curves(cfg.out, results, cfg.entries, suite)
        figures += plot_trajectories(cfg.out, results, cfg.entries, suite)
    wall = time.perf_counter() - t0
    doc = {
        "suite": suite.name, "suite_version": SUITE_VERSION, "master_seed": suite.master_seed,
        "cases": len(suite.cases), "reference": cfg.reference, "n_boot": cfg.n_boot,
        "confidence": stats.CONFIDENCE, "metrics": METRICS,
        "software": software_versions(),
        "scenarios": {k: {"config_hash": config_hash(s), "n_vehicles": s.n_vehicles,
                          "cases": len(by[k]), "seeds": [c.seed for c in by[k]],
                          "config": scenario_dict(s)} for k, s in suite.scenarios.items()},
        "policies": {e.label: {"runs": list(e.runs), "group": e.is_group,
                               "files": {r: _run_files(r) for r in e.runs}}
                     for e in cfg.entries},
        **report,
        "figures": [f.name for f in figures],
        "run": {"wall_s": round(wall, 1), "workers": cfg.workers,
                "argv": list(sys.argv[1:])},
    }
    (cfg.out / "results.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    write_markdown(cfg.out / "results.md", doc, cfg.entries, suite, cfg.reference)
    return doc


def main(argv: list[str] | None = None) -> int:
    """``coordpf bench`` entry point."""
    cfg = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        doc = bench(cfg)
    except ValueError as exc:
        print(f"coordpf bench: {exc}", file=sys.stderr)
        return 2
    suite = doc["aggregates"]["suite"]
    print(f"coordpf bench: {doc['cases']} cases x {len(cfg.entries)} policies in "
          f"{doc['run']['wall_s']:.1f} s ({cfg.workers} workers) -> {cfg.out}/results.md")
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
