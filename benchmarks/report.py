"""Aggregates and reports of a benchmark run: statistics per scenario and suite (and, from
suite v2 on, per operating condition), the per-case CSV and the markdown tables (the
statistics themselves are :mod:`benchmarks.stats`).
"""

from __future__ import annotations

import csv
import io
import math
import os
import zlib
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks import stats
from benchmarks.cases import NO_CONDITION, Case, Suite, has_condition_axis, split_name
from benchmarks.records import METRICS, POI_METRICS, TABLE_METRICS, CaseResult, PolicyEntry
from coordpf_env.metrics import PER_VEHICLE

N_BOOT = stats.N_BOOT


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


#: prefix of a condition group's bootstrap-seed name (no scenario name starts with it)
CONDITION_GROUP = "@"


def aggregate(results: Sequence[CaseResult], entries: Sequence[PolicyEntry], suite: Suite,
              reference: str, seed: int, n_boot: int = N_BOOT) -> dict[str, Any]:
    """Per scenario and at suite level, for every policy and metric: the mean and the IQM
    over runs x cases with 95% stratified-bootstrap intervals (cases resampled within
    each scenario, runs within each case; :mod:`benchmarks.stats`), and the paired
    probability of improvement over ``reference`` for the ordered metrics.

    A suite with the conditions axis (v2 on) also gets the same statistics per
    condition (:meth:`~benchmarks.cases.Suite.by_condition`: the cases of every base
    scenario under that condition, resampled within each base scenario) under
    ``condition_aggregates`` and ``condition_probability_of_improvement``.
    """
    groups = {"suite": list(suite.cases), **{k: list(v) for k, v in suite.by_scenario().items()}}
    agg, poi = _aggregate_groups(results, entries, groups, reference, seed, n_boot, "")
    out: dict[str, Any] = {"aggregates": agg, "probability_of_improvement": poi}
    if has_condition_axis(suite.version):
        cond = {k: list(v) for k, v in suite.by_condition().items()}
        cagg, cpoi = _aggregate_groups(results, entries, cond, reference, seed, n_boot,
                                       CONDITION_GROUP)
        out.update(condition_aggregates=cagg, condition_probability_of_improvement=cpoi)
    return out


def _aggregate_groups(results: Sequence[CaseResult], entries: Sequence[PolicyEntry],
                      groups: dict[str, list[Case]], reference: str, seed: int, n_boot: int,
                      prefix: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(aggregates, probabilities of improvement) of each group of cases; the cases of a
    group are stratified by their base scenario (their scenario in the ideal world)."""
    agg: dict[str, Any] = {}
    poi: dict[str, Any] = {}
    for gname, cases in groups.items():
        labels = [split_name(c.scenario_name)[0] if prefix else str(c.scenario_name)
                  for c in cases]
        agg[gname] = {}
        for metric in METRICS:
            bseed = _boot_seed(seed, prefix + gname, metric)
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
    return agg, poi


# --------------------------------------------------------------------------- writers
def _fmt(x: float) -> str:
    return repr(float(x))


def write_cases_csv(path: FsPath, results: Sequence[CaseResult], suite: Suite) -> None:
    """Every per-case number (fleet metrics, then every S7 metric per vehicle as a
    space-separated list in vehicle order); floats as ``repr`` so equal runs give equal
    bytes. From suite v2 on a ``condition`` column follows ``scenario`` (v1's columns
    are v1's exactly)."""
    hashes = suite.config_hashes()
    axis = has_condition_axis(suite.version)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["suite", "suite_version", "policy", "run", "run_spec", "scenario",
                *(["condition"] if axis else []), "case", "seed",
                "config_hash", "n_vehicles", "steps", *METRICS,
                *(f"{k}_per_vehicle" for k in PER_VEHICLE)])
    for r in results:
        n = suite.scenarios[r.scenario_name].n_vehicles
        per = [" ".join(_fmt(r.metrics[f"{k}/{i}"]) for i in range(n)) for k in PER_VEHICLE]
        spec = os.path.relpath(r.spec) if os.path.isabs(r.spec) else r.spec
        cond = [split_name(r.scenario_name)[1]] if axis else []
        w.writerow([suite.name, suite.version, r.label, r.run, spec, r.scenario_name, *cond,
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


#: metrics of the per-condition table
CONDITION_METRICS = ("formation_rms", "formation_rms_last_half", "delta_s_rms", "success")


def _condition_table(report: dict[str, Any], entries: Sequence[PolicyEntry],
                     reference: str) -> list[str]:
    """One row per (condition, policy): means [95% CI] (a group also its IQMs), the
    probability of beating the reference on formation RMS, and the formation RMS (whole
    episode, last half) relative to the same policy's in the ideal world of the same
    base scenarios."""
    agg = report["condition_aggregates"]
    poi = report["condition_probability_of_improvement"]
    head = ["condition", "policy", "stat", *CONDITION_METRICS,
            "P(beats ref), formation_rms", "formation_rms / none",
            "formation_rms_last_half / none"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for cond, cells in agg.items():
        for e in entries:
            c = cells[e.label]
            for key in ("mean", "iqm") if e.is_group else ("mean",):
                vals = [_cell(c[m], key) for m in CONDITION_METRICS]
                if e.label == reference:
                    beat = "(reference)"
                else:
                    p = poi[e.label][cond]["formation_rms"]
                    beat = f"{p['p']:.2f} [{p['lo']:.2f}, {p['hi']:.2f}]"
                ideal = agg.get(NO_CONDITION, {}).get(e.label, {})
                ratios = []
                for m in ("formation_rms", "formation_rms_last_half"):
                    ref = ideal[m][key] if m in ideal else math.nan
                    ratios.append(_short(c[m][key] / ref) if ref > 0 else "nan")
                stat = "IQM" if key == "iqm" else "mean"
                lines.append(f"| {cond} | {e.label} | {stat} | " + " | ".join(vals)
                             + f" | {beat} | " + " | ".join(ratios) + " |")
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
    if report.get("condition_aggregates"):
        bases = sorted({split_name(c.scenario_name)[0] for cs in suite.by_condition().values()
                        for c in cs})
        lines += ["## Per operating condition (SPEC S8)", "",
                  f"Cases of the base scenarios {', '.join(f'`{b}`' for b in bases)} under "
                  "each condition (`none`: their ideal cases; the same initial conditions "
                  "under every condition), resampled within each base scenario. "
                  "`/ none`: the policy's statistic under the condition over its own in the "
                  "ideal world (the whole-episode RMS is dominated by the initial transient, "
                  "the last half by the steady state the condition leaves); figures "
                  "`bars_conditions_<metric>.png`.",
                  "", *_condition_table(report, entries, reference), ""]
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
