"""Benchmark suite v2: v1 reproduced exactly, the conditions axis, its aggregates."""

from __future__ import annotations

import copy
import csv
import dataclasses
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from agents.policies import LayoutAdapter
from baselines.lyapunov import LyapunovController
from benchmarks import cases as bc
from benchmarks import suite as bs
from benchmarks.records import METRICS, CaseResult, PolicyEntry
from benchmarks.report import aggregate, write_cases_csv, write_markdown
from coordpf_env.metrics import PER_VEHICLE
from coordpf_env.observation import OBS_DIM, observation_names
from coordpf_env.scenario import SCENARIOS, config_hash, scenario_dict, scenario_identity

DATA = Path(__file__).with_name("data")
#: config_hash of every v1 scenario: declared data only (scenario_identity), so exact on
#: every machine. paper, line, circle, racetrack and the hard scenarios on lines, circles
#: and chains carry their closed-form lengths; the parametric paths carry none.
V1_CONFIG_HASHES = {
    "paper": "b0d86bf22fdd", "line": "5364b266d3c1", "circle": "bac8e23f5bfb",
    "sine": "42d611485f46", "figure_eight": "32a3c3878777", "racetrack": "fc15522f47a0",
    "fleet5": "37f553068a4a", "waypoints": "b2292ccd8bc7", "varying_speed": "442fa4a17880",
    "tight_circle": "5a93768078ee", "large_error": "c403bdee0fc1",
    "out_of_order": "da9482a76e73", "fleet8": "ed5715f83959", "pair_line": "f7fd8bb31cdd",
    "racetrack_g1": "ba3520e6ee5d", "tight_limits": "fb213ec89325",
}
#: sha256 over v1's "case_id seed" lines (integers: exact everywhere)
V1_SEEDS = "80d0466d7f3e1f3da2076873bb265e0155d91a6918c9d085e49b10deb592060e"
#: sha256 over v1's "case_id config_hash" lines (the paper's jittered FixedStarts are
#: uniform draws added to declared positions: correctly rounded, exact everywhere)
V1_CASE_CONFIGS = "3902d0d786b643fa4dfd9c6099cf73a47d49f97387481bd30e832d1f42e64063"


def _digest(lines: list[str]) -> str:
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


@pytest.fixture(scope="module")
def v2() -> bc.Suite:
    return bc.build_suite("full", version="v2")


# --------------------------------------------------------------------------- v1 unchanged
def test_v1_cases_seeds_and_configs_are_pinned() -> None:
    v1 = bc.build_suite("full", version="v1")
    assert v1.version == "v1" and len(v1.cases) == 320
    assert v1.config_hashes() == V1_CONFIG_HASHES
    assert _digest([f"{c.case_id} {c.seed}" for c in v1.cases]) == V1_SEEDS
    assert _digest([f"{c.case_id} {config_hash(c.scenario)}" for c in v1.cases]) \
        == V1_CASE_CONFIGS
    jittered = {c.scenario_name for c in v1.cases
                if config_hash(c.scenario) != V1_CONFIG_HASHES[c.scenario_name]}
    assert jittered == {"paper"}  # the one FixedStart scenario


def test_identity_ignores_machine_dependent_digits() -> None:
    """A parametric path's arc length (a quadrature through sin/cos) does not enter the
    identity: perturbing its last digits leaves config_hash as it is, while a declared
    field (and a closed form's exact length) does enter it."""
    sine = SCENARIOS["sine"]
    nudged = copy.copy(sine.path)
    object.__setattr__(nudged, "length", math.nextafter(sine.path.length, math.inf))
    assert config_hash(dataclasses.replace(sine, path=nudged)) == config_hash(sine)
    assert "length" not in scenario_identity(sine)["path"]
    assert scenario_dict(sine)["path"]["length"] == sine.path.length  # still described
    assert config_hash(dataclasses.replace(sine, k1=1.5)) != config_hash(sine)
    assert scenario_identity(SCENARIOS["paper"])["path"]["length"] == 2 * math.pi * 50.0


