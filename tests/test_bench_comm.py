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
