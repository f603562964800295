"""The documentation: its generated tables, the README's promises, the site's structure."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

from tests.sources import REPO

if REPO is None:
    pytest.skip("needs the repository checkout's docs/, README.md (the tests run from a copy "
                "beside an installed wheel)", allow_module_level=True)
ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


tables = _load("coordpf_tables", DOCS / "_ext" / "coordpf_tables.py")
PAGES = sorted(p for p in DOCS.glob("*.md"))
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _cells(markdown: str) -> list[list[str]]:
    """Rows of a generated Markdown table, split on unescaped bars (as MyST splits them)."""
    rows = [re.split(r"(?<!\\)\|", line.strip())[1:-1] for line in markdown.splitlines()
            if line.startswith("|")]
    return [[c.strip() for c in r] for r in rows]


def test_readme_is_a_short_front_page():
    assert len(README.splitlines()) <= 250
    for heading in ("## Install", "## Quick start", "## Usage", "## Env ids", "## Results",
                    "## Documentation"):
        assert heading in README


def test_readme_results_table_is_the_generated_one():
    """The README's table equals what the committed results file gives today
    (``python docs/_ext/coordpf_tables.py --readme`` rewrites it)."""
    assert "results-table: suite" in README
    assert tables.readme_tables(README) == README


def test_readme_test_command_is_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    ci_commands = {re.sub(r"\s+-q\b", "", line).strip() for line in ci.splitlines()}
    block = re.search(r"```bash\n(pip install \"torch==2\.13\.0\".*?)\n```", README).group(1)
    for command in block.split("&&"):
        assert command.strip() in ci_commands, f"{command.strip()!r} is not in .ci/run"


def test_every_registered_id_is_documented():
    from baselines import envs as upper
    from coordpf_env import registration as reg

    ids = [reg.PETTINGZOO_ID, reg.PETTINGZOO_ID_V1, *reg.GYMNASIUM_ENVS, *upper.GYMNASIUM_ENVS]
    generated = tables.render("env-ids")
    for env_id in ids:
        assert f"`{env_id}`" in README
        assert f"`{env_id}`" in generated


def test_observation_table_matches_the_layout():
    """Each row of the generated table is one observation field, in layout order, with
    the space's bounds; a bar inside a meaning (``|(surge, sway)|``) stays one cell."""
    from coordpf_env.observation import observation_names
    from coordpf_env.scenario import get_scenario
    from coordpf_env.task import FleetTask

    for name in ("paper", "paper_lossy", "paper_auv"):
        sc = get_scenario(name)
        rows = _cells(tables.render("observation", scenario=name))
        header, body = rows[0], rows[2:]
        assert all(len(r) == len(header) for r in body)
        assert [r[1].strip("`") for r in body] == list(observation_names(sc))
        task = FleetTask(sc, 1)
        lo, hi = body[1][3].strip("[]").split(", ")
        assert float(lo) == pytest.approx(task.obs_low[1], rel=1e-3)
        assert float(hi) == pytest.approx(task.obs_high[1], rel=1e-3)


def test_reward_table_lists_every_term_with_its_scale_and_weight():
    from coordpf_env.reward import SCALES, TERMS
    from coordpf_env.scenario import RewardWeights

    rows = {r[0].strip("`"): r for r in _cells(tables.render("reward"))[2:]}
    assert list(rows) == list(TERMS)
    for term, scale in SCALES.items():
        assert rows[term][2].split()[0] == f"{scale:g}"
        assert float(rows[term][3]) == getattr(RewardWeights(), term)


def test_scenario_and_fields_tables():
    from coordpf_env import SCENARIOS

    rows = _cells(tables.render("scenarios"))[2:]
    assert [r[0].strip("`") for r in rows] == list(SCENARIOS)
    by_name = {r[0].strip("`"): r for r in rows}
    assert by_name["paper"][2] == "2" and by_name["paper"][3] == "(0, -7)"
    assert by_name["paper_harsh"][-1] == "current, sensing, actuation, link"
    auv = {r[0].strip("`"): r for r in _cells(tables.render(
        "fields", cls="coordpf_env.vehicles:AUV3DOF"))[2:]}
    assert auv["mass"][1] == "`30.48`" and "[kg]" in auv["mass"][2]


def test_results_tables_read_the_committed_files():
    import json

    doc = json.loads((DOCS / "results" / "bench_v2" / "results.json").read_text())
    rows = _cells(tables.render("suite", file="results/bench_v2/results.json"))[2:]
    labels = [r[0].strip("`") for r in rows]
    assert labels == list(doc["aggregates"]["suite"])
    mean = doc["aggregates"]["suite"]["lyapunov"]["formation_rms"]["mean"]
    assert rows[labels.index("lyapunov")][1].startswith(f"{mean:.3g} [")
    cond = _cells(tables.render("conditions", file="results/bench_v2/results.json"))[2:]
    assert [r[0].strip("`") for r in cond] == [k.removeprefix("@") for k in
                                              doc["condition_aggregates"]]


def test_docstring_filter_makes_plain_text_rst_safe():
    lines = ["Bounds |v| <= v_max and ``|x|`` stay.", "", "| a | b |", "|---|---|",
             "| 1 | the total |(u, v)| |", "", "after"]
    out = tables.plain_docstring(lines)
    assert out[0] == r"Bounds \|v\| <= v_max and ``|x|`` stay."
    assert ".. list-table::" in out
    last = out[out.index("   * - 1"):]
    assert last[1] == r"     - the total \|(u, v)\|"
    assert out[-1] == "after"


def test_every_page_is_in_the_toctree_and_tells_no_history():
    index = (DOCS / "index.md").read_text()
    history = re.compile(r"\bissue \d+|\bsessions?\b|\bhelpers?\b|\blast run\b|"
                         r"\bearlier run\b|loaded machine", re.I)
    for page in PAGES:
        if page.name != "index.md":
            assert f"\n{page.stem}\n" in index, f"{page.name} is in no toctree of index.md"
        if page.name not in ("maths.md", "changelog.md"):
            text = page.read_text(encoding="utf-8")
            assert not history.search(text), f"{page.name}: {history.search(text)[0]!r}"
    for name in ("README.md", "CONTRIBUTING.md"):
        text = (ROOT / name).read_text(encoding="utf-8")
        assert not history.search(text), f"{name}: {history.search(text)[0]!r}"
