"""coordpf tune and tuned spec files: seeds kept apart, the file round trip, its validation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.policies import load_policy
from baselines.lyapunov import LyapunovController
from baselines.tuned import FORMAT, SHIPPED_DIR
from benchmarks.cases import (
    EVAL_SEED_MIN,
    VERSION_DYNAMICS,
    VERSION_SCENARIOS,
    build_suite,
    case_seed,
    check_training_seed,
    training_case,
)


def test_tuning_seeds_are_disjoint_from_every_benchmark_seed() -> None:
    tables = [*VERSION_SCENARIOS.values(), *VERSION_DYNAMICS.values()]
    names = sorted({n for t in tables for n in t})
    bench = {case_seed(20_250_905, n.partition("@")[0], i) for n in names for i in range(20)}
    assert min(bench) >= EVAL_SEED_MIN
    for name in names:
        table = next(t for t in tables if name in t)
        for i in range(20):
            c = training_case(name, table[name], i)
            assert check_training_seed(c.seed) == c.seed < EVAL_SEED_MIN
            assert c.seed not in bench
    # the suite's own cases come from the other range
    assert all(c.seed >= EVAL_SEED_MIN for c in build_suite("full", cases_per_scenario=2).cases)


def test_conditioned_training_cases_share_their_base_starts() -> None:
    a = training_case("paper", VERSION_SCENARIOS["v2"]["paper"], 3)
    b = training_case("paper@lossy", VERSION_SCENARIOS["v2"]["paper@lossy"], 3)
    assert a.seed == b.seed and a.scenario.start == b.scenario.start
    assert a.scenario.start != VERSION_SCENARIOS["v2"]["paper"].start  # jittered from case 1


pytest.importorskip("optuna", reason="the [tune] extra (optuna) is not installed")

from benchmarks.tuning import Objective, default_gains, find_scenario, main, search_local  # noqa: E402


@pytest.fixture(scope="module")
def tuned_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tuned") / "line.json"
    assert main(["lyapunov", "--scenario", "line", "--trials", "4", "--cases", "2",
                 "--out", str(out), "--quiet"]) == 0
    return out


def test_tuned_spec_round_trips_and_reproduces_its_objective(tuned_file: Path) -> None:
    doc = json.loads(tuned_file.read_text())
    assert doc["format"] == FORMAT and doc["policy"] == "lyapunov"
    assert doc["command"].startswith("coordpf tune lyapunov --scenario line")
    assert doc["wall_s"] > 0 and len(doc["trials"]) == 4
    defaults = LyapunovController().gains
    assert doc["trials"][0]["gains"] == {k: getattr(defaults, k) for k in doc["gains"]}
    assert doc["objective"]["value"] <= doc["objective"]["default_value"]  # defaults: trial 0
    policy = load_policy(f"lyapunov@{tuned_file}", "line")
    assert isinstance(policy, LyapunovController)
    assert {k: getattr(policy.gains, k) for k in doc["gains"]} == doc["gains"]
    obj = Objective("lyapunov", "line", doc["objective"]["cases"])
    assert [c.seed for c in obj.training_cases()] == doc["objective"]["seeds"]
    assert obj(doc["gains"]) == doc["objective"]["value"]  # bit for bit
    # a directory of specs: the scenario's own file
    assert isinstance(load_policy(f"lyapunov@{tuned_file.parent}", "line"), LyapunovController)


def test_tuned_spec_through_eval_and_bench(tuned_file: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from agents.evaluate import main as eval_main
    from benchmarks.suite import main as bench_main

    assert eval_main(["--policy", f"lyapunov@{tuned_file}", "--scenario", "line"]) == 0
    assert "formation_rms" in capsys.readouterr().out
    assert bench_main(["--suite", "mini", "--suite-version", "v1", "--policy", "lyapunov",
                       "--policy", f"lyapunov@{tuned_file}", "--out", str(tmp_path),
                       "--no-figures", "--no-progress", "--workers", "1"]) == 0
    assert f"lyapunov@{tuned_file}" in (tmp_path / "results.md").read_text()


def _bad(tmp_path: Path, **change: object) -> Path:
    doc = {"format": FORMAT, "policy": "lyapunov", "scenario": "line",
           "gains": {"k2": 2.0, "gamma": 0.2}}
    doc.update(change)
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(doc))
    return f


@pytest.mark.parametrize("change, spec_name, words", [
    ({"gains": {"k9": 1.0}}, "lyapunov", ["unknown gain", "k9", "allowed"]),
    ({"gains": {"gamma": -1.0}}, "lyapunov", ["gamma", "-1"]),
    ({"gains": {"theta_a": 2.0}}, "lyapunov", ["theta_a", "2.0"]),
    ({"gains": {"k2": "fast"}}, "lyapunov", ["gains.k2", "finite number"]),
    ({"policy": "ilos", "gains": {"delta": 3.0}}, "lyapunov", ["another policy", "ilos"]),
    ({}, "ilos", ["another policy", "lyapunov"]),
    ({"format": "something/1"}, "lyapunov", ["format", "coordpf tune"]),
])
def test_bad_tuned_specs_are_refused_clearly(tmp_path: Path, change: dict, spec_name: str,
                                             words: list[str]) -> None:
    f = _bad(tmp_path, **change)
    with pytest.raises(ValueError) as err:
        load_policy(f"{spec_name}@{f}", "line")
    for w in words:
        assert w in str(err.value), str(err.value)


def test_tuned_directory_without_the_scenario_and_untunable_policies(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no tuned spec for scenario 'circle'"):
        load_policy(f"lyapunov@{tmp_path}", "circle")
    with pytest.raises(ValueError, match="only"):
        load_policy(f"zero@{tmp_path}", "circle")
    with pytest.raises(ValueError, match="neither"):
        load_policy(f"lyapunov@{tmp_path / 'missing'}", "circle")


def test_search_is_deterministic_and_the_cli_refuses_bad_input(
        capsys: pytest.CaptureFixture[str]) -> None:
    obj = Objective("ilos", "pair_line", 1)
    a = search_local(obj, 3, seed=5)
    assert a == search_local(obj, 3, seed=5)
    assert main(["ilos", "--scenario", "paper_auv", "--trials", "2"]) == 2  # kinematic only
    assert "kinematic" in capsys.readouterr().err
    assert main(["lyapunov", "--scenario", "nowhere"]) == 2
    assert "nowhere" in capsys.readouterr().err
    assert main(["lyapunov", "--scenario", "line", "--cases", "0"]) == 2
    assert "--cases" in capsys.readouterr().err


def test_shipped_tuned_specs_load_for_every_scenario_they_name() -> None:
    files = sorted(SHIPPED_DIR.glob("*/*.json"))
    for f in files:
        doc = json.loads(f.read_text())
        assert doc["command"].startswith(f"coordpf tune {doc['policy']} --scenario")
        assert doc["wall_s"] > 0
        load_policy(f"{doc['policy']}@tuned", find_scenario(doc["scenario"]))


def test_last_half_weight_adds_the_steady_state_term(capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    """objective(w) = whole-episode objective + w x the last-half objective (no episode
    terminates, so neither carries the corridor penalty); in a cross current the paper's
    law keeps a steady offset (S8a), so the term is not negligible."""
    name = "circle@current"
    gains = default_gains("lyapunov", find_scenario(name))
    plain = Objective("lyapunov", name, 2)(gains)
    last = Objective("lyapunov", name, 2, metric="formation_rms_last_half")(gains)
    both = Objective("lyapunov", name, 2, last_half_weight=3.0)
    assert last > 0.05
    assert both(gains) == pytest.approx(plain + 3.0 * last, rel=1e-12)
    assert both.describe()["last_half_weight"] == 3.0
    assert main(["lyapunov", "--scenario", "line", "--last-half-weight", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--last-half-weight" in err and "-1" in err


def test_a_conditioned_suite_scenario_takes_the_spec_of_its_preset() -> None:
    """``paper@lag`` is the ``paper_lag`` preset under another name, so ``lyapunov@tuned``
    takes ``paper_lag.json``; ``circle@lag`` has no preset and takes ``circle.json``."""
    import dataclasses

    from coordpf_env.scenario import SCENARIOS

    for scenario, file in (("paper@lag", "paper_lag"), ("paper@current", "paper_current"),
                           ("circle@lag", "circle"), ("paper", "paper")):
        sc = find_scenario(scenario)
        if file.startswith("paper_"):  # the premise: the same scenario under another name
            assert dataclasses.replace(SCENARIOS[file], name=sc.name) == sc
        doc = json.loads((SHIPPED_DIR / "lyapunov" / f"{file}.json").read_text())
        policy = load_policy("lyapunov@tuned", sc)
        assert {k: getattr(policy.gains, k) for k in doc["gains"]} == doc["gains"], scenario
