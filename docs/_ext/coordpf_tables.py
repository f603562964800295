"""Tables of the documentation, generated from the code and from committed result files.

Each table is a function returning Markdown, so that the site (the ``coordpf-table``
directive below), the README check (``tests/test_docs.py``) and a terminal
(``python docs/_ext/coordpf_tables.py NAME [ARG=VALUE ...]``) render the same text:
the numbers in the documentation cannot drift from the code or from the results.

In a page::

    ```{coordpf-table} observation
    :scenario: paper_lossy
    ```
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent


def _row(cells: Sequence[Any]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], align: str = "") -> str:
    """A Markdown table; ``align`` has one character per column (``r`` right, else left)."""
    rule = ["---:" if a == "r" else "---" for a in align.ljust(len(header))]
    return "\n".join([_row(header), _row(rule), *(_row(r) for r in rows)])


def _g(x: float, digits: int = 3) -> str:
    return "∞" if math.isinf(x) else f"{x:.{digits}g}"


def _first_line(obj: Any) -> str:
    doc = (getattr(obj, "__doc__", None) or "").strip()
    return doc.split("\n\n")[0].replace("\n", " ").strip()


def split_row(row: str, width: int | None = None) -> list[str]:
    """The cells of a Markdown table row; with ``width``, surplus cells (a bare ``|`` in
    the last column's text, e.g. ``|(surge, sway)|``) are joined back into the last one."""
    raw = row.strip().removeprefix("|").removesuffix("|").split("|")
    if width is not None and len(raw) > width:
        raw = [*raw[:width - 1], "|".join(raw[width - 1:])]
    return [c.strip() for c in raw]


def escape_cells(markdown: str) -> str:
    """A Markdown table whose cells may hold bare ``|``, with those escaped (``\\|``)."""
    lines = markdown.splitlines()
    width = len(split_row(lines[0]))
    return "\n".join(_row(c.replace("|", "\\|") for c in split_row(line, width))
                     for line in lines)


def _load(entry_point: str) -> Any:
    module, name = entry_point.split(":")
    return getattr(importlib.import_module(module), name)


# --------------------------------------------------------------------------- the env
def observation(scenario: str = "paper", minimal: bool = False) -> str:
    """The per-agent observation of ``scenario`` (:func:`coordpf_env.env.observation_table`)."""
    from coordpf_env.env import observation_table

    return escape_cells(observation_table(scenario, minimal_obs=minimal))


def reward() -> str:
    """The reward's terms, scales and default weights (:mod:`coordpf_env.reward`)."""
    from coordpf_env.reward import SCALES, TERMS
    from coordpf_env.scenario import RewardWeights

    weights = RewardWeights()
    quantity = {"cross_track": "y_e", "heading": "psi_e", "along_track": "s_e",
                "coordination": "delta_s", "speed": "v - v_d",
                "effort": "u (normalised action)"}
    units = {"cross_track": "m", "heading": "rad", "along_track": "m", "coordination": "m",
             "speed": "m/s"}
    rows = []
    for term in TERMS:
        if term == "termination":
            rows.append((f"`{term}`", "steps left to the horizon", "—",
                         "sum of the weights per step left"))
            continue
        scale = f"{SCALES[term]:g} {units[term]}" if term in SCALES else "—"
        rows.append((f"`{term}`", f"`{quantity[term]}`", scale, f"{getattr(weights, term):g}"))
    return _table(("term", "x_k", "scale c_k", "default weight"), rows)


def infos() -> str:
    """The ParallelEnv's per-agent info keys (:func:`coordpf_env.infos.info_table`)."""
    from coordpf_env.infos import info_table

    return escape_cells(info_table())


def env_ids() -> str:
    """Every registered id with its registry, task version, entry point and summary."""
    from coordpf_env import registration as reg

    def task(env_id: str) -> str:
        return reg.version_kwargs(env_id).get("version", "v0")

    rows = []
    pz = ", ".join(f"`{k}`" for k in reg.PETTINGZOO_ENVS)
    for env_id in (reg.PETTINGZOO_ID, reg.PETTINGZOO_ID_V1):
        rows.append((f"`{env_id}`", f"PettingZoo ({pz}; 1.27+)", task(env_id),
                     f"`{reg.PETTINGZOO_ENVS['parallel']}`",
                     _first_line(_load(reg.PETTINGZOO_ENVS["parallel"]))))
    from baselines import envs as upper

    for env_id, (entry, vector) in reg.GYMNASIUM_ENVS.items():
        rows.append((f"`{env_id}`", "Gymnasium (`make`, `make_vec`)", task(env_id),
                     f"`{entry}`", _first_line(_load(entry))))
        del vector
    for env_id, (entry, vector) in upper.GYMNASIUM_ENVS.items():
        rows.append((f"`{env_id}`", "Gymnasium (`make`, `make_vec`; `import baselines`)",
                     task(env_id), f"`{entry}`", _first_line(_load(entry))))
        del vector
    return _table(("id", "registry", "task", "entry point", "what"), rows)


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "(" + ", ".join(_fmt_value(x) for x in v) + ("," if len(v) == 1 else "") + ")"
    return str(v)


def scenarios() -> str:
    """Every preset of :data:`coordpf_env.SCENARIOS`, its numbers as the code holds them."""
    from coordpf_env import SCENARIOS

    rows = []
    for name, sc in SCENARIOS.items():
        parts = [f.name for f in dataclasses.fields(sc.conditions)
                 if getattr(sc.conditions, f.name) is not None] if sc.conditions else []
        v1 = sc.v1_d if isinstance(sc.v1_d, float) else type(sc.v1_d).__name__
        rows.append((f"`{name}`", type(sc.path).__name__, sc.n_vehicles,
                     _fmt_value(tuple(sc.offsets)), _fmt_value(v1), f"{sc.k_v:g}",
                     f"{sc.dt:g}", f"{sc.horizon:g}", f"{sc.corridor:g}",
                     "fixed" if type(sc.start).__name__ == "FixedStart" else "random",
                     sc.vehicle.name, ", ".join(parts) or "—"))
    return _table(("name", "path", "N", "offsets d_i [m]", "v_1^d [m/s]", "k_v [m/s]",
                   "dt [s]", "horizon [s]", "corridor [m]", "start", "vehicle",
                   "conditions (S8)"), rows, "llr")


def fields(cls: str) -> str:
    """A config dataclass's fields: default and allowed values (its validation specs)."""
    from coordpf_env.validate import SPEC_KEY

    obj = _load(cls)
    rows = []
    for f in dataclasses.fields(obj):
        if f.default is not dataclasses.MISSING:
            default = _fmt_value(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = repr(f.default_factory())
        else:
            default = "(required)"
        rule = f.metadata.get(SPEC_KEY)
        allowed = rule.describe().removeprefix("must be ") if rule is not None else ""
        rows.append((f"`{f.name}`", f"`{default}`", allowed))
    return _table(("field", "default", "allowed"), rows)


# --------------------------------------------------------------------------- results
def _json(file: str) -> dict[str, Any]:
    path = (DOCS / file).resolve()
    return json.loads(path.read_text())


def _ci(stat: dict[str, float], key: str = "mean", digits: int = 3) -> str:
    return (f"{_g(stat[key], digits)} [{_g(stat[key + '_lo'], digits)}, "
            f"{_g(stat[key + '_hi'], digits)}]")


#: (metric, column title) of the benchmark tables
SUITE_COLUMNS = (("formation_rms", "formation RMS [m]"),
                 ("formation_rms_last_half", "last-half formation RMS [m]"),
                 ("formation_final", "final formation error [m]"),
                 ("delta_s_rms", "Δs RMS, followers [m]"),
                 ("success", "S7 success"), ("effort", "effort"))


def suite(file: str, group: str = "suite", metrics: str = "") -> str:
    """A results.json's table for one group (``suite`` or a scenario): mean [95% CI]."""
    doc = _json(file)
    agg = doc["aggregates"][group]
    cols = [c for c in SUITE_COLUMNS if not metrics or c[0] in metrics.split(",")]
    rows = []
    for label, per in agg.items():
        cells = []
        for m, _ in cols:
            cells.append(f"{per[m]['mean']:.2f}" if m == "success"
                         else _g(per[m]["mean"]) if m == "effort" else _ci(per[m]))
        rows.append((f"`{label}`", *cells))
    return _table(("policy", *(t for _, t in cols)), rows)


def improvement(file: str, group: str = "suite",
                metrics: str = "formation_rms,formation_rms_last_half,success") -> str:
    """P(policy beats the reference on a case) [95% CI] from a results.json."""
    doc = _json(file)
    ms = metrics.split(",")
    rows = []
    for label, per in doc["probability_of_improvement"].items():
        rows.append((f"`{label}`", *(
            f"{per[group][m]['p']:.2f} [{per[group][m]['lo']:.2f}, {per[group][m]['hi']:.2f}]"
            for m in ms)))
    titles = dict(SUITE_COLUMNS)
    return _table(("policy", *(titles.get(m, m) for m in ms)), rows)


def conditions(file: str, metric: str = "formation_rms_last_half", exclude: str = "") -> str:
    """A suite v2 results.json's per-condition table: mean [95% CI] of ``metric`` and
    P(beats the reference on a case) on it (``exclude``: comma-separated policies left out)."""
    doc = _json(file)
    agg = doc["condition_aggregates"]
    poi = doc.get("condition_probability_of_improvement", {})
    labels = [x for x in next(iter(agg.values())) if x not in exclude.split(",")]
    rows = []
    for group, per in agg.items():
        cells = []
        for label in labels:
            cell = _ci(per[label][metric])
            p = poi.get(label, {}).get(group, {}).get(metric)
            cells.append(cell + (f", P {p['p']:.2f}" if p else ""))
        rows.append((f"`{group.removeprefix('@')}`", *cells))
    return _table(("condition", *(f"`{x}`" for x in labels)), rows)


def comm(file: str, metric: str = "formation_final") -> str:
    """A comm run's table: per fleet size and topology, the mean [95% CI] of ``metric``
    of every policy at each per-edge loss (the scenarios ``comm_n<N>_<topology>_loss<p>``)."""
    doc = _json(file)
    agg = doc["aggregates"]
    names = re.compile(r"comm_n(\d+)_(\w+?)_loss(\d+)")
    cells: dict[tuple[int, str, str], dict[int, str]] = {}
    losses: set[int] = set()
    for group, per in agg.items():
        m = names.fullmatch(group)
        if m is None:
            continue
        n, topology, loss = int(m.group(1)), m.group(2), int(m.group(3))
        losses.add(loss)
        for label, stats in per.items():
            cells.setdefault((n, topology, label), {})[loss] = _ci(stats[metric])
    order = list(dict.fromkeys(m.group(2) for g in agg if (m := names.fullmatch(g))))
    keys = sorted(cells, key=lambda k: (k[0], order.index(k[1])))
    rows = [(n, topology, f"`{label}`", *(cells[(n, topology, label)][q] for q in sorted(losses)))
            for n, topology, label in keys]
    return _table(("N", "topology", "policy", *(f"loss {q} %" for q in sorted(losses))), rows,
                  "rll" + "r" * len(losses))


def command(file: str) -> str:
    """The command line and wall time recorded in a results.json (its ``--out`` shown as
    the committed folder that holds the file)."""
    doc = _json(file)
    run = doc["run"]
    argv = [a for a in run["argv"] if a != "bench"][:len(run["argv"])]
    if "--out" in argv:
        argv[argv.index("--out") + 1] = (DOCS / file).parent.relative_to(ROOT).as_posix()
    workers = "Ray" if run.get("ray") else f"{run['workers']} workers"
    return (f"`coordpf bench {' '.join(argv)}` ({doc['cases']} cases, {run['wall_s']:.0f} s "
            f"wall with {workers} on the project's 2-core machine shared with other jobs, coordpf "
            f"{doc['software'].get('coordpf', '?')})")


def learners(file: str) -> str:
    """The tables of a ``python -m benchmarks.learners`` run (its learners.json)."""
    from benchmarks.learners import markdown

    doc = _json(file)
    return markdown(doc["results"], doc["scenarios"], doc["cases"])


def headroom(file: str) -> str:
    """The tables of a ``python -m benchmarks.headroom`` run (its headroom.json)."""
    from benchmarks.headroom import BEST_LEARNED, markdown, pooled_markdown

    doc = _json(file)
    names = [n for n, _ in doc["rows"]] + ([BEST_LEARNED] if doc["learned"] else [])
    return (markdown(doc["scenarios"], names, doc.get("versus", []))
            + pooled_markdown(doc.get("pooled", {}), [n for n, _ in doc["rows"]]))


def dynamics_figures(file: str = "figures/s9_metrics.json") -> str:
    """Formation error per preset and law from ``python -m baselines.dynamics_figures``."""
    doc = _json(file)
    rows = []
    for preset, laws in doc.items():
        if not isinstance(laws, dict):
            continue
        for law, m in laws.items():
            if isinstance(m, dict) and "formation_final" in m:
                rows.append((f"`{preset}`", law, f"{m['formation_final']:.2g} m",
                             f"{m['formation_rms_last_half']:.2g} m"))
    return _table(("preset", "law", "final formation error", "RMS over the last half"), rows)


def demo(scenario: str = "paper", gamma: str = "1") -> str:
    """The S7 metrics that ``coordpf demo`` prints, computed now (the reference
    controller on ``scenario``, as the demo runs it)."""
    from baselines.demo import METRIC_ROWS
    from baselines.lyapunov import LyapunovController, LyapunovGains
    from coordpf_env.metrics import episode_metrics
    from coordpf_env.scenario import get_scenario
    from coordpf_env.simulate import simulate

    sc = get_scenario(scenario)
    gains = LyapunovGains(gamma=float(gamma))
    m = episode_metrics(simulate(sc, LyapunovController(gains, limits=sc.limits), seed=0))
    rows = [(f"`{key}`", text.replace("|", "\\|"), f"{_g(float(m[key]))} {unit}".strip())
            for key, unit, text in METRIC_ROWS]
    return _table(("metric", "meaning", "value"), rows)


def robustness(sweep: str, file: str = "figures/robustness.json", latency: str = "") -> str:
    """One sweep of ``python -m benchmarks.robustness``: the last-half formation error
    (mean [95% CI] over the cases) per level and policy."""
    doc = _json(file)
    rows = [r for r in doc["rows"] if r["sweep"] == sweep
            and (not latency or float(r.get("latency") or 0.0) == float(latency))]
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    levels = sorted({r["x"] for r in rows})
    cell = {(r["x"], r["policy"]): f"{_g(r['mean'])} [{_g(r['lo'])}, {_g(r['hi'])}]"
            for r in rows}
    unit = {"current": "current speed [m/s]", "noise": "noise [× PAPER_SENSING]",
            "link": "packet loss"}[sweep]
    return _table((unit, *(f"`{p}`" for p in policies)),
                  [(f"{x:g}", *(cell.get((x, p), "") for p in policies)) for x in levels])


def conditions_cost(file: str = "results/conditions_cost.json") -> str:
    """``python -m benchmarks.conditions_cost --json``: µs per step and the per-repeat
    ratios to conditions off, median [range], for each world count."""
    import statistics

    doc = _json(file)
    per_w = doc["variants"]
    header = ["conditions"]
    for w in per_w:
        header += [f"W = {w}: µs/step (median)", f"W = {w}: / off, median [range]"]
    rows = []
    for variant in next(iter(per_w.values())):
        cells: list[str] = [variant]
        for times in per_w.values():
            ratio = [t / o for t, o in zip(times[variant], times["off"], strict=True)]
            cells += [f"{1e6 * statistics.median(times[variant]):,.1f}",
                      f"{statistics.median(ratio):.2f} [{min(ratio):.2f}, {max(ratio):.2f}]"]
        rows.append(cells)
    note = (f"\n\n{doc['repeats']} interleaved repeats of {doc['seconds']:g} s per cell; "
            f"machine: {doc['machine']}.")
    return _table(header, rows, "l" + "r" * (len(header) - 1)) + note


TABLES: dict[str, Callable[..., str]] = {
    "conditions-cost": conditions_cost,
    "robustness": robustness,
    "demo": demo,
    "observation": observation, "reward": reward, "infos": infos, "env-ids": env_ids,
    "scenarios": scenarios, "fields": fields, "suite": suite, "improvement": improvement,
    "conditions": conditions, "command": command, "learners": learners, "comm": comm,
    "dynamics-figures": dynamics_figures, "headroom": headroom,
}


def render(name: str, **options: Any) -> str:
    """The Markdown of table ``name`` (a key of :data:`TABLES`)."""
    if name not in TABLES:
        raise ValueError(f"unknown table {name!r}; known: {sorted(TABLES)}")
    return TABLES[name](**options)


# --------------------------------------------------------------------------- docstrings
def _escape_bars(line: str) -> str:
    """``|x|`` (an absolute value in a plain-text docstring) is rst's substitution syntax:
    escape the bars outside inline literals."""
    parts = line.split("``")
    for i in range(0, len(parts), 2):  # even parts lie outside ``...``
        parts[i] = parts[i].replace("|", r"\|")
    return "``".join(parts)


def _list_table(rows: list[str], indent: str) -> list[str]:
    width = len(split_row(rows[0]))
    cells = [split_row(r, width) for r in rows]
    cells = [c for c in cells if not all(set(x) <= set("-: ") for x in c)]
    out = [f"{indent}.. list-table::", f"{indent}   :header-rows: 1", ""]
    for row in cells:
        out += [f"{indent}   * - {_escape_bars(row[0].replace('`', '``')) or '..'}"]
        out += [f"{indent}     - {_escape_bars(c.replace('`', '``')) or '..'}" for c in row[1:]]
    return [*out, ""]


_MARKDOWN_HEADING = re.compile(r"^(\s*)#{1,6} (.+)$")
_BULLET = re.compile(r"^(\s*)[-*] ")
#: a paragraph that is rst structure already (a list, a field, a directive, a comment)
_STRUCTURE = re.compile(r"^\s*([-*+] |\d+\. |:|\.\. )")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _paragraph_start(out: list[str]) -> str:
    """The first line of the paragraph that ends ``out``."""
    k = len(out) - 1
    while k > 0 and out[k - 1].strip():
        k -= 1
    return out[k] if out else ""


def plain_docstring(lines: list[str]) -> list[str]:
    """Make a plain-text docstring rst-safe in place of editing it: Markdown pipe tables
    become list tables, ``## headings`` rubrics, an indented block after a paragraph a
    literal block (formulas, commands, file trees), bullet lists get the blank lines rst
    needs around them, and bare ``|`` and ``(*`` are escaped."""
    out: list[str] = []
    bullet: int | None = None  # indent of the bullet list being continued
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.lstrip()
        if stripped.startswith("|") and i + 1 < len(lines) and \
                lines[i + 1].strip().startswith("|-"):
            j = i
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                j += 1
            if out and out[-1].strip():
                out.append("")
            out += _list_table(lines[i:j], line[:_indent(line)])
            bullet, i = None, j
            continue
        if (m := _MARKDOWN_HEADING.match(line)):
            out += ["", f"{m[1]}.. rubric:: {m[2].strip()}", ""]
            bullet, i = None, i + 1
            continue
        if stripped and out and not out[-1].strip() and len(out) > 1:
            start = _paragraph_start(out[:-1])
            prev = out[-2]
            if (_indent(line) > _indent(start) and not prev.rstrip().endswith("::")
                    and not _STRUCTURE.match(start) and bullet is None):
                if prev.rstrip().endswith(":"):
                    out[-2] = prev.rstrip() + ":"
                else:
                    out[-1:] = ["", f"{start[:_indent(start)]}::", ""]
                j = i
                while j < len(lines) and (not lines[j].strip()
                                          or _indent(lines[j]) > _indent(start)):
                    j += 1
                while j > i and not lines[j - 1].strip():
                    j -= 1
                out += lines[i:j]
                i = j
                continue
        if (m := _BULLET.match(line)):
            if out and out[-1].strip() and bullet is None:
                out.append("")
            bullet = len(m[1])
        elif bullet is not None and stripped and _indent(line) <= bullet:
            out.append("")
            bullet = None
        elif not stripped:
            bullet = None if i + 1 < len(lines) and not _BULLET.match(lines[i + 1]) else bullet
        out.append(_escape_bars(line).replace("(*", r"(\*"))
        i += 1
    return out


def _process_docstring(app: Any, what: str, name: str, obj: Any, options: Any,
                       lines: list[str]) -> None:
    lines[:] = plain_docstring(lines)


# --------------------------------------------------------------------------- Sphinx
def setup(app: Any) -> dict[str, Any]:
    """Register the ``coordpf-table`` directive and the docstring filter."""
    from docutils import nodes
    from docutils.parsers.rst import Directive, directives
    from docutils.statemachine import StringList

    class TableDirective(Directive):
        required_arguments = 1
        option_spec = {"scenario": directives.unchanged, "minimal": directives.flag,
                       "file": directives.unchanged, "group": directives.unchanged,
                       "metric": directives.unchanged, "metrics": directives.unchanged,
                       "cls": directives.unchanged, "gamma": directives.unchanged,
                       "sweep": directives.unchanged, "latency": directives.unchanged,
                       "exclude": directives.unchanged}

        def run(self) -> list[Any]:
            opts = {k: (True if v is None else v) for k, v in self.options.items()}
            if "file" in opts:
                app.env.note_dependency(str(DOCS / opts["file"]))
            try:
                text = render(self.arguments[0], **opts)
            except Exception as err:  # a broken table fails the build with its cause
                raise self.error(f"coordpf-table {self.arguments[0]}: {err}") from err
            node = nodes.container()
            if self.arguments[0] == "command":
                text = "Command: " + text
            self.state.nested_parse(StringList(text.splitlines(), source="coordpf-table"),
                                    self.content_offset, node)
            return list(node.children)

    app.add_directive("coordpf-table", TableDirective)
    # after napoleon (priority 500) has turned the Google sections into rst fields
    app.connect("autodoc-process-docstring", _process_docstring, priority=600)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


README = ROOT / "README.md"
#: ``<!-- results-table: NAME KEY=VALUE ... -->`` ... ``<!-- results-table: end -->``
README_TABLE = re.compile(r"(<!-- results-table: (?P<spec>(?!end)[^>]*?) -->\n)(?P<body>.*?)"
                          r"(<!-- results-table: end -->)", re.S)


def readme_tables(text: str) -> str:
    """``text`` (the README) with every marked table regenerated from its spec."""
    def fill(m: re.Match[str]) -> str:
        name, *args = m["spec"].split()
        table = render(name, **dict(a.split("=", 1) for a in args))
        return f"{m[1]}{table}\n{m[4]}"

    return README_TABLE.sub(fill, text)


def main(argv: Sequence[str]) -> int:
    """``python docs/_ext/coordpf_tables.py NAME [KEY=VALUE ...]`` prints one table;
    ``--readme`` regenerates the README's marked tables in place."""
    if argv[:1] == ["--readme"]:
        README.write_text(readme_tables(README.read_text(encoding="utf-8")), encoding="utf-8")
        return 0
    if not argv:
        print(f"usage: coordpf_tables.py NAME [KEY=VALUE ...] | --readme; NAME one of "
              f"{sorted(TABLES)}", file=sys.stderr)
        return 2
    opts: dict[str, Any] = dict(a.split("=", 1) for a in argv[1:])
    print(render(argv[0], **opts))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main(sys.argv[1:]))
