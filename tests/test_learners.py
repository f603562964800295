"""benchmarks.learners: method globs, the aggregation against benchmarks.stats, errors."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import stats
from benchmarks.learners import (
    BASELINES,
    METRICS,
    main,
    parse_entry,
    parse_method,
    scenario_of,
    summarise,
)


def test_parse_method(tmp_path) -> None:
    for k in (2, 0, 1):
        (tmp_path / f"r_s{k}").mkdir()
    name, runs = parse_method(f"PPO={tmp_path}/r_s*")
    assert name == "PPO" and runs == [str(tmp_path / f"r_s{k}") for k in range(3)]
    with pytest.raises(ValueError, match="no run folder matches"):
        parse_method(f"X={tmp_path}/none*")
    with pytest.raises(ValueError, match="expects NAME=GLOB"):
        parse_method("runs/a")


def test_scenario_of_error() -> None:
    assert scenario_of("paper_harsh").name == "paper_harsh"
    assert scenario_of("tight_circle").name  # a suite-only scenario
    with pytest.raises(ValueError, match="not a suite scenario or preset"):
        scenario_of("nowhere")


def test_parse_entry(tmp_path) -> None:
    f = tmp_path / "e.json"
    f.write_text('{"scenario": "paper_auv", "overrides": {"conditions": {"current": '
                 '{"type": "ConstantCurrent", "speed": 0.2, "direction": 1.5}}}}')
    name, sc = parse_entry(f"auv_cur={f}")
    assert name == "auv_cur" and sc.conditions.current.speed == 0.2
    assert sc.vehicle == scenario_of("paper_auv").vehicle
    assert scenario_of("auv_cur", {"auv_cur": sc}) is sc
    with pytest.raises(ValueError, match="already a scenario name"):
        parse_entry(f"paper={f}")
    with pytest.raises(ValueError, match="not a readable JSON file"):
        parse_entry(f"x={tmp_path / 'none.json'}")
    with pytest.raises(ValueError, match="expects NAME=FILE"):
        parse_entry(str(f))


def test_cli_error_is_one_line(capsys) -> None:
    assert main(["--scenarios", "nowhere", "--out", "x"]) == 2
    assert "not a suite scenario or preset" in capsys.readouterr().err


def test_summarise_matches_the_stats_module() -> None:
    """Overall and per-scenario entries are benchmarks.stats on the right columns; success
    comparisons are on negated scores (higher is better)."""
    rng = np.random.default_rng(0)
    scen, cases = ["a", "b"], 5
    t = len(scen) * cases

    def block(runs: int) -> dict[str, np.ndarray]:
        return {"formation_rms": rng.uniform(0, 2, (runs, t)),
                "formation_rms_last_half": rng.uniform(0, 1, (runs, t)),
                "success": rng.integers(0, 2, (runs, t)).astype(float)}

    scores = {"M": block(3), **{b: block(1) for b in BASELINES}}
    doc = summarise(scores, scen, cases, n_boot=200)
    groups = np.repeat([0, 1], cases)
    m = scores["M"]
    assert doc["M"]["overall"]["formation_rms"] == list(
        stats.iqm_ci(m["formation_rms"], groups, n_boot=200))
    assert doc["M"]["overall"]["success"] == list(stats.mean_ci(m["success"], groups, n_boot=200))
    want = stats.probability_of_improvement(-m["success"], -scores["ilos"]["success"], groups,
                                            n_boot=200)
    assert doc["M"]["overall"]["poi_ilos_success"] == list(want)
    cols = groups == 1
    want_b = stats.probability_of_improvement(m["formation_rms"][:, cols],
                                              scores["lyapunov"]["formation_rms"][:, cols],
                                              groups[cols], n_boot=200)
    assert doc["M"]["per_scenario"]["b"]["poi_lyapunov_formation_rms"] == list(want_b)
    assert set(METRICS) <= set(doc["lyapunov"]["overall"])
    assert "poi_lyapunov_formation_rms" not in doc["lyapunov"]["overall"]
