"""The headroom figure's script: paired cases across results folders, the best learned row."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.headroom import main, read_cases


def _write(folder: Path, rows: list[tuple[str, str, int, float]]) -> None:
    folder.mkdir(parents=True)
    with open(folder / "cases.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "run", "scenario", "case", "formation_rms"])
        for policy, scenario, case, value in rows:
            w.writerow([policy, 0, scenario, case, value])


def test_headroom_pairs_cases_and_picks_the_best_learned(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    lyap = rng.uniform(1.0, 2.0, 6)
    a = [("lyapunov", "s", i, v) for i, v in enumerate(lyap)]
    a += [("ilos", "s", i, v * 0.9) for i, v in enumerate(lyap)]
    a += [("ppo_a", "s", i, v * 1.1) for i, v in enumerate(lyap)]
    a += [("ppo_b", "s", i, v * 0.95) for i, v in enumerate(lyap)]
    # the MPC ran cases 0..3 only, in another folder: the figure uses those four
    b = [("mpc", "s", i, v * 0.5) for i, v in enumerate(lyap[:4])]
    _write(tmp_path / "a", a)
    _write(tmp_path / "b", b)
    out = tmp_path / "out"
    assert main(["--results", str(tmp_path / "a"), "--results", str(tmp_path / "b"),
                 "--row", "paper's law=lyapunov", "--row", "ILOS=ilos", "--row", "MPC=mpc",
                 "--learned", "ppo_a", "--learned", "ppo_b", "--versus", "mpc",
                 "--n-boot", "200", "--out", str(out)]) == 0
    doc = json.loads((out / "headroom.json").read_text())["scenarios"]["s"]
    assert doc["cases"] == 4
    assert doc["rows"]["paper's law"]["mean"] == pytest.approx(lyap[:4].mean())
    assert doc["rows"]["MPC"]["mean"] == pytest.approx(0.5 * lyap[:4].mean())
    assert doc["rows"]["best learned"]["label"] == "ppo_b"
    assert doc["rows"]["best learned"]["mean"] == pytest.approx(0.95 * lyap[:4].mean())
    assert doc["rows"]["MPC"]["p_better_than_lyapunov"][0] == 1.0
    assert doc["rows"]["MPC"]["p_better_than_ilos"][0] == 1.0
    assert (out / "headroom.png").stat().st_size > 0
    assert "| s | 4 |" in (out / "headroom.md").read_text()


def test_a_later_folder_replaces_the_rows_it_reruns(tmp_path: Path) -> None:
    _write(tmp_path / "a", [("lyapunov", "s", 0, 1.0), ("lyapunov", "s", 1, 2.0),
                            ("tuned", "s", 0, 3.0), ("tuned", "s", 1, 4.0),
                            ("group", "s", 0, 5.0), ("group", "s", 0, 7.0)])
    # the rerun holds case 1 of "tuned" only: case 0 and the other policies stay
    _write(tmp_path / "b", [("tuned", "s", 1, 0.5)])
    cases = read_cases([str(tmp_path / "a"), str(tmp_path / "b")])
    assert cases["tuned"] == {("s", 0): [3.0], ("s", 1): [0.5]}
    assert cases["lyapunov"] == {("s", 0): [1.0], ("s", 1): [2.0]}
    # the runs of a group within one folder are kept side by side
    assert cases["group"] == {("s", 0): [5.0, 7.0]}


def test_headroom_refuses_unknown_labels_and_folders(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    _write(tmp_path / "a", [("lyapunov", "s", 0, 1.0)])
    assert main(["--results", str(tmp_path / "a"), "--row", "x=nothing",
                 "--out", str(tmp_path / "o")]) == 2
    assert "nothing" in capsys.readouterr().err
    assert main(["--results", str(tmp_path / "none"), "--row", "lyapunov",
                 "--out", str(tmp_path / "o")]) == 2
    assert "cases.csv" in capsys.readouterr().err


def test_pooled_comparison_per_condition_weighs_scenarios_equally(tmp_path: Path) -> None:
    """P(MPC better than X) pooled per condition and over all, scenarios as groups, against
    the fractions counted by hand: on `s` (6 cases) MPC beats the law on 6 and ILOS on 3;
    on `t@current` (2 cases) the law on 1 and ILOS on 0; on `u@current` (4 cases) ties
    with the law on all (1/2 each) and beats ILOS on 4."""
    law_s = np.arange(1.0, 7.0)
    rows = [("lyapunov", "s", i, v) for i, v in enumerate(law_s)]
    rows += [("ilos", "s", i, v) for i, v in enumerate([0.1, 0.1, 0.1, 9, 9, 9])]
    rows += [("mpc", "s", i, 0.5) for i in range(6)]
    rows += [("lyapunov", "t@current", i, v) for i, v in enumerate([2.0, 0.1])]
    rows += [("ilos", "t@current", i, 0.1) for i in range(2)]
    rows += [("mpc", "t@current", i, 1.0) for i in range(2)]
    rows += [("lyapunov", "u@current", i, 1.0) for i in range(4)]
    rows += [("ilos", "u@current", i, 3.0) for i in range(4)]
    rows += [("mpc", "u@current", i, 1.0) for i in range(4)]
    _write(tmp_path / "a", rows)
    out = tmp_path / "out"
    assert main(["--results", str(tmp_path / "a"), "--row", "law=lyapunov", "--row",
                 "ILOS=ilos", "--row", "MPC=mpc", "--versus", "mpc", "--n-boot", "200",
                 "--out", str(out)]) == 0
    pool = json.loads((out / "headroom.json").read_text())["pooled"]
    expect = {"none": {"law": 6 / 6, "ILOS": 3 / 6},
              "current": {"law": (1 / 2 + 1 / 2) / 2, "ILOS": (0 / 2 + 4 / 4) / 2},
              "all": {"law": (1 + 1 / 2 + 1 / 2) / 3, "ILOS": (1 / 2 + 0 + 1) / 3}}
    for cond, by_other in expect.items():
        for other, p in by_other.items():
            got = pool[cond]["MPC"][other]
            assert got["p_better"][0] == pytest.approx(p), (cond, other)
            assert got["p_better"][1] - 1e-12 <= got["p_better"][0] <= got["p_better"][2] + 1e-12
    assert pool["current"]["MPC"]["law"]["scenarios"] == 2
    assert pool["all"]["MPC"]["law"]["cases"] == 12
    assert "| current | MPC | 2 | 6 |" in (out / "headroom.md").read_text()
    assert main(["--results", str(tmp_path / "a"), "--row", "law=lyapunov",
                 "--versus", "ilos", "--out", str(out)]) == 2  # not a row: a clear error
