"""Held-out evaluation of a task-v1 ablation ladder: each rung's training seeds beside the
paper's law and ILOS at the rung's control period.

    python -m benchmarks.task_v1 --rung "R0=runs/r0_s*" --rung "R1=runs/r1_s*" \\
        --scenarios paper --cases 20 --out docs/task_v1 [--state best] [--workers 2]

A rung is a glob of training run folders (one per seed) of one configuration. Its
control period (``dt``, ``substeps``) is read from each run's training scenario
(``config.json``), and every policy of the row runs the same held-out cases at that
period: case ``i`` = 1..``--cases`` of each scenario by :func:`benchmarks.cases.make_case`
under the scenario's own name, so the starts are those of the suite's cases whatever
the period (case 0, the preset's own start of a FixedStart scenario such as ``paper``,
is a training start and is left out). The law (``lyapunov``) and ``ilos`` run at every
period that occurs, and at the scenario's own period (the v0 reference).

Per rung and scenario: the IQM over seeds x cases of formation RMS and last-half
formation RMS, the mean S7 success (95% stratified-bootstrap CIs), the ratio of the
formation-RMS IQM to the law's at the same period and the probability that a seed's
case beats the law's, and the mean training wall time per seed (``wall.json`` in the
run folder when the campaign wrote one, else config.json's start to the final
state's time). Outputs in ``--out``: ``ladder.md``, ``ladder.json``, ``cases.csv``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import datetime as dtime
import glob
import json
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks import stats
from benchmarks.cases import Case, make_case
from benchmarks.suite import Job, run_jobs
from coordpf_env.scenario import Scenario, get_scenario

BASELINES = ("lyapunov", "ilos")
#: metric -> lower is better
METRICS = {"formation_rms": True, "formation_rms_last_half": True, "success": False}
WALL_FILE = "wall.json"


@dataclasses.dataclass(frozen=True)
class Rung:
    """One configuration: its run folders (one per training seed) and control period."""

    name: str
    runs: tuple[str, ...]
    dt: float
    substeps: int


def run_period(run: str | FsPath) -> tuple[float, int]:
    """(dt, substeps) of a run's first training scenario (config.json)."""
    path = FsPath(run) / "config.json"
    try:
        doc = json.loads(path.read_text())
        sc = doc["scenarios"][0]
        return float(sc["dt"]), int(sc["substeps"])
    except (OSError, json.JSONDecodeError, KeyError, IndexError, TypeError) as err:
        raise ValueError(f"run {str(run)!r}: no readable training scenario in {path} "
                         f"({err})") from None


def parse_rung(text: str) -> Rung:
    """``"NAME=GLOB[,GLOB]"`` -> :class:`Rung`; ValueError if nothing matches or the runs'
    control periods differ."""
    name, sep, pattern = text.partition("=")
    if not sep or not name or not pattern:
        raise ValueError(f"--rung expects NAME=GLOB, got {text!r}")
    runs = sorted({p for g in pattern.split(",") for p in glob.glob(g)
                   if (FsPath(p) / "config.json").is_file()})
    if not runs:
        raise ValueError(f"--rung {text!r}: no run folder (with config.json) matches {pattern!r}")
    periods = {run_period(r) for r in runs}
    if len(periods) != 1:
        raise ValueError(f"--rung {name!r}: its runs train at different control periods "
                         f"{sorted(periods)}")
    dt, sub = periods.pop()
    return Rung(name, tuple(runs), dt, sub)


def wall_seconds(run: str | FsPath) -> float:
    """Training wall time of a run [s] (``wall.json``, else start to final state)."""
    run = FsPath(run)
    wall = run / WALL_FILE
    if wall.is_file():
        return float(json.loads(wall.read_text())["seconds"])
    started = json.loads((run / "config.json").read_text())["started"]
    t0 = dtime.datetime.strptime(started, "%Y-%m-%dT%H:%M:%S").timestamp()
    final = run / "model"
    return (final.stat().st_mtime - t0) if final.exists() else float("nan")


def at_period(scenario: Scenario, dt: float, substeps: int) -> Scenario:
    """The scenario with control period ``dt`` and ``substeps`` RK4 sub-steps."""
    if (scenario.dt, scenario.substeps) == (dt, substeps):
        return scenario
    return dataclasses.replace(scenario, dt=dt, substeps=substeps)


def held_out(name: str, scenario: Scenario, cases: int) -> tuple[Case, ...]:
    """Cases 1..``cases`` of scenario ``name`` (its suite seeds), run as ``scenario``."""
    return tuple(make_case(name, scenario, i) for i in range(1, cases + 1))


def state_of(run: str, state: str) -> str:
    """The saved state ``state`` of a run, or its final ``model/`` when it has none."""
    path = FsPath(run) / state
    return str(path if path.is_dir() else FsPath(run) / "model")


