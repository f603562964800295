"""Learned agents against the classical baselines over several training seeds.

    python -m benchmarks.learners --method "PPO=runs/c_ppo_s*" --method "SAC=runs/c_sac_s*" \\
        --scenarios paper,circle,tight_circle --cases 20 --out docs/learners [--workers 2]

Every method is a glob of training run folders (one per seed; ``best/`` is used, as
``coordpf bench`` does); the baselines are ``lyapunov`` (the paper's law; backstepping
on a dynamic fleet) and ``ilos`` (current-compensating; kinematic fleets only);
``--baseline SPEC`` adds any other policy spec (a tuned spec ``lyapunov@tuned``, the
``mpc`` oracle), compared with the baselines like a method. Each
policy runs the same held-out cases (:func:`benchmarks.cases.make_case`: the suite's
seeds and FixedStart jitter, so a suite scenario gets exactly the suite's cases, and a
preset outside suite v1 — the S8 condition presets, the S9 vehicle presets — gets its
cases by the same rule) through the suite's job runner (:func:`benchmarks.suite.run_job`).

Aggregates (:mod:`benchmarks.stats`, 2000 stratified-bootstrap replicates, scenario =
stratum): the IQM of formation RMS and last-half formation RMS over seeds x cases, the
mean S7 success, and the probability of improvement over each baseline on each
metric (lower is better; success: higher is better), overall and per scenario.
Outputs in ``--out``: ``cases.csv`` (per case and seed), ``learners.md`` (the tables),
``learners.json`` and ``learners.png`` (points with 95% whiskers, linear axes).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks import stats
from benchmarks.cases import CASES_PER_SCENARIO, SUITE_SCENARIOS, make_case
from benchmarks.suite import Job, run_jobs
from coordpf_env.scenario import SCENARIOS, Scenario, get_scenario

#: the classical baselines every method is compared with
BASELINES = ("lyapunov", "ilos")
#: metric -> (column label, lower is better)
METRICS = {"formation_rms": ("formation RMS [m]", True),
           "formation_rms_last_half": ("last-half formation RMS [m]", True),
           "success": ("S7 success", False)}


def scenario_of(name: str, entries: Mapping[str, Scenario] | None = None) -> Scenario:
    """A scenario named by ``--entry``, a suite scenario (its hard variants included) or a
    preset."""
    if entries and name in entries:
        return entries[name]
    if name in SUITE_SCENARIOS:
        return SUITE_SCENARIOS[name]
    if name in SCENARIOS:
        return get_scenario(name)
    raise ValueError(f"scenario {name!r}: not a suite scenario or preset (nor an --entry); "
                     f"allowed: "
                     f"{sorted(set(SUITE_SCENARIOS) | set(SCENARIOS) | set(entries or {}))}")


def parse_entry(text: str) -> tuple[str, Scenario]:
    """``"NAME=FILE"`` -> (NAME, the scenario of the curriculum entry in the JSON FILE,
    :func:`agents.train.scenario_from_entry`), e.g. a preset under other conditions."""
    from agents.train import scenario_from_entry

    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise ValueError(f"--entry expects NAME=FILE, got {text!r}")
    if name in SUITE_SCENARIOS or name in SCENARIOS:
        raise ValueError(f"--entry {text!r}: {name!r} is already a scenario name; pick another")
    try:
        doc = json.loads(FsPath(path).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"--entry {text!r}: {path} is not a readable JSON file ({err})") from err
    return name, scenario_from_entry(doc)


def parse_method(text: str) -> tuple[str, list[str]]:
    """``"NAME=GLOB[,GLOB...]"`` -> (name, sorted run folders); ValueError if none match."""
    name, sep, pattern = text.partition("=")
    if not sep or not name or not pattern:
        raise ValueError(f"--method expects NAME=GLOB, got {text!r}")
    runs = sorted({p for g in pattern.split(",") for p in glob.glob(g) if FsPath(p).is_dir()})
    if not runs:
        raise ValueError(f"--method {text!r}: no run folder matches {pattern!r}")
    return name, runs


def evaluate(methods: dict[str, list[str]], scenarios: Sequence[str], cases: int,
             workers: int, entries: Mapping[str, Scenario] | None = None,
             extra: Sequence[str] = ()) -> dict[str, dict[str, np.ndarray]]:
    """Per policy label and metric: scores (runs, tasks), tasks = scenarios x cases.

    ``extra``: more policy specs (``lyapunov@tuned``, ``mpc``), each one run labelled by
    its spec and compared with the baselines like a method. A baseline that refuses a
    scenario (ilos on a dynamic fleet) scores NaN there.
    """
    from agents.policies import load_policy

    jobs, labels = [], {}
    for sname in scenarios:
        sc = scenario_of(sname, entries)
        cs = tuple(make_case(sname, sc, i) for i in range(cases))
        for base in BASELINES:
            try:
                load_policy(base, sc)
            except ValueError:
                continue
            jobs.append(Job(base, 0, base, sc, cs))
        for label, runs in methods.items():
            jobs.extend(Job(label, k, run, sc, cs) for k, run in enumerate(runs))
        jobs.extend(Job(spec, 0, spec, sc, cs) for spec in extra)
    for label, runs in methods.items():
        labels[label] = len(runs)
    labels.update({spec: 1 for spec in extra})
    labels.update({b: 1 for b in BASELINES})
    results = run_jobs(jobs, workers)
    tasks = [(s, i) for s in scenarios for i in range(cases)]
    col = {t: j for j, t in enumerate(tasks)}
    out: dict[str, dict[str, np.ndarray]] = {
        lab: {m: np.full((n, len(tasks)), np.nan) for m in METRICS} for lab, n in labels.items()}
    for r in results:
        for m in METRICS:
            out[r.label][m][r.run, col[(r.scenario_name, r.index)]] = r.metrics[m]
    return out


def _signed(x: np.ndarray, metric: str) -> np.ndarray:
    return x if METRICS[metric][1] else -x


def summarise(scores: dict[str, dict[str, np.ndarray]], scenarios: Sequence[str],
              cases: int, n_boot: int = stats.N_BOOT) -> dict[str, Any]:
    """IQM (mean for success) with CI, and probability of improvement over each baseline,
    overall and per scenario, for every policy label."""
    groups = np.repeat(np.arange(len(scenarios)), cases)
    doc: dict[str, Any] = {}
    for label, per in scores.items():
        entry: dict[str, Any] = {"runs": int(per["formation_rms"].shape[0]), "overall": {},
                                 "per_scenario": {}}
        for part, mask in [("overall", np.ones(len(groups), bool))] + [
                (s, groups == k) for k, s in enumerate(scenarios)]:
            res: dict[str, Any] = {"mean_formation_rms": float(np.mean(
                per["formation_rms"][:, mask]))}
            for m in METRICS:
                x = per[m][:, mask]
                if np.isnan(x).any():
                    continue
                est = (stats.mean_ci if m == "success" else stats.iqm_ci)(
                    x, groups[mask], n_boot=n_boot)
                res[m] = list(est)
                for base in BASELINES:
                    y = scores[base][m][:, mask]
                    if label in BASELINES or np.isnan(y).any():
                        continue
                    poi = stats.probability_of_improvement(
                        _signed(x, m), _signed(y, m), groups[mask], n_boot=n_boot)
                    res[f"poi_{base}_{m}"] = list(poi)
            if part == "overall":
                entry["overall"] = res
            else:
                entry["per_scenario"][part] = res
        doc[label] = entry
    return doc


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def _ci(e: Sequence[float] | None) -> str:
    return "n/a" if e is None else f"{_fmt(e[0])} [{_fmt(e[1])}, {_fmt(e[2])}]"


def markdown(doc: dict[str, Any], scenarios: Sequence[str], cases: int) -> str:
    """The README tables: overall, then probability of improvement per scenario."""
    lines = [f"Scenarios: {', '.join(scenarios)} ({cases} cases each). IQM over seeds x cases "
             "(success: mean) [95% stratified-bootstrap CI]; P(better than ...) per case, "
             "averaged per scenario then over scenarios.", "",
             "| method | seeds | formation RMS [m] | last-half formation RMS [m] | S7 success | "
             "P(better) vs lyapunov: RMS / last half / success | vs ilos: RMS / last half / "
             "success |", "|---|---:|---|---|---|---|---|"]
    for label, e in doc.items():
        o = e["overall"]
        pois = []
        for base in BASELINES:
            cells = [o.get(f"poi_{base}_{m}") for m in METRICS]
            pois.append("—" if label == base else " / ".join(_ci(c) for c in cells))
        lines.append(f"| {label} | {e['runs']} | {_ci(o.get('formation_rms'))} | "
                     f"{_ci(o.get('formation_rms_last_half'))} | {_ci(o.get('success'))} | "
                     f"{pois[0]} | {pois[1]} |")
    lines += ["", "Mean formation RMS [m] per scenario (seeds x cases):", "",
              "| method | " + " | ".join(scenarios) + " |", "|---|" + "---:|" * len(scenarios)]
    for label, e in doc.items():
        cells = [_fmt(e["per_scenario"][s]["mean_formation_rms"]) for s in scenarios]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "P(better than lyapunov) on formation RMS, per scenario:", "",
              "| method | " + " | ".join(scenarios) + " |",
              "|---|" + "---|" * len(scenarios)]
    for label, e in doc.items():
        if label in BASELINES:
            continue
        cells = [_ci(e["per_scenario"][s].get("poi_lyapunov_formation_rms")) for s in scenarios]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _whiskers(e: Sequence[float]) -> list[list[float]]:
    """Error-bar lengths of an estimate (a percentile CI may exclude its point: clipped)."""
    return [[max(0.0, e[0] - e[1])], [max(0.0, e[2] - e[0])]]


def figure(doc: dict[str, Any], path: FsPath) -> None:
    """Row 1: IQM (success: mean) per metric; row 2: P(better than each baseline)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(doc)
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    y = np.arange(len(labels))
    for j, (m, (title, _)) in enumerate(METRICS.items()):
        ax = axes[0, j]
        for k, lab in enumerate(labels):
            e = doc[lab]["overall"].get(m)
            if e is None:
                continue
            ax.errorbar([e[0]], [k], xerr=_whiskers(e), fmt="o",
                        color=f"C{k}", capsize=3)
        ax.set_yticks(y, labels)
        ax.invert_yaxis()
        ax.set_xlabel(("mean " if m == "success" else "IQM ") + title)
        ax.grid(axis="x", alpha=0.3)
        ax = axes[1, j]
        learned = [lab for lab in labels if lab not in BASELINES]
        for k, lab in enumerate(learned):
            for b, (base, marker) in enumerate(zip(BASELINES, ("o", "s"), strict=True)):
                e = doc[lab]["overall"].get(f"poi_{base}_{m}")
                if e is None:
                    continue
                ax.errorbar([e[0]], [k + 0.15 * (2 * b - 1)],
                            xerr=_whiskers(e), fmt=marker,
                            color=f"C{labels.index(lab)}", mfc="white" if b else None,
                            capsize=3, label=f"vs {base}" if k == 0 else None)
        ax.axvline(0.5, color="0.5", lw=0.8, ls="--")
        ax.set_xlim(0, 1)
        ax.set_yticks(np.arange(len(learned)), learned)
        ax.invert_yaxis()
        ax.set_xlabel(f"P(better than baseline), {title.split(' [')[0]}")
        ax.grid(axis="x", alpha=0.3)
    handles, names = axes[1, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=2)
    fig.suptitle("Learned agents (IQM over seeds x cases, 95% stratified-bootstrap CIs)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_cases(scores: dict[str, dict[str, np.ndarray]], methods: dict[str, list[str]],
                scenarios: Sequence[str], cases: int, path: FsPath) -> None:
    """Every per-case score: policy, run folder, scenario, case, metrics."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["policy", "run", "scenario", "case", *METRICS])
        tasks = [(s, i) for s in scenarios for i in range(cases)]
        for label, per in scores.items():
            runs = methods.get(label, [label])
            for k, run in enumerate(runs):
                for j, (s, i) in enumerate(tasks):
                    w.writerow([label, run, s, i, *(repr(float(per[m][k, j])) for m in METRICS)])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m benchmarks.learners``: evaluate, aggregate, write the table and figure."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.learners", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", action="append", default=[], metavar="NAME=GLOB",
                   help="a method's training runs (repeatable)")
    p.add_argument("--scenarios", required=True, help="comma-separated scenario names")
    p.add_argument("--entry", action="append", default=[], metavar="NAME=FILE",
                   help="a scenario NAME for --scenarios from a JSON curriculum entry "
                        "({\"scenario\": preset, \"overrides\": {...}}; repeatable)")
    p.add_argument("--baseline", action="append", default=[], metavar="SPEC",
                   help="another policy spec compared like a method, e.g. lyapunov@tuned or "
                        "mpc (repeatable)")
    p.add_argument("--cases", type=int, default=CASES_PER_SCENARIO)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--n-boot", type=int, default=stats.N_BOOT)
    p.add_argument("--out", required=True)
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        methods = dict(parse_method(m) for m in a.method)
        entries = dict(parse_entry(e) for e in a.entry)
        scenarios = [s for s in a.scenarios.split(",") if s]
        for s in scenarios:
            scenario_of(s, entries)
        from agents.policies import load_policy

        for spec in a.baseline:  # a bad spec is reported before any work
            load_policy(spec, scenario_of(scenarios[0], entries))
        if a.cases < 1:
            raise ValueError(f"--cases must be >= 1, got {a.cases}")
    except ValueError as err:
        print(f"benchmarks.learners: {err}", file=sys.stderr)
        return 2
    out = FsPath(a.out)
    out.mkdir(parents=True, exist_ok=True)
    scores = evaluate(methods, scenarios, a.cases, a.workers, entries, a.baseline)
    doc = summarise(scores, scenarios, a.cases, a.n_boot)
    write_cases(scores, methods, scenarios, a.cases, out / "cases.csv")
    (out / "learners.json").write_text(json.dumps(
        {"methods": methods, "scenarios": scenarios, "cases": a.cases, "results": doc},
        indent=1) + "\n")
    table = markdown(doc, scenarios, a.cases)
    (out / "learners.md").write_text(table)
    figure(doc, out / "learners.png")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
