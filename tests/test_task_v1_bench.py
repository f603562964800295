"""benchmarks.task_v1: rung globs and periods, the held-out cases, and the ladder rows
against an independent rollout of the same case."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import stats
from benchmarks.cases import case_seed, make_case
from benchmarks.task_v1 import (
    Rung,
    at_period,
    held_out,
    main,
    markdown,
    parse_rung,
    summarise,
    wall_seconds,
)
from coordpf_env.scenario import get_scenario


def _fake_run(path: Path, dt: float, substeps: int, wall: float | None = None) -> Path:
    path.mkdir(parents=True)
    doc = {"started": "2026-01-01T00:00:00", "scenarios": [{"dt": dt, "substeps": substeps}]}
    (path / "config.json").write_text(json.dumps(doc))
    if wall is not None:
        (path / "wall.json").write_text(json.dumps({"seconds": wall}))
    return path


def test_parse_rung(tmp_path: Path) -> None:
    for k in (1, 0):
        _fake_run(tmp_path / f"a_s{k}", 0.25, 5)
    (tmp_path / "a_sx").mkdir()  # not a run folder: ignored
    rung = parse_rung(f"A={tmp_path}/a_s*")
    assert rung == Rung("A", (str(tmp_path / "a_s0"), str(tmp_path / "a_s1")), 0.25, 5)
    _fake_run(tmp_path / "a_s2", 0.1, 2)
    with pytest.raises(ValueError, match=r"different control periods \[\(0.1, 2\), \(0.25, 5\)\]"):
        parse_rung(f"A={tmp_path}/a_s*")
    with pytest.raises(ValueError, match="no run folder"):
        parse_rung(f"B={tmp_path}/none*")
    with pytest.raises(ValueError, match="expects NAME=GLOB"):
        parse_rung("runs/a")


def test_held_out_cases_are_the_suite_cases_at_any_period() -> None:
    """Cases 1..n under the scenario's own name: its suite seeds, the same starts at
    every period, and never case 0 (the preset's own start, a training start)."""
    base = get_scenario("paper")
    slow, fast = held_out("paper", base, 3), held_out("paper", at_period(base, 0.25, 5), 3)
    assert [c.index for c in slow] == [1, 2, 3]
    assert [c.seed for c in fast] == [case_seed(20_250_905, "paper", i) for i in (1, 2, 3)]
    for a, b in zip(slow, fast, strict=True):
        assert a.scenario.start == b.scenario.start != base.start
        assert (b.scenario.dt, b.scenario.substeps) == (0.25, 5)
    assert at_period(base, base.dt, base.substeps) is base


def test_summarise_ratio_to_the_law_at_the_rungs_period_versus_all(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    runs = tuple(str(_fake_run(tmp_path / f"r{k}", 0.25, 5, wall=60.0 * (k + 1)))
                 for k in range(3))
    rung = Rung("R", runs, 0.25, 5)
    scores = {(lab, "paper"): rng.uniform(0.5, 3, (3, n, 8))
              for lab, n in (("R", 3), ("lyapunov@0.25", 1), ("lyapunov@0.05", 1),
                             ("ilos@0.25", 1), ("ilos@0.05", 1))}
    scores[("R", "paper")][2] = rng.integers(0, 2, (3, 8))
    rows = summarise([rung], scores, ["paper"], n_boot=100)
    row = rows[0]
    arr, law = scores[("R", "paper")], scores[("lyapunov@0.25", "paper")]
    assert row["rung"] == "R" and row["seeds"] == 3
    assert row["ratio_to_law"] == pytest.approx(stats.iqm(arr[0]) / stats.iqm(law[0]))
    assert row["formation_rms"] == list(stats.iqm_ci(arr[0], n_boot=100))
    assert row["success"] == list(stats.mean_ci(arr[2], n_boot=100))
    assert row["wall_s"] == pytest.approx(120.0)
    assert [s["success"] for s in row["per_seed"]] == list(arr[2].mean(axis=1))
    assert {r["rung"] for r in rows} == {"R", "ilos@0.05", "ilos@0.25", "lyapunov@0.05",
                                         "lyapunov@0.25"}
    # against every opponent at every period; P by hand (one opponent row)
    assert sorted(row["versus"]) == ["ilos@0.05", "ilos@0.25", "lyapunov@0.05",
                                     "lyapunov@0.25"]
    ilos = scores[("ilos@0.05", "paper")][0]
    assert row["versus"]["ilos@0.05"]["ratio"] == pytest.approx(stats.iqm(arr[0])
                                                                / stats.iqm(ilos))
    assert row["versus"]["ilos@0.05"]["poi"][0] == pytest.approx(
        np.mean(arr[0] < ilos[0][None, :]))
    # the strongest opponent is the one of lowest formation-RMS IQM, whatever its period
    iqms = {lab: stats.iqm(scores[(lab, "paper")][0]) for lab in row["versus"]}
    assert row["strongest"] == min(iqms, key=iqms.__getitem__)
    table = markdown(rows, 8)
    assert f"| R | paper | **{row['strongest']}** |" in table
    assert "| R | paper | ilos@0.05 |" in table or row["strongest"] == "ilos@0.05"


def test_wall_seconds_without_wall_json(tmp_path: Path) -> None:
    run = _fake_run(tmp_path / "r", 0.25, 5)
    assert np.isnan(wall_seconds(run))  # no final state yet
    (run / "model").mkdir()
    assert wall_seconds(run) > 0


def test_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--rung", f"A={tmp_path}/none*", "--out", str(tmp_path / "o")]) == 2
    assert "no run folder" in capsys.readouterr().err
    _fake_run(tmp_path / "a", 0.25, 5)
    assert main(["--rung", f"A={tmp_path}/a", "--rung", f"A={tmp_path}/a",
                 "--out", str(tmp_path / "o")]) == 2
    assert "names must be distinct" in capsys.readouterr().err
    assert main(["--rung", f"A={tmp_path}/a", "--baseline", "lyapunov:k2=x",
                 "--out", str(tmp_path / "o")]) == 2
    assert "--baseline 'lyapunov:k2=x'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("stable_baselines3")
    from agents.train import train

    out = tmp_path_factory.mktemp("task_v1") / "tiny_s0"
    over = {"dt": 0.25, "substeps": 5, "horizon": 5.0}
    train({"scenario": "paper", "n_worlds": 2, "timesteps": 256, "out": str(out),
           "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
           "curriculum": [{"scenario": "paper", "overrides": over}],
           "eval": {"freq": 0, "episodes": 1, "at_start": True,
                    "scenarios": [{"scenario": "paper", "overrides": over}]},
           "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
           "task": {"precision": 0.2}}, log=lambda _: None)
    return out


def test_ladder_end_to_end_against_a_rollout(tiny_run: Path, tmp_path: Path) -> None:
    """The rung's per-case numbers are those of the run's state simulated on that case at
    the run's period; the law runs at the rung's period and the scenario's own."""
    from agents.policies import load_policy
    from coordpf_env.metrics import episode_metrics
    from coordpf_env.simulate import simulate

    out = tmp_path / "ladder"
    assert main(["--rung", f"tiny={tiny_run}", "--cases", "2", "--n-boot", "50",
                 "--workers", "1", "--out", str(out)]) == 0
    doc = json.loads((out / "ladder.json").read_text())
    assert {r["rung"] for r in doc["rows"]} == {"tiny", "lyapunov@0.25", "lyapunov@0.05",
                                                "ilos@0.25", "ilos@0.05"}
    lines = (out / "cases.csv").read_text().splitlines()
    rows = [ln.split(",") for ln in lines[1:] if ln.startswith("tiny,")]
    assert [int(r[3]) for r in rows] == [1, 2]
    sc = dataclasses.replace(get_scenario("paper"), dt=0.25, substeps=5)
    for r in rows:
        case = make_case("paper", sc, int(r[3]))
        m = episode_metrics(simulate(case.scenario, load_policy(str(tiny_run / "best"),
                                                                case.scenario), case.seed))
        assert float(r[4]) == pytest.approx(m["formation_rms"], rel=1e-6)  # float32 batches
        assert float(r[6]) == m["success"]
    law = {r["rung"]: r for r in doc["rows"]}["lyapunov@0.25"]
    assert law["success"][0] == 1.0  # the law converges at a 0.25 s period
    assert (out / "ladder.md").read_text().count("| tiny | paper | 1 | 0.25 |") == 1