def check_policy_spec(spec: str, scenario: Scenario | None) -> None:
    """A ``--baseline`` spec loads on the first scenario (ValueError naming it otherwise)."""
    from agents.policies import load_policy

    try:
        load_policy(spec, scenario if scenario is not None else "paper")
    except (ValueError, ImportError) as err:
        raise ValueError(f"--baseline {spec!r}: {err}") from None


def policy_label(label: str, dt: float) -> str:
    return f"{label}@{dt:g}"


def evaluate(rungs: Sequence[Rung], scenarios: Sequence[str], cases: int, workers: int,
             state: str = "best", baselines: Sequence[str] = BASELINES
             ) -> dict[tuple[str, str], np.ndarray]:
    """Scores per (row label, scenario, metric) as (runs, cases) arrays.

    Row labels: each rung's name, and ``SPEC@dt`` for every baseline policy spec
    (``lyapunov`` always among them: the ratios are to it) and every period.
    """
    baselines = tuple(dict.fromkeys(("lyapunov", *baselines)))
    periods = {(r.dt, r.substeps) for r in rungs}
    jobs: list[Job] = []
    for sname in scenarios:
        base = get_scenario(sname)
        periods_here = periods | {(base.dt, base.substeps)}
        for dt, sub in sorted(periods_here):
            sc = at_period(base, dt, sub)
            cs = held_out(sname, sc, cases)
            jobs.extend(Job(policy_label(b, dt), 0, b, sc, cs) for b in baselines)
        for r in rungs:
            sc = at_period(base, r.dt, r.substeps)
            cs = held_out(sname, sc, cases)
            jobs.extend(Job(r.name, k, state_of(run, state), sc, cs)
                        for k, run in enumerate(r.runs))
    results = run_jobs(jobs, workers)
    n_runs: dict[str, int] = {}
    for j in jobs:
        n_runs[j.label] = max(n_runs.get(j.label, 0), j.run + 1)
    out: dict[tuple[str, str], np.ndarray] = {}
    for res in results:
        key = (res.label, res.scenario_name)
        if key not in out:
            out[key] = np.full((len(METRICS), n_runs[res.label], cases), np.nan)
        for m, metric in enumerate(METRICS):
            out[key][m, res.run, res.index - 1] = res.metrics[metric]
    return out


def _estimate(x: np.ndarray, metric: str, n_boot: int) -> list[float]:
    est = (stats.iqm_ci if METRICS[metric] else stats.mean_ci)(x, n_boot=n_boot)
    return [float(v) for v in est]


def summarise(rungs: Sequence[Rung], scores: dict[tuple[str, str], np.ndarray],
              scenarios: Sequence[str], n_boot: int = stats.N_BOOT) -> list[dict[str, Any]]:
    """One row per rung and scenario, then one per baseline and period."""
    rows: list[dict[str, Any]] = []
    labels = [(r.name, r) for r in rungs]
    base_labels = sorted({k[0] for k in scores} - {r.name for r in rungs})
    for sname in scenarios:
        for label, rung in [*labels, *((b, None) for b in base_labels)]:
            key = (label, sname)
            if key not in scores:
                continue
            arr = scores[key]
            row: dict[str, Any] = {"rung": label, "scenario": sname, "seeds": arr.shape[1]}
            for m, metric in enumerate(METRICS):
                row[metric] = _estimate(arr[m], metric, n_boot)
            if rung is not None:
                law = scores[(policy_label("lyapunov", rung.dt), sname)]
                row["dt"] = rung.dt
                row["substeps"] = rung.substeps
                row["ratio_to_law"] = row["formation_rms"][0] / stats.iqm(law[0])
                row["poi_law"] = [float(v) for v in stats.probability_of_improvement(
                    arr[0], law[0], n_boot=n_boot)]
                opponents = [k for k in sorted(scores) if k[1] == sname and k[0] in base_labels]
                row["versus"] = {
                    k[0]: {"ratio": row["formation_rms"][0] / stats.iqm(scores[k][0]),
                           "poi": [float(v) for v in stats.probability_of_improvement(
                               arr[0], scores[k][0], n_boot=n_boot)]}
                    for k in opponents}
                # the strongest opponent: the lowest formation-RMS IQM at any period
                row["strongest"] = min(opponents, key=lambda k: stats.iqm(scores[k][0]))[0]
                row["per_seed"] = [{"run": run, "wall_s": wall_seconds(run),
                                    "formation_rms_iqm": stats.iqm(arr[0, k]),
                                    "formation_rms_last_half_iqm": stats.iqm(arr[1, k]),
                                    "success": float(np.mean(arr[2, k]))}
                                   for k, run in enumerate(rung.runs)]
                row["wall_s"] = float(np.mean([s["wall_s"] for s in row["per_seed"]]))
            rows.append(row)
    return rows


def _ci(e: Sequence[float]) -> str:
    return f"{e[0]:.3g} [{e[1]:.3g}, {e[2]:.3g}]"


