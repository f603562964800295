"""The benchmark suite: versioned cases, the batched runner, the mini benchmark end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import cases as bc
from benchmarks import records
from benchmarks import suite as bs
from coordpf_env.env import CoordPFParallelEnv
from coordpf_env.offset import REGULARITY_MARGIN, min_stretch
from coordpf_env.rollout import rollout
from coordpf_env.scenario import SCENARIOS, FixedStart, config_hash
from coordpf_env.vehicles import Kinematic


# --------------------------------------------------------------------------- cases
@pytest.fixture(scope="module")
def full() -> bc.Suite:
    return bc.build_suite("full")


def test_full_suite_covers_the_required_scenarios(full: bc.Suite) -> None:
    by = full.by_scenario()
    assert set(bc.V1_PRESETS) <= set(by)
    assert set(bc.V1_PRESETS) == {k for k, v in SCENARIOS.items()
                                  if v.conditions is None and isinstance(v.vehicle, Kinematic)
                                  and v.coordination.is_star and v.separation == 0.0}
    assert all(len(v) >= 20 for v in by.values())
    assert {2, 3, 5, 8} <= {s.n_vehicles for s in full.scenarios.values()}
    tight = full.scenarios["tight_circle"]
    stretch = min(min_stretch(tight.path, d)[0] for d in tight.offsets[1:])
    assert REGULARITY_MARGIN <= stretch <= 0.3  # near the S3 limit, still valid
    assert full.scenarios["large_error"].start.cross[1] >= 10.0
    assert full.scenarios["out_of_order"].start.along[1] >= 20.0
    lim = full.scenarios["tight_limits"].limits
    assert lim.a_max < SCENARIOS["sine"].limits.a_max and lim.r_max < SCENARIOS["sine"].limits.r_max


def test_seeds_are_recorded_disjoint_and_reproducible(full: bc.Suite) -> None:
    # v1: every case its own seed (v2 pairs its conditioned cases with their bases' seeds,
    # tests/test_bench_v2.py)
    seeds = [c.seed for c in bc.build_suite("full", version="v1").cases]
    assert len(set(seeds)) == len(seeds)
    assert min(seeds) >= bc.EVAL_SEED_MIN
    assert [c.seed for c in full.cases] == [c.seed for c in bc.build_suite("full").cases]
    other = bc.build_suite("full", master_seed=1)
    seeds = [c.seed for c in full.cases]
    assert not set(seeds) & {c.seed for c in other.cases}
    # a case's seed does not depend on which other scenarios the suite holds
    sub = bc.build_suite("full", scenarios=("fleet8",))
    assert [c.seed for c in sub.cases] == [c.seed for c in full.by_scenario()["fleet8"]]


def test_training_seeds_must_stay_below_the_evaluation_range() -> None:
    assert bc.check_training_seed(0) == 0
    assert bc.check_training_seed(bc.EVAL_SEED_MIN - 1) == bc.EVAL_SEED_MIN - 1
    with pytest.raises(ValueError, match="reserved for evaluation"):
        bc.check_training_seed(bc.EVAL_SEED_MIN)
    with pytest.raises(ValueError, match="integer >= 0"):
        bc.check_training_seed(-1)
    assert set(bc.TRAINING_PRESETS) <= set(SCENARIOS)
    assert not set(bc.TRAINING_PRESETS) & set(bc.HARD_SCENARIOS)


def test_mini_is_a_subset_of_full(full: bc.Suite) -> None:
    mini = bc.build_suite("mini")
    assert len(mini.cases) == 3 and len(bc.build_suite("mini", version="v1").cases) == 2
    assert set(mini.cases) <= set(full.cases)


def test_fixed_start_cases_are_jittered_within_bounds(full: bc.Suite) -> None:
    paper = full.by_scenario()["paper"]
    base = SCENARIOS["paper"]
    assert paper[0].scenario is base
    for c in paper[1:]:
        st = c.scenario.start
        assert isinstance(st, FixedStart) and st != base.start
        dp = np.abs(np.array(st.positions) - np.array(base.start.positions))
        assert dp.max() <= bc.FIXED_JITTER[0]
        assert np.abs(np.array(st.headings) - base.start.headings).max() <= bc.FIXED_JITTER[1]
        assert config_hash(dataclasses.replace(c.scenario, start=base.start)) == config_hash(base)


@pytest.mark.parametrize("kwargs, match", [
    ({"name": "huge"}, "suite must be one of"),
    ({"master_seed": -3}, "master_seed"),
    ({"cases_per_scenario": 0}, "cases_per_scenario"),
    ({"scenarios": ("nope",)}, "unknown suite v2 scenario"),
])
def test_build_suite_rejects_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        bc.build_suite(**kwargs)


# --------------------------------------------------------------------------- runner
@pytest.mark.parametrize("spec", ["lyapunov", "random"])
def test_batch_reproduces_the_env_rollout(spec: str) -> None:
    """Each world of a batch is bit-identical to the ParallelEnv rollout of its case."""
    suite = bc.build_suite("full", cases_per_scenario=2, scenarios=("paper",))
    cases = suite.cases
    sc = suite.scenarios["paper"]
    batch = bs.run_batch(sc, cases, bs.make_policy(spec, sc, cases))
    for c, traj in zip(cases, batch, strict=True):
        ref = rollout(CoordPFParallelEnv(c.scenario), bs.make_policy(spec, sc, [c]), seed=c.seed)
        assert traj.terminated == ref.trajectory.terminated
        for name in ("t", "x", "y", "formation_error", "delta_s", "accel", "reward"):
            assert np.array_equal(getattr(traj, name), getattr(ref.trajectory, name)), name


def test_parse_policy_groups_and_specs() -> None:
    assert bs.parse_policy("lyapunov:gamma=0.1") == bs.PolicyEntry("lyapunov:gamma=0.1",
                                                                     ("lyapunov:gamma=0.1",))
    g = bs.parse_policy("ppo=runs/a, runs/b,runs/c")
    assert g.label == "ppo" and g.runs == ("runs/a", "runs/b", "runs/c") and g.is_group
    assert bs.parse_policy("runs/x=1").runs == ("runs/x=1",)
    with pytest.raises(ValueError, match="non-empty"):
        bs.parse_policy(" ")


@pytest.mark.parametrize("argv, match", [
    (["--policy", "bogus"], "no such file or directory"),
    (["--policy", "lyapunov:gamma=x"], "gamma = 'x': must be a number"),
    (["--policy", "zero", "--policy", "zero"], "unique"),
    (["--policy", "zero", "--reference", "lyap"], "not one of the policies"),
    (["--workers", "0"], "--workers must be an integer >= 1"),
    (["--suite", "big"], "invalid choice"),
])
def test_cli_rejects_bad_options(argv: list[str], match: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        bs.parse_args(argv)
    assert exc.value.code == 2
    assert match in capsys.readouterr().err


# --------------------------------------------------------------------------- end to end
def _mini(out: Path, workers: int, figures: bool, *policies: str, version: str = "v2") -> dict:
    argv = ["--suite", "mini", "--out", str(out), "--workers", str(workers), "--no-progress",
            "--n-boot", "300", "--suite-version", version]
    for p in policies:
        argv += ["--policy", p]
    if not figures:
        argv.append("--no-figures")
    assert bs.main(argv) == 0
    return json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def mini_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("bench") / "a"
    return out, _mini(out, 1, True, "lyapunov", "zero")


def test_mini_writes_every_output(mini_run: tuple[Path, dict]) -> None:
    out, doc = mini_run
    names = {p.name for p in out.iterdir()}
    expected = {"results.md", "cases.csv", "results.json", "curves_circle.png",
                "trajectories_circle.png", "curves_circle@harsh.png",
                "trajectories_circle@harsh.png", *(f"bars_{m}.png" for m in records.BAR_METRICS),
                *(f"bars_conditions_{m}.png" for m in records.BAR_METRICS)}
    assert expected <= names
    assert all((out / n).stat().st_size > 0 for n in expected)
    assert doc["suite_version"] == bc.SUITE_VERSION and doc["master_seed"] == bc.MASTER_SEED
    assert doc["scenarios"]["circle"]["config_hash"] == config_hash(SCENARIOS["circle"])
    assert doc["software"]["numpy"] == np.__version__
    rows = list(csv.DictReader((out / "cases.csv").open()))
    assert len(rows) == 6 and {r["policy"] for r in rows} == {"lyapunov", "zero"}
    assert {int(r["seed"]) for r in rows} == {c.seed for c in bc.build_suite("mini").cases}
    assert [r["condition"] for r in rows[:3]] == ["none", "none", "harsh"]
    assert doc["scenarios"]["circle@harsh"]["condition"] == "harsh"
    assert set(doc["condition_aggregates"]) == {"none", "harsh"}
    text = (out / "results.md").read_text()
    assert "## Suite level" in text and "### circle" in text and "| zero | mean |" in text
    assert "### circle@harsh" in text and "| harsh | zero | mean |" in text


def test_mini_ranks_the_reference_above_the_zero_policy(mini_run: tuple[Path, dict]) -> None:
    _, doc = mini_run
    for scope, cells in doc["aggregates"].items():
        for metric, order in bs.METRICS.items():
            ref, zero = cells["lyapunov"][metric]["mean"], cells["zero"][metric]["mean"]
            if order is None:
                continue
            # neither leaves the corridor on these cases; under every condition at once
            # (noise) neither meets S7's convergence thresholds
            if metric == "terminated" or (metric in ("success", "convergence_time")
                                          and "harsh" in scope):
                assert (ref <= zero) if order == "lower" else (ref >= zero), (scope, metric)
            elif order == "lower":
                assert ref < zero, (scope, metric, ref, zero)
            else:
                assert ref > zero, (scope, metric, ref, zero)
    poi = doc["probability_of_improvement"]["zero"]["suite"]
    assert poi["formation_rms"]["p"] == 0.0  # zero never beats the controller


def test_mini_csv_is_byte_identical_across_runs_and_workers(
        mini_run: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = mini_run
    _mini(tmp_path / "b", 2, False, "lyapunov", "zero")
    assert (tmp_path / "b" / "cases.csv").read_bytes() == (out / "cases.csv").read_bytes()


def test_mini_group_of_runs_gets_iqm_and_improvement(tmp_path: Path) -> None:
    """Two 'training runs' (two gain settings) aggregated as one group."""
    doc = _mini(tmp_path, 1, False, "lyapunov", "g=lyapunov:gamma=0.5,lyapunov:gamma=0.2",
                version="v1")
    cell = doc["aggregates"]["suite"]["g"]["formation_rms"]
    assert cell["runs"] == 2 and cell["cases"] == 2
    assert cell["iqm_lo"] <= cell["iqm"] <= cell["iqm_hi"]
    p = doc["probability_of_improvement"]["g"]["suite"]["formation_rms"]
    assert 0.0 <= p["lo"] <= p["p"] <= p["hi"] <= 1.0
    assert "| g | IQM |" in (tmp_path / "results.md").read_text()
