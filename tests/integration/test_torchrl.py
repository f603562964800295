"""TorchRL (and so BenchMARL, which steps PettingZoo tasks through it) takes the ParallelEnv as is.

TorchRL builds its specs from the infos of ``reset`` and writes each step's infos into
tensors of those specs, so these tests fail if an info key appears only at step, a
value is not a number (a nested dict), or the state leaves ``state_space``. Run in
the integration venv of ``.ci/run`` (``pip install "torch==2.13.0" "torchrl==0.15.*"``);
skipped where TorchRL is not installed.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("torchrl", reason="TorchRL is not installed (.ci/run installs torchrl "
                                      "0.15 in its integration venv)")

import torch  # noqa: E402

try:  # TorchRL 0.15 renamed SyncDataCollector to Collector
    from torchrl.collectors import Collector  # noqa: E402
except ImportError:  # pragma: no cover - TorchRL < 0.15
    from torchrl.collectors import SyncDataCollector as Collector  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import RandomPolicy, check_env_specs  # noqa: E402

from coordpf_env import parallel_env  # noqa: E402
from coordpf_env.infos import INFO_KEYS  # noqa: E402
from coordpf_env.reward import TERMS  # noqa: E402

GROUP = "vehicle"  # TorchRL groups agents vehicle_0 .. vehicle_{N-1} by their name prefix


def _wrap(*args, **kwargs) -> PettingZooWrapper:
    with warnings.catch_warnings():  # "PettingZoo in TorchRL is tested using version == ..."
        warnings.simplefilter("ignore", UserWarning)
        return PettingZooWrapper(env=parallel_env(*args, **kwargs), return_state=True,
                                 use_mask=False)


@pytest.mark.parametrize("name", ["paper", "fleet5"])
def test_check_env_specs(name: str) -> None:
    env = _wrap(name, max_cycles=20)
    n = env._env.task.n_vehicles  # the wrapped ParallelEnv
    assert env.group_map == {GROUP: [f"vehicle_{i}" for i in range(n)]}
    assert set(env.observation_spec[GROUP, "info"].keys()) == set(INFO_KEYS)
    assert env.observation_spec[GROUP, "observation"].shape == (n, 10)
    assert env.observation_spec["state"].shape == env._env.state_space.shape
    check_env_specs(env, seed=0)  # specs vs a real rollout: keys, shapes, dtypes, bounds


def test_rollout_through_terminations_carries_the_infos() -> None:
    """A narrow corridor: random actions end episodes; every step's infos are tensorised
    faithfully (the reward terms sum to the reward, the terminal step's forfeit included)."""
    env = _wrap("line", corridor=3.5, max_cycles=200)
    env.set_seed(3)
    torch.manual_seed(3)  # TorchRL's random actions come from torch's generator
    td = env.rollout(400, break_when_any_done=False)
    nxt = td["next"]
    assert td.batch_size == torch.Size([400])
    rewards = nxt[GROUP, "reward"].squeeze(-1)  # (T, N)
    terms = torch.stack([nxt[GROUP, "info", f"reward_{t}"] for t in TERMS]).sum(0)
    torch.testing.assert_close(terms, rewards, rtol=1e-5, atol=1e-3)
    ended = nxt[GROUP, "terminated"].squeeze(-1).all(-1)
    assert ended.any()  # at least one termination, and its forfeit is in the infos
    assert bool((nxt[GROUP, "info", "reward_termination"][ended] < 0).all())
    state = nxt["state"].numpy()
    space = env._env.state_space  # the wrapped ParallelEnv's
    assert np.all(state >= space.low) and np.all(state <= space.high)


def test_collector() -> None:
    """TorchRL's single-process collector (``SyncDataCollector`` before 0.15)."""
    env = _wrap("sine", max_cycles=30)
    policy = RandomPolicy(env.full_action_spec)
    collector = Collector(env, policy, frames_per_batch=40, total_frames=80)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    for batch in batches:
        assert batch.batch_size == torch.Size([40])
        n = batch[GROUP, "observation"].shape[1]
        assert batch["next", GROUP, "info", "formation_error"].shape == (40, n)
        assert torch.isfinite(batch["next", GROUP, "reward"]).all()
    # 80 frames over 30-step episodes: the collector reset the env along the way
    done = torch.cat([b["next", "done"] for b in batches])
    assert int(done.sum()) == 2
