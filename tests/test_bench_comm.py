"""The comm suite (SPEC S10): topologies x per-edge loss x fleet size, paired cases."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from benchmarks import cases as bc
from benchmarks import suite as bs
from coordpf_env.conditions import Link
from coordpf_env.graphs import Coordination


def test_comm_suite_is_the_grid() -> None:
    suite = bc.build_suite("comm")
    assert len(suite.scenarios) == 3 * 3 * 3 and len(suite.cases) == 27 * 20
    for n in (3, 5, 8):
        for topology in ("star", "chain", "ring"):
            for loss, tag in ((0.0, "00"), (0.3, "30"), (0.6, "60")):
                sc = suite.scenarios[f"comm_n{n}_{topology}_loss{tag}"]
                assert sc.n_vehicles == n and sc.horizon == bc.COMM_HORIZONS[n]
                assert sc.coordination == Coordination(topology=topology, link=Link(loss=loss))
                assert not sc.coordination.is_star  # every case on the graph's code path
    assert bc.build_suite("comm").scenarios["comm_n8_star_loss00"].offsets == (
        0.0, 3.0, -3.0, 6.0, -6.0, 9.0, -9.0, 12.0)


def test_comm_cases_are_paired_across_topology_and_loss() -> None:
    by = bc.build_suite("comm").by_scenario()
    for n in (3, 5, 8):
        seeds = {name: [c.seed for c in cs] for name, cs in by.items()
                 if name.startswith(f"comm_n{n}_")}
        assert len(seeds) == 9
        first = next(iter(seeds.values()))
        assert all(s == first for s in seeds.values())
        assert len(set(first)) == 20 and min(first) >= bc.EVAL_SEED_MIN
    assert by["comm_n3_star_loss00"][0].seed != by["comm_n5_star_loss00"][0].seed
    assert bc.pairing_name("comm_n5_ring_loss60") == "comm_n5"
    assert bc.pairing_name("paper@lossy") == "paper"
    assert bc.pairing_name("fleet5") == "fleet5"


def test_other_suites_do_not_change() -> None:
    full = bc.build_suite("full")
    assert not any(n.startswith("comm_") for n in full.scenarios)
    with pytest.raises(ValueError, match="no comm suite"):
        bc.build_suite("comm", version="v1")


def test_bench_runs_the_comm_suite(tmp_path: Path) -> None:
    """``coordpf bench --suite comm``: two scenarios, two cases, through the normal outputs;
    over 30 % and 60 % loss per edge a chain and a ring of three converge."""
    out = tmp_path / "comm"
    names = "comm_n3_chain_loss30,comm_n3_ring_loss60"
    cfg = bs.parse_args(["--suite", "comm", "--policy", "lyapunov", "--cases", "2",
                         "--scenarios", names, "--no-figures", "--no-progress",
                         "--workers", "1", "--out", str(out)])
    doc = bs.bench(cfg)
    assert doc["suite"] == "comm" and doc["cases"] == 4
    rows = list(csv.DictReader((out / "cases.csv").open()))
    assert sorted({r["scenario"] for r in rows}) == names.split(",")
    final = np.array([float(r["formation_final"]) for r in rows])
    assert final.shape == (4,) and final.max() < 1e-2
    seeds = {r["scenario"]: sorted(r["seed"] for r in rows if r["scenario"] == s)
             for s in names.split(",") for r in rows}
    assert seeds["comm_n3_chain_loss30"] == seeds["comm_n3_ring_loss60"]


def _made_up_results() -> dict:
    """A comm results.json's content with made-up aggregates (final error = N * loss)."""
    agg = {}
    for n in bc.COMM_HORIZONS:
        for t in bc.COMM_TOPOLOGIES:
            for q in bc.COMM_LOSSES:
                cell = {}
                for m in ("formation_final", "formation_rms"):
                    v = n * (q + 0.1)
                    cell[m] = {"mean": v, "mean_lo": 0.9 * v, "mean_hi": 1.1 * v}
                agg[bc.comm_name(n, t, q)] = {"lyapunov": cell, "ilos": cell}
    return {"suite": "comm", "aggregates": agg, "policies": {"lyapunov": {}, "ilos": {}}}


def test_comm_formation_figure_from_made_up_results(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from benchmarks.comm_figures import plot_formation

    path = plot_formation(_made_up_results(), tmp_path)
    assert path.name == "comm_formation.png" and path.stat().st_size > 10_000


def test_comm_table_reads_every_cell(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util
    import json

    from tests.sources import REPO

    if REPO is None:
        pytest.skip("needs the repository checkout's docs/_ext")
    spec = importlib.util.spec_from_file_location(
        "coordpf_tables", Path(REPO) / "docs" / "_ext" / "coordpf_tables.py")
    assert spec is not None and spec.loader is not None
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    doc = _made_up_results()
    (tmp_path / "r.json").write_text(json.dumps(doc))
    monkeypatch.setattr(tables, "DOCS", tmp_path)
    lines = tables.comm("r.json").splitlines()
    assert lines[0] == "| N | topology | policy | loss 0 % | loss 30 % | loss 60 % |"
    assert len(lines) == 2 + 3 * 3 * 2
    assert lines[2] == ("| 3 | star | `lyapunov` | 0.3 [0.27, 0.33] | 1.2 [1.08, 1.32] | "
                        "2.1 [1.89, 2.31] |")
    assert lines[-1].startswith("| 8 | ring | `ilos` | 0.8 [0.72, 0.88] |")