def markdown(rows: Sequence[dict[str, Any]], cases: int) -> str:
    """The ladder table."""
    lines = [f"Held-out cases 1..{cases} per scenario. IQM over seeds x cases (success: mean) "
             "[95% stratified-bootstrap CI]; ratio: formation-RMS IQM over the law's at the "
             "same control period; P(< law): probability that a seed's case has a lower "
             "formation RMS than the law's.", "",
             "| rung | scenario | seeds | period [s] | formation RMS [m] | last-half formation "
             "RMS [m] | S7 success | ratio to law | P(< law) | wall per seed [min] |",
             "|---|---|---:|---:|---|---|---|---:|---|---:|"]
    for r in rows:
        period = f"{r['dt']:g}" if "dt" in r else r["rung"].rpartition("@")[2]
        ratio = f"{r['ratio_to_law']:.3f}" if "ratio_to_law" in r else "—"
        poi = _ci(r["poi_law"]) if "poi_law" in r else "—"
        wall = f"{r['wall_s'] / 60:.1f}" if "wall_s" in r else "—"
        lines.append(f"| {r['rung']} | {r['scenario']} | {r['seeds']} | {period} | "
                     f"{_ci(r['formation_rms'])} | {_ci(r['formation_rms_last_half'])} | "
                     f"{_ci(r['success'])} | {ratio} | {poi} | {wall} |")
    versus = [r for r in rows if r.get("versus")]
    if versus:
        lines += ["", "Each rung (at its control period) against every opponent at every "
                  "period: ratio of formation-RMS IQMs, P(rung better) per seed and case [95% "
                  "CI]; the strongest opponent (lowest formation-RMS IQM) is in bold.", "",
                  "| rung | scenario | opponent | rung / opponent | P(rung better) |",
                  "|---|---|---|---:|---|"]
        for r in versus:
            for label, v in r["versus"].items():
                shown = f"**{label}**" if label == r.get("strongest") else label
                lines.append(f"| {r['rung']} | {r['scenario']} | {shown} | "
                             f"{v['ratio']:.3f} | {_ci(v['poi'])} |")
    return "\n".join(lines) + "\n"


def write_cases(scores: dict[tuple[str, str], np.ndarray], rungs: Sequence[Rung],
                path: FsPath) -> None:
    """Every per-case score: row label, run, scenario, case, metrics."""
    runs = {r.name: r.runs for r in rungs}
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["rung", "run", "scenario", "case", *METRICS])
        for (label, sname), arr in scores.items():
            for k in range(arr.shape[1]):
                for c in range(arr.shape[2]):
                    run = runs[label][k] if label in runs else label
                    w.writerow([label, run, sname, c + 1,
                                *(repr(float(arr[m, k, c])) for m in range(len(METRICS)))])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmarks.task_v1``: evaluate the rungs, write the ladder table."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.task_v1", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rung", action="append", default=[], metavar="NAME=GLOB")
    p.add_argument("--scenarios", default="paper", help="comma-separated presets")
    p.add_argument("--cases", type=int, default=20)
    p.add_argument("--state", default="best", choices=("best", "model"),
                   help="which saved state of each run to evaluate")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--baseline", action="append", default=None, metavar="SPEC",
                   help="a classical policy spec run beside the rungs at every period "
                        "(repeatable; default: lyapunov and ilos; e.g. lyapunov@tuned, "
                        "ilos@tuned, mpc); the paper's law always runs")
    p.add_argument("--n-boot", type=int, default=stats.N_BOOT)
    p.add_argument("--out", required=True)
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        rungs = [parse_rung(r) for r in a.rung]
        names = [r.name for r in rungs]
        if len(set(names)) != len(names):
            raise ValueError(f"--rung names must be distinct, got {names}")
        scenarios = [s for s in a.scenarios.split(",") if s]
        for s in scenarios:
            get_scenario(s)
        if a.cases < 1:
            raise ValueError(f"--cases must be >= 1, got {a.cases}")
        baselines = tuple(a.baseline or BASELINES)
        for spec in baselines:
            check_policy_spec(spec, get_scenario(scenarios[0]) if scenarios else None)
    except ValueError as err:
        print(f"benchmarks.task_v1: {err}", file=sys.stderr)
        return 2
    out = FsPath(a.out)
    out.mkdir(parents=True, exist_ok=True)
    scores = evaluate(rungs, scenarios, a.cases, a.workers, a.state, baselines)
    rows = summarise(rungs, scores, scenarios, a.n_boot)
    write_cases(scores, rungs, out / "cases.csv")
    (out / "ladder.json").write_text(json.dumps(
        {"rungs": [dataclasses.asdict(r) for r in rungs], "scenarios": scenarios,
         "cases": a.cases, "state": a.state, "baselines": list(baselines), "rows": rows},
        indent=1) + "\n")
    table = markdown(rows, a.cases)
    (out / "ladder.md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
