"""benchmarks.robustness: the sweeps' conditions, a tiny grid end to end, CLI errors."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import cases as bc
from benchmarks import robustness as rb
from benchmarks import stats
from coordpf_env.metrics import episode_metrics
from coordpf_env.scenario import PAPER_CURRENT, PAPER_LINK, PAPER_SENSING, SCENARIOS
from coordpf_env.simulate import simulate
from tests.test_cli_errors import ERROR, classify


def test_points_carry_the_swept_condition() -> None:
    paper = SCENARIOS["paper"]
    link = rb.conditions_for(rb.Point("link", 0.3, 1.0), paper).link
    assert link is not None and (link.loss, link.latency, link.period) == (0.3, 1.0, 0.5)
    assert link.burst == PAPER_LINK.burst
    # above 75 % loss a mean burst of 3 is impossible: the shortest one, loss / (1 - loss)
    hi = rb.conditions_for(rb.Point("link", 0.9, 0.0), paper).link
    assert hi is not None and hi.burst == pytest.approx(9.0) and hi.loss == 0.9
    fast = dataclasses.replace(paper, v1_d=1.2)
    cur = rb.conditions_for(rb.Point("current", 0.5), fast).current
    assert cur is not None and cur.speed == 0.5 * 1.2 and cur.direction == PAPER_CURRENT.direction
    sen = rb.conditions_for(rb.Point("noise", 2.0), paper).sensing
    assert sen is not None and sen.position_std == 2 * PAPER_SENSING.position_std
    assert sen.heading_std == 2 * PAPER_SENSING.heading_std
    assert sen.speed_std == 2 * PAPER_SENSING.speed_std
    with pytest.raises(ValueError, match="constant leader speed"):
        rb.reference_speed(SCENARIOS["varying_speed"])


def test_points_reuse_the_suite_cases() -> None:
    sc, cases = rb.point_cases("paper", SCENARIOS["paper"], rb.Point("noise", 1.0), 3)
    suite = bc.build_suite("full", cases_per_scenario=3, scenarios=("paper",))
    assert [c.seed for c in cases] == [c.seed for c in suite.cases]
    assert [c.scenario.start for c in cases] == [c.scenario.start for c in suite.cases]
    assert sc.name == "paper@noise=1" and all(c.scenario.conditions == sc.conditions
                                              for c in cases)


@pytest.mark.slow
def test_tiny_grid_end_to_end(tmp_path: Path) -> None:
    """Every output; each score is what simulate() gives for that case; the band is the
    percentile bootstrap of the mean of those scores."""
    argv = ["--out", str(tmp_path), "--cases", "2", "--loss", "0,0.5", "--latency", "0.3",
            "--current", "0.3", "--noise", "2", "--horizon", "4", "--n-boot", "50",
            "--policy", "lyapunov", "--policy", "ilos", "--no-progress"]
    assert rb.main(argv) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {"robustness.csv", "robustness.json", "robustness_link.png",
            "robustness_current.png", "robustness_noise.png"} <= names
    doc = json.loads((tmp_path / "robustness.json").read_text())
    rows = list(csv.DictReader((tmp_path / "robustness.csv").open()))
    assert len(rows) == len(doc["rows"]) == (2 + 1 + 1) * 2
    base = rb.base_scenario(rb.RobustnessConfig(tmp_path, horizon=4.0))
    row = next(r for r in doc["rows"] if r["sweep"] == "current" and r["policy"] == "lyapunov")
    sc, cases = rb.point_cases("paper", base, rb.Point("current", 0.3), 2)
    from agents.policies import load_policy

    want = [episode_metrics(simulate(c.scenario, load_policy("lyapunov", sc), seed=c.seed))
            [rb.METRIC] for c in cases]
    assert np.allclose(row["scores"], want, rtol=1e-12, atol=1e-15)
    est = stats.bootstrap_mean(want, 50, seed=rb._boot_seed(rb.Point("current", 0.3)))
    assert (row["mean"], row["lo"], row["hi"]) == pytest.approx(tuple(est))
    csv_row = next(r for r in rows if r["sweep"] == "current" and r["policy"] == "lyapunov")
    assert float(csv_row[f"{rb.METRIC}_mean"]) == row["mean"]
    assert doc["seeds"] == [c.seed for c in cases]


@pytest.mark.parametrize("argv, word", [
    ([], "--out"),
    (["--out", "o", "--loss", "0,1"], "--loss must be comma-separated numbers in [0, 0.99]"),
    (["--out", "o", "--loss", "x"], "--loss"),
    (["--out", "o", "--latency", "-1"], "--latency"),
    (["--out", "o", "--noise", "nan"], "--noise"),
    (["--out", "o", "--sweeps", "wind"], "--sweeps"),
    (["--out", "o", "--cases", "0"], "--cases must be an integer >= 1"),
    (["--out", "o", "--scenario", "nope"], "--scenario must be one of"),
    (["--out", "o", "--scenario", "varying_speed", "--no-figures"], "constant leader speed"),
    (["--out", "o", "--policy", "bogus"], "no such file or directory"),
    (["--out", "o", "--policy", "ilos:delta=x"], "must be a number"),
    (["--out", "o", "--policy", "lyapunov", "--policy", "lyapunov"], "unique"),
    (["--out", "o", "--horizon", "0"], "--horizon must be > 0"),
    (["--out", "afile"], "not a directory"),
])
def test_bad_arguments_give_one_line_errors(argv: list[str], word: str, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    rc, raised = None, None
    try:
        rc = rb.main(argv)
    except BaseException as exc:  # noqa: B036 - any escape is classified
        raised = exc
    err = capsys.readouterr().err
    assert classify(rc, err, raised) == ERROR, (rc, err, raised)
    assert word in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]  # nothing written
