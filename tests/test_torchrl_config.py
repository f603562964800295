"""``coordpf train mappo|ippo`` refuses what it does not train, before importing TorchRL
(the training itself: tests/integration/test_torchrl_train.py, in CI's integration venv)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from agents import torchrl_train as tt  # noqa: E402
from agents.train import load_config  # noqa: E402
from agents.train import main as train_main  # noqa: E402


def _cfg(tmp_path: Path, *sets: str, scenario: str = "line") -> dict:
    return load_config(scenario, None, list(sets), algorithm="ppo", out=str(tmp_path / "r"),
                       task_version="v1")


@pytest.mark.parametrize(("sets", "match"), [
    (("residual.policy=\"lyapunov\"",), "residual and task are not supported"),
    (("residual.policy=\"lyapunov\"", "memory.integral=true"), "residual.integral instead"),
])
def test_refusals_name_the_reason(tmp_path: Path, sets: tuple[str, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        tt.check_marl_config(_cfg(tmp_path, *sets), "mappo")
    assert not (tmp_path / "r").exists()  # nothing written


def test_unknown_learner_and_sac_config(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"learner must be one of \['ippo', 'mappo'\], got 'qmix'"):
        tt.check_marl_config(_cfg(tmp_path), "qmix")
    sac = load_config("line", None, [], algorithm="sac", out=str(tmp_path / "s"))
    with pytest.raises(ValueError, match="trains with PPO's config"):
        tt.check_marl_config(sac, "ippo")


def test_cli_lists_the_learners_and_refuses_with_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert train_main(["--help"]) == 0
    assert "mappo" in capsys.readouterr().out
    rc = train_main(["mappo", "--scenario", "line", "--out", str(tmp_path / "r"),
                     "--set", "residual.policy=\"lyapunov\""])
    assert rc == 2
    err = capsys.readouterr().err
    assert "residual and task are not supported" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


@pytest.mark.skipif(importlib.util.find_spec("torchrl") is not None,
                    reason="TorchRL is installed here: the missing-extra message cannot show")
def test_without_torchrl_the_message_names_the_extra(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert train_main(["ippo", "--scenario", "line", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "pip install \"coordpf[marl]\"" in err
    assert not (tmp_path / "r").exists()