def test_v1_mini_cases_csv_is_unchanged(tmp_path: Path) -> None:
    """The v1 mini run against its committed cases.csv (tests/data): the same columns and
    identifiers, the same numbers (to 1e-9: libm may differ between machines)."""
    argv = ["--suite", "mini", "--suite-version", "v1", "--policy", "lyapunov", "--policy",
            "lyapunov:gamma=0.1", "--no-figures", "--no-progress", "--workers", "1",
            "--out", str(tmp_path)]
    assert bs.main(argv) == 0
    new = list(csv.reader((tmp_path / "cases.csv").open()))
    old = list(csv.reader((DATA / "bench_v1_mini_cases.csv").open()))
    assert new[0] == old[0] and "condition" not in new[0]
    assert len(new) == len(old)
    first = new[0].index(next(iter(METRICS)))
    for a, b in zip(new[1:], old[1:], strict=True):
        assert a[:first] == b[:first]
        x = np.array([float(v) for f in a[first:] for v in f.split()])
        y = np.array([float(v) for f in b[first:] for v in f.split()])
        assert np.allclose(x, y, rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- v2 construction
def test_v2_is_v1_plus_the_conditions_axis(v2: bc.Suite) -> None:
    v1 = bc.build_suite("full", version="v1")
    assert bc.SUITE_VERSION == "v2" and v2.version == "v2"
    assert v2.cases[: len(v1.cases)] == v1.cases
    extra = v2.cases[len(v1.cases):]
    n_cond = len(bc.CONDITION_BASES) * len(bc.CONDITIONS)
    assert len(extra) == n_cond * bc.CASES_PER_SCENARIO == 600
    by = v2.by_scenario()
    assert len(by) == 16 + n_cond and all(len(v) == 20 for v in by.values())
    assert set(bc.CONDITIONS) == {"current", "noisy", "lag", "lossy", "harsh"}
    for base in bc.CONDITION_BASES:
        for label, cond in bc.CONDITIONS.items():
            name = f"{base}@{label}"
            sc = v2.scenarios[name]
            assert sc.name == name and sc.conditions == cond
            # everything else is the base scenario's
            assert dataclasses.replace(sc, name=base, conditions=None) == SCENARIOS[base]
            assert all(c.condition == label for c in by[name])
    assert {c.condition for c in v1.cases} == {bc.NO_CONDITION}


def test_v2_conditions_are_the_paper_presets() -> None:
    for label, cond in bc.CONDITIONS.items():
        assert cond == SCENARIOS[f"paper_{label}"].conditions
    harsh = bc.CONDITIONS["harsh"]
    assert None not in (harsh.current, harsh.sensing, harsh.actuation, harsh.link)
    assert bc.CONDITIONS["current"].current.speed == 0.2  # type: ignore[union-attr]


def test_v2_seeds_are_paired_across_conditions_and_disjoint_from_training(v2: bc.Suite) -> None:
    by = v2.by_scenario()
    for base in bc.CONDITION_BASES:
        seeds = [c.seed for c in by[base]]
        starts = [c.scenario.start for c in by[base]]
        for label in bc.CONDITIONS:
            assert [c.seed for c in by[f"{base}@{label}"]] == seeds
            assert [c.scenario.start for c in by[f"{base}@{label}"]] == starts
    for cases in v2.by_condition().values():
        seeds = [c.seed for c in cases]
        assert len(set(seeds)) == len(seeds)  # within a condition every case is distinct
    for c in v2.cases:
        assert c.seed >= bc.EVAL_SEED_MIN
        with pytest.raises(ValueError, match="reserved for evaluation"):
            bc.check_training_seed(c.seed)


def test_by_condition_groups_the_same_bases(v2: bc.Suite) -> None:
    groups = v2.by_condition()
    assert list(groups) == [bc.NO_CONDITION, *bc.CONDITIONS]
    for label, cases in groups.items():
        assert len(cases) == len(bc.CONDITION_BASES) * bc.CASES_PER_SCENARIO
        assert {bc.split_name(c.scenario_name)[0] for c in cases} == set(bc.CONDITION_BASES)
        assert {c.condition for c in cases} == {label}
    assert bc.build_suite("full", version="v1").by_condition() == {}
    sub = bc.build_suite("full", version="v2", scenarios=("sine", "sine@lag", "paper"))
    assert {k: len(v) for k, v in sub.by_condition().items()} == {"none": 20, "lag": 20}


def test_v2_mini_is_a_subset_with_a_conditioned_case(v2: bc.Suite) -> None:
    mini = bc.build_suite("mini")
    assert set(mini.cases) <= set(v2.cases)
    assert {c.condition for c in mini.cases} == {"none", "harsh"}
    assert bc.build_suite("mini", version="v1").cases == mini.cases[:2]


@pytest.mark.parametrize("kwargs, match", [
    ({"version": "v3"}, "suite version must be one of"),
    ({"version": "v1", "scenarios": ("paper@lossy",)}, "unknown suite v1 scenario"),
    ({"scenarios": ("paper@storm",)}, "unknown suite v2 scenario"),
])
def test_build_suite_v2_rejects_bad_input(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        bc.build_suite(**kwargs)


def test_split_name() -> None:
    assert bc.split_name("paper@lossy") == ("paper", "lossy")
    assert bc.split_name("tight_circle") == ("tight_circle", "none")
    assert bc.conditioned("circle", "lag") == "circle@lag"


# --------------------------------------------------------------------------- layouts
def test_policies_get_the_layout_they_read() -> None:
    """On a link scenario (aoi appended) the base-layout controller gets the base columns,
    and acts exactly as the controller built for the scenario's layout."""
    full = bc.build_suite("full", scenarios=("paper@lossy",)).scenarios["paper@lossy"]
    sc = dataclasses.replace(full, horizon=10.0)
    cases = tuple(bc.make_case("paper@lossy", sc, i) for i in range(2))
    assert len(observation_names(sc)) == OBS_DIM + 1
    policy = bs.make_policy("lyapunov", sc, cases)
    got = bs.run_batch(sc, cases, policy)
    ref = bs.run_batch(sc, cases, LyapunovController(limits=sc.limits,
                                                     names=observation_names(sc)))
    for a, b in zip(got, ref, strict=True):
        assert np.array_equal(a.x, b.x) and np.array_equal(a.formation_error, b.formation_error)
    ideal = SCENARIOS["paper"]
    plain = bs.make_policy("lyapunov", ideal, cases)
    assert not isinstance(plain, LayoutAdapter)


def test_layout_adapter_passes_the_leading_columns_and_the_state() -> None:
    seen = {}

    class Probe:
        obs_dim = 3

        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            seen["obs"], seen["state"] = observation, state
            return np.zeros((observation.shape[0], 2)), "next"

    obs = np.arange(10.0).reshape(2, 5)
    act, state = LayoutAdapter(Probe(), 3).predict(obs, state="s0")
    assert np.array_equal(seen["obs"], obs[:, :3]) and seen["state"] == "s0" and state == "next"


# --------------------------------------------------------------------------- aggregation
def _tiny() -> tuple[bc.Suite, list[CaseResult]]:
    """Two bases (a, b) x {none, lossy} x 3 cases, two policies, hand-made scores."""
    bases = {"a": SCENARIOS["line"], "b": SCENARIOS["circle"]}
    scen = {}
    for k, sc in bases.items():
        scen[k] = sc
        scen[f"{k}@lossy"] = dataclasses.replace(sc, name=f"{k}@lossy",
                                                 conditions=bc.CONDITIONS["lossy"])
    cases = tuple(bc.make_case(n, s, i) for n, s in scen.items() for i in range(3))
    suite = bc.Suite("full", "v2", bc.MASTER_SEED, scen, cases)
    # formation_rms: ref (p) and candidate (q) per case, base-dependent
    table = {
        ("a", "p"): [1.0, 2.0, 3.0], ("a", "q"): [1.5, 1.5, 4.0],
        ("b", "p"): [10.0, 20.0, 30.0], ("b", "q"): [5.0, 25.0, 35.0],
        # under lossy: constant within each base (a degenerate bootstrap if stratified)
        ("a@lossy", "p"): [4.0, 4.0, 4.0], ("a@lossy", "q"): [3.0, 3.0, 3.0],
        ("b@lossy", "p"): [40.0, 40.0, 40.0], ("b@lossy", "q"): [50.0, 50.0, 50.0],
    }
    results = []
    for (name, label), vals in table.items():
        n = scen[name].n_vehicles
        for i, v in enumerate(vals):
            m = {k: 0.0 for k in METRICS}
            m["formation_rms"] = v
            m.update({f"{k}/{j}": 0.0 for k in PER_VEHICLE for j in range(n)})
            c = next(c for c in cases if c.scenario_name == name and c.index == i)
            z = np.zeros(1, dtype=np.float32)
            results.append(CaseResult(label, 0, label, name, i, c.seed, 10, False, m, z, z, z))
    return suite, results


def test_condition_aggregates_match_an_independent_computation(tmp_path: Path) -> None:
    suite, results = _tiny()
    entries = [PolicyEntry("p", ("p",)), PolicyEntry("q", ("q",))]
    rep = aggregate(results, entries, suite, "p", seed=3, n_boot=400)
    agg = rep["condition_aggregates"]
    assert list(agg) == ["none", "lossy"]
    none_q = agg["none"]["q"]["formation_rms"]
    assert none_q["mean"] == pytest.approx(np.mean([1.5, 1.5, 4.0, 5.0, 25.0, 35.0]))
    # IQM of 6 pooled scores: drop 1 from each end of the sorted list
    assert none_q["iqm"] == pytest.approx(np.mean([1.5, 4.0, 5.0, 25.0]))
    lossy_p = agg["lossy"]["p"]["formation_rms"]
    assert lossy_p["mean"] == pytest.approx(22.0)
    # stratified by base: every replicate of the lossy group has the same mean
    assert lossy_p["mean_lo"] == pytest.approx(22.0) and lossy_p["mean_hi"] == pytest.approx(22.0)
    assert none_q["mean_lo"] < none_q["mean"] < none_q["mean_hi"]
    # P(q < p): per case, then per base, then over bases
    poi = rep["condition_probability_of_improvement"]["q"]
    per_base = ((0 + 1 + 0) / 3, (1 + 0 + 0) / 3)  # a: q < p on case 1; b: on case 0
    assert poi["none"]["formation_rms"]["p"] == pytest.approx(np.mean(per_base))
    assert poi["lossy"]["formation_rms"]["p"] == pytest.approx((1.0 + 0.0) / 2)
    # the suite-level and per-scenario aggregates are those of v1 (no condition groups)
    assert set(rep["aggregates"]) == {"suite", "a", "a@lossy", "b", "b@lossy"}
    # markdown: the per-condition rows with their ratios to the ideal world
    doc = {**rep, "n_boot": 400}
    write_markdown(tmp_path / "r.md", doc, entries, suite, "p")
    text = (tmp_path / "r.md").read_text()
    assert "## Per operating condition (SPEC S8)" in text
    row = next(ln for ln in text.splitlines() if ln.startswith("| lossy | q | mean |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3].startswith("26.5 ")  # mean of 3, 3, 3, 50, 50, 50
    assert cells[-2] == f"{26.5 / np.mean([1.5, 1.5, 4.0, 5.0, 25.0, 35.0]):.3g}"
    assert cells[-3].startswith("0.50 [")  # P(q beats p) under lossy
    # cases.csv: the condition column after the scenario
    write_cases_csv(tmp_path / "c.csv", results, suite)
    rows = list(csv.DictReader((tmp_path / "c.csv").open()))
    assert [r["condition"] for r in rows[:6]] == ["none"] * 3 + ["none"] * 3
    assert {r["condition"] for r in rows if "@" in r["scenario"]} == {"lossy"}
    v1 = dataclasses.replace(suite, version="v1")
    assert "condition_aggregates" not in aggregate(results, entries, v1, "p", 3, 50)
    write_cases_csv(tmp_path / "v1.csv", results, v1)
    assert "condition" not in (tmp_path / "v1.csv").read_text().splitlines()[0].split(",")
    assert not math.isnan(agg["lossy"]["q"]["formation_rms"]["iqm"])


def test_a_policy_trained_without_extras_runs_under_a_link() -> None:
    """The shipped PPO policy (base layout) on a conditioned scenario: loaded for the ideal
    scenario, fed the base columns, acting as the PPO policy does on them."""
    pytest.importorskip("stable_baselines3")
    from agents.policies import load_policy

    sc = bc.build_suite("mini").scenarios["circle@harsh"]
    policy = bs.make_policy("ppo", sc, ())
    assert isinstance(policy, LayoutAdapter) and policy.dim == OBS_DIM
    ppo = load_policy("ppo", SCENARIOS["circle"])
    obs = np.random.default_rng(0).normal(size=(6, OBS_DIM + 1))
    assert np.array_equal(policy.predict(obs)[0], ppo.predict(obs[:, :OBS_DIM])[0])
    with pytest.raises(ValueError, match="no such file"):
        bs.make_policy("runs/none", sc, ())


# --------------------------------------------------------------------------- dynamics suite
def test_dynamics_suite_holds_the_vehicle_model_presets() -> None:
    suite = bc.build_suite("dynamics")
    by = suite.by_scenario()
    assert list(by) == ["paper_dynamic", "paper_auv", "auv_pipeline", "paper_auv@current"]
    assert all(len(v) == bc.CASES_PER_SCENARIO for v in by.values())
    assert {s.vehicle.name for s in suite.scenarios.values()} == {"dynamic_unicycle", "auv3dof"}
    cur = suite.scenarios["paper_auv@current"]
    assert cur.conditions == bc.CONDITIONS["current"]
    assert cur.vehicle == SCENARIOS["paper_auv"].vehicle
    # paired with the ideal AUV cases: the same seeds and starts
    for a, b in zip(by["paper_auv"], by["paper_auv@current"], strict=True):
        assert a.seed == b.seed and a.scenario.start == b.scenario.start
    assert not set(suite.scenarios) & set(bc.build_suite("full").scenarios)
    with pytest.raises(ValueError, match="no dynamics suite"):
        bc.build_suite("dynamics", version="v1")


def test_dynamics_suite_refuses_a_policy_that_cannot_act(capsys) -> None:
    with pytest.raises(SystemExit):
        bs.parse_args(["--suite", "dynamics", "--policy", "lyapunov", "--policy", "ilos"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "policy 'ilos' cannot act on dynamics scenario 'paper_dynamic'" in err
    cfg = bs.parse_args(["--suite", "dynamics"])
    assert [e.label for e in cfg.entries] == list(bs.DYNAMICS_POLICIES)


def test_dynamics_suite_checks_a_policy_on_its_own_scenarios(capsys) -> None:
    """The AUV policy (13 observation columns) is checked on the chosen dynamics scenarios,
    not on the kinematic ``line``: accepted on paper_auv@current, refused (naming the
    scenario) where its layout does not fit."""
    pytest.importorskip("stable_baselines3")
    cfg = bs.parse_args(["--suite", "dynamics", "--scenarios", "paper_auv@current",
                         "--policy", "lyapunov", "--policy", "residual_ppo_v1_auv"])
    assert [e.label for e in cfg.entries] == ["lyapunov", "residual_ppo_v1_auv"]
    with pytest.raises(SystemExit):
        bs.parse_args(["--suite", "dynamics", "--policy", "residual_ppo_v1_auv"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "cannot act on dynamics scenario 'paper_dynamic'" in err
