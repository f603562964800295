"""The headroom figure: per scenario, how far the classical and learned rows are from the oracle.

    python -m benchmarks.headroom --results docs/baselines/bench_mpc [--results DIR ...] \\
        --row "paper's law=lyapunov" --row "tuned law=lyapunov@tuned" --row "ILOS=ilos" \\
        --row "MPC (oracle)=mpc" --learned residual_ppo_v1 [--learned NAME ...] \\
        --out docs/baselines/headroom

Reads the ``cases.csv`` of one or more ``coordpf bench`` results folders (a row may come
from any of them), keeps per scenario the cases every row has (paired), and writes
``headroom.png`` (one panel per scenario: each row's mean formation RMS over the cases
with its 95% percentile-bootstrap interval, linear axis), ``headroom.md`` and
``headroom.json`` (per scenario: the rows' means and intervals, the best learned
policy, and the probability that each reference row ``--versus`` improves on the paper's
law and on ILOS, :func:`benchmarks.stats.probability_of_improvement`), and, pooled per
operating condition (the label after ``@`` of the scenario names; ``none`` without) and
over all scenarios, the probability that each ``--versus`` row improves on every other
row, with the scenarios as groups (each scenario weighs the same). ``--learned``
names bench policy labels of learned policies (repeatable): the figure's "best learned"
row is, per scenario, the one of them with the lowest mean, so the figure is regenerated
as new policies ship by passing their labels.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from benchmarks import stats
from benchmarks.cases import split_name

BEST_LEARNED = "best learned"
METRIC = "formation_rms"


def read_cases(folders: Sequence[str]) -> dict[str, dict[tuple[str, int], list[float]]]:
    """policy label -> (scenario, case) -> the metric of each run (several for a group).

    A later folder's rows replace an earlier folder's for the same policy, scenario and
    case, so a few rerun rows can be passed after the folder they update.
    """
    out: dict[str, dict[tuple[str, int], list[float]]] = {}
    for folder in folders:
        path = FsPath(folder) / "cases.csv"
        if not path.is_file():
            raise ValueError(f"--results {folder!r}: no cases.csv there (a coordpf bench "
                             "results folder holds one)")
        here: dict[str, dict[tuple[str, int], list[float]]] = {}
        with open(path, newline="") as fh:
            for row in csv.DictReader(fh):
                key = (row["scenario"], int(row["case"]))
                here.setdefault(row["policy"], {}).setdefault(key, []).append(float(row[METRIC]))
        for policy, runs in here.items():
            out.setdefault(policy, {}).update(runs)
    return out


def parse_row(text: str) -> tuple[str, str]:
    """``"DISPLAY=LABEL"`` (or ``LABEL``, displayed as itself)."""
    name, sep, label = text.partition("=")
    return (name, label) if sep and name and label else (text, text)


def headroom(cases: dict[str, dict[tuple[str, int], list[float]]], rows: Sequence[tuple[str, str]],
             learned: Sequence[str], versus: Sequence[str], n_boot: int = stats.N_BOOT
             ) -> dict[str, Any]:
    """Per scenario: the paired cases, each row's mean and CI, the best learned row, and
    P(row better than the paper's law / ILOS) for the ``versus`` rows."""
    labels = [lab for _, lab in rows] + list(learned)
    missing = [lab for lab in labels if lab not in cases]
    if missing:
        raise ValueError(f"policy label(s) {missing} are in none of the results; found "
                         f"{sorted(cases)}")
    scenarios = list(dict.fromkeys(s for s, _ in cases[rows[0][1]]))
    doc: dict[str, Any] = {}
    for s in scenarios:
        rows_here = [(n, lab) for n, lab in rows if any(k[0] == s for k in cases[lab])]
        learned_here = [lab for lab in learned if any(k[0] == s for k in cases[lab])]
        keys = sorted(set.intersection(*(
            {k for k in cases[lab] if k[0] == s} for _, lab in rows_here),
            *({k for k in cases[lab] if k[0] == s} for lab in learned_here)))
        if not keys:
            continue
        score = {lab: np.array([np.mean(cases[lab][k]) for k in keys])
                 for lab in [lab for _, lab in rows_here] + learned_here}
        entry: dict[str, Any] = {"cases": len(keys), "rows": {}}
        for name, lab in rows_here:
            entry["rows"][name] = {"label": lab, **_estimate(score[lab], n_boot)}
        if learned_here:
            best = min(learned_here, key=lambda lab: float(score[lab].mean()))
            entry["rows"][BEST_LEARNED] = {"label": best, **_estimate(score[best], n_boot)}
        for name, lab in rows_here:
            if lab not in versus:
                continue
            for ref in ("lyapunov", "ilos"):
                if ref in score and ref != lab:
                    p = stats.probability_of_improvement(score[lab][None], score[ref][None],
                                                         n_boot=n_boot)
                    entry["rows"][name][f"p_better_than_{ref}"] = list(p)
        doc[s] = entry
    return doc


#: the key of the comparison over every scenario in :func:`pooled`
ALL = "all"


def pooled(cases: dict[str, dict[tuple[str, int], list[float]]],
           rows: Sequence[tuple[str, str]], versus: Sequence[str],
           n_boot: int = stats.N_BOOT) -> dict[str, dict[str, dict[str, Any]]]:
    """condition -> versus row -> other row -> P(versus row better) [point, low, high] with
    the paired cases and scenarios behind it: per operating condition and over ``all``,
    on the cases both rows have, the scenarios as groups."""
    names = dict((lab, n) for n, lab in rows)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for v in versus:
        if v not in names:
            raise ValueError(f"--versus {v!r} is not the label of a --row; rows: "
                             f"{list(names)}")
        for other, other_name in names.items():
            if other == v:
                continue
            keys = sorted(set(cases[v]) & set(cases[other]))
            by: dict[str, list[tuple[str, int]]] = {}
            for k in keys:
                by.setdefault(split_name(k[0])[1], []).append(k)
            if len(by) > 1:
                by[ALL] = keys
            for cond, ks in by.items():
                x = np.array([np.mean(cases[v][k]) for k in ks])
                y = np.array([np.mean(cases[other][k]) for k in ks])
                p = stats.probability_of_improvement(x[None], y[None],
                                                     groups=[k[0] for k in ks], n_boot=n_boot)
                out.setdefault(cond, {}).setdefault(names[v], {})[other_name] = {
                    "p_better": list(p), "cases": len(ks),
                    "scenarios": len({k[0] for k in ks})}
    return out


def pooled_markdown(pool: dict[str, dict[str, dict[str, Any]]], names: Sequence[str]) -> str:
    """The pooled comparisons as one table: a line per (condition, versus row)."""
    if not pool:
        return ""
    lines = ["", "P(row better than ...) on formation RMS, pooled per operating condition "
             "and over all scenarios (scenarios as groups) [95% CI]:", "",
             "| condition | row | scenarios | cases | " + " | ".join(f"vs {n}" for n in names)
             + " |", "|---|---|---:|---:|" + "---|" * len(names)]
    for cond, by_row in pool.items():
        for row, others in by_row.items():
            any_other = next(iter(others.values()))
            cells = [("—" if n not in others else "{:.2f} [{:.2f}, {:.2f}]".format(
                *others[n]["p_better"])) for n in names]
            lines.append(f"| {cond} | {row} | {any_other['scenarios']} | "
                         f"{any_other['cases']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _estimate(x: np.ndarray, n_boot: int) -> dict[str, float]:
    e = stats.bootstrap_mean(x, n_boot=n_boot)
    return {"mean": e.value, "lo": e.low, "hi": e.high}


def markdown(doc: dict[str, Any], names: Sequence[str], versus: Sequence[str]) -> str:
    head = ["scenario", "cases", *names]
    lines = ["Mean formation RMS [m] over the paired cases [95% bootstrap CI]; "
             "P(better): the probability of improvement per case [95% CI].", "",
             "| " + " | ".join(head) + " |", "|---|---:|" + "---|" * len(names)]
    for s, e in doc.items():
        cells = []
        for n in names:
            r = e["rows"].get(n)
            cells.append("—" if r is None else f"{r['mean']:.3g} [{r['lo']:.3g}, {r['hi']:.3g}]"
                         + (f" ({r['label']})" if n == BEST_LEARNED else ""))
        lines.append(f"| {s} | {e['cases']} | " + " | ".join(cells) + " |")
    for n in names:
        rows = [(s, e["rows"][n]) for s, e in doc.items() if n in e["rows"]]
        keys = [k for k in ("p_better_than_lyapunov", "p_better_than_ilos")
                if any(k in r for _, r in rows)]
        if not keys or not any(r["label"] in versus for _, r in rows):
            continue
        lines += ["", f"P({n} better than ...) on formation RMS, per scenario:", "",
                  "| scenario | " + " | ".join(k.replace("p_better_than_", "vs ")
                                               for k in keys) + " |",
                  "|---|" + "---|" * len(keys)]
        for s, r in rows:
            cells = [("—" if k not in r else f"{r[k][0]:.2f} [{r[k][1]:.2f}, {r[k][2]:.2f}]")
                     for k in keys]
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(doc: dict[str, Any], names: Sequence[str], path: FsPath) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = list(doc)
    cols = min(6, len(scen))
    nrows = math.ceil(len(scen) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(2.6 * cols, 1.9 * nrows + 0.8),
                             squeeze=False, layout="constrained")
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, (ax, s) in enumerate(zip(axes.ravel(), scen, strict=False)):
        for k, n in enumerate(names):
            r = doc[s]["rows"].get(n)
            if r is None:
                continue
            ax.errorbar([r["mean"]], [k], xerr=[[max(r["mean"] - r["lo"], 0.0)],
                                                [max(r["hi"] - r["mean"], 0.0)]],
                        fmt="o", ms=4, capsize=2, color=colors[k % len(colors)])
        ax.set_yticks(range(len(names)), names if j % cols == 0 else [], fontsize=6)
        ax.set_ylim(len(names) - 0.5, -0.5)
        ax.set_xlim(left=0.0)
        ax.tick_params(axis="x", labelsize=6)
        ax.set_title(f"{s} ({doc[s]['cases']} cases)", fontsize=7)
        ax.grid(axis="x", alpha=0.3)
        ax.set_xlabel("formation RMS [m]", fontsize=6)
    for ax in axes.ravel()[len(scen):]:
        ax.axis("off")
    from matplotlib.lines import Line2D

    key = [Line2D([], [], color=colors[k % len(colors)], marker="o", ls="", label=n)
           for k, n in enumerate(names)]
    fig.legend(handles=key, loc="outside lower center", ncol=len(names), fontsize=8)
    fig.suptitle("Headroom: mean formation RMS per scenario over the same cases, 95% "
                 "bootstrap CI (linear axes from 0)", fontsize=10)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.headroom", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--results", action="append", required=True, metavar="DIR",
                   help="a coordpf bench results folder (repeatable; a later folder's rows "
                        "replace an earlier one's for the same policy, scenario and case)")
    p.add_argument("--row", action="append", required=True, metavar="DISPLAY=LABEL",
                   help="a row: display name and bench policy label (repeatable, in order; "
                        "the paper's law is label lyapunov, ILOS ilos)")
    p.add_argument("--learned", action="append", default=[], metavar="LABEL",
                   help="a learned policy's bench label (repeatable): the best learned row")
    p.add_argument("--versus", action="append", default=[], metavar="LABEL",
                   help="rows whose P(better than the paper's law / ILOS) is reported")
    p.add_argument("--n-boot", type=int, default=stats.N_BOOT)
    p.add_argument("--out", required=True, help="output folder")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        rows = [parse_row(r) for r in a.row]
        cases = read_cases(a.results)
        doc = headroom(cases, rows, a.learned, a.versus, a.n_boot)
        pool = pooled(cases, rows, a.versus, a.n_boot)
    except ValueError as err:
        print(f"benchmarks.headroom: {err}", file=sys.stderr)
        return 2
    out = FsPath(a.out)
    out.mkdir(parents=True, exist_ok=True)
    names = [n for n, _ in rows] + ([BEST_LEARNED] if a.learned else [])
    (out / "headroom.json").write_text(json.dumps(
        {"results": a.results, "rows": rows, "learned": a.learned, "versus": a.versus,
         "metric": METRIC, "scenarios": doc, "pooled": pool}, indent=1) + "\n")
    table = markdown(doc, names, a.versus) + pooled_markdown(pool, [n for n, _ in rows])
    (out / "headroom.md").write_text(table)
    figure(doc, names, out / "headroom.png")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
