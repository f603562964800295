"""benchmarks.conditions_cost: its variants, the timed step, the A/B worker, bad options."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import conditions_cost as cc
from coordpf_env.scenario import SCENARIOS
from coordpf_env.task import FleetTask


def test_variants_take_one_condition_each() -> None:
    base = SCENARIOS["paper"]
    assert cc.variant_scenario(base, "off").conditions is None
    harsh = SCENARIOS["paper_harsh"].conditions
    assert cc.variant_scenario(base, "all (harsh)").conditions == harsh
    gm = cc.variant_scenario(base, "current (Gauss-Markov)").conditions
    assert gm is not None and gm.current == harsh.current  # type: ignore[union-attr]
    assert (gm.sensing, gm.actuation, gm.link) == (None, None, None)
    for v, preset in (("current", "paper_current"), ("noisy", "paper_noisy"),
                      ("lag", "paper_lag"), ("lossy", "paper_lossy")):
        assert cc.variant_scenario(base, v).conditions == SCENARIOS[preset].conditions
    # only the conditions and the horizon differ from the base
    sc = cc.variant_scenario(base, "lossy")
    assert sc.horizon == 1000.0 and sc.offsets == base.offsets and sc.path == base.path


def test_the_timed_step_is_the_task_step() -> None:
    """The stepper advances exactly as FleetTask.step does, and goes back to its start."""
    sc = cc.variant_scenario(SCENARIOS["paper"], "lossy")
    st = cc.Stepper(sc, 3)
    task = FleetTask(sc, 3)
    rng = np.random.default_rng(0)
    state = task.reset(rng)[0]
    action = rng.uniform(-0.2, 0.2, (3, sc.n_vehicles, 2))
    assert np.array_equal(st.action, action)
    for _ in range(20):
        state = task.step(state, action).state
    assert np.array_equal(st.state.q, state.q)
    st.count = cc.RESTART_EVERY - 1
    st.step()
    assert st.state is st.start
    assert st.seconds_per_step(0.001) > 0.0


@pytest.mark.slow
def test_worker_times_the_tree_it_is_given(capsys: pytest.CaptureFixture[str]) -> None:
    doc = cc._run_worker(cc.HERE, "paper", 0.01, 2)
    assert Path(doc["tree"]) == cc.HERE
    assert set(doc["times"]) == {str(w) for w in cc.WORLDS}
    assert all(len(v) == 2 and min(v) > 0 for v in doc["times"].values())
    json.dumps(doc)


@pytest.mark.parametrize("argv, word", [
    (["--compare", "/nonexistent"], "is not a coordpf checkout"),
    (["--seconds", "0"], "--seconds must be > 0"),
    (["--repeats", "0"], "--repeats"),
])
def test_bad_options(argv: list[str], word: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cc.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert word in err and len([ln for ln in err.splitlines() if ln.strip()]) == 1
