"""Record (or check) closed-loop trajectories of every preset: the numerical contract of
the simulator across rewrites (the compiled step agrees with the numpy implementation
recorded in the file to <= 1e-12 relative over 1,000 steps).

For every preset: two worlds (``FleetTask``, seed 0), 1,000 control steps under the
reference controller plus a seeded perturbation of amplitude 0.1 (so the commands are
not the controller's fixed point), the episode's truncation ignored; the commands are
rounded to float32 and stored. Every 20th step it stores the state rows ``q``, the
observation and the reward. ``--check`` replays the stored commands (open loop), so
that it compares the simulators on identical inputs: the closed loop itself would
amplify rounding through the backstepping law's finite difference (S9), and numpy's
math functions differ by an ulp between versions.

    python tools/golden_trajectories.py --write tests/data/golden_numpy.npz   # record
    python tools/golden_trajectories.py --check tests/data/golden_numpy.npz   # compare

``tests/data/golden_numpy.npz`` was recorded with the numpy core of commit 8f818de
(coordpf 0.2.0, before the compiled step); ``tests/test_compiled_step.py`` checks it.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

STEPS = 1000
EVERY = 20
WORLDS = 2


def trajectories(name: str, actions: np.ndarray | None = None, steps: int = STEPS
                 ) -> dict[str, np.ndarray]:
    """The recorded arrays of one preset: q (K, rows, W, N), obs (K, W, N, D), reward
    (K, W, N) and the commands (steps, W, N, 2) float32: those given (a replay) or the
    reference controller's plus the perturbation (a recording)."""
    from baselines.lyapunov import lyapunov_policy
    from coordpf_env.scenario import get_scenario
    from coordpf_env.task import FleetTask

    sc = get_scenario(name)
    task = FleetTask(sc, WORLDS)
    policy = lyapunov_policy(sc)
    state, _, obs = task.reset(np.random.default_rng(0))
    noise = np.random.default_rng(1)
    qs, observations, rewards, commands = [], [], [], []
    for k in range(1, steps + 1):
        if actions is None:
            act, _ = policy.predict(obs.reshape(-1, obs.shape[-1]))
            act = np.asarray(act, dtype=np.float64).reshape(WORLDS, sc.n_vehicles, 2)
            act = (act + 0.1 * noise.uniform(-1.0, 1.0, act.shape)).astype(np.float32)
        else:
            act = actions[k - 1]
        commands.append(act)
        res = task.step(state, act.astype(np.float64))
        state, obs = res.state, res.obs
        if k % EVERY == 0:
            qs.append(state.q.copy())
            observations.append(obs.copy())
            rewards.append(res.reward.copy())
    return {"q": np.array(qs), "obs": np.array(observations), "reward": np.array(rewards),
            "actions": np.array(commands)}


def relative_error(new: np.ndarray, old: np.ndarray) -> float:
    """max |new - old| / max(|old|, 1) (elementwise; 0 where both are NaN)."""
    both_nan = np.isnan(new) & np.isnan(old)
    diff = np.where(both_nan, 0.0, np.abs(new.astype(np.float64) - old.astype(np.float64)))
    return float(np.max(diff / np.maximum(np.abs(old.astype(np.float64)), 1.0)))


def main(argv: list[str] | None = None) -> int:
    from coordpf_env.scenario import SCENARIOS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", help="record every preset into this .npz")
    group.add_argument("--check", help="compare every preset against this .npz")
    args = parser.parse_args(argv)
    if args.write:
        out = {}
        for name in SCENARIOS:
            for key, arr in trajectories(name).items():
                out[f"{name}/{key}"] = arr
            print(name, flush=True)
        np.savez_compressed(args.write, **out)
        return 0
    ref = np.load(args.check)
    worst = 0.0
    for name in SCENARIOS:
        got = trajectories(name, ref[f"{name}/actions"])
        errs = {k: relative_error(got[k], ref[f"{name}/{k}"]) for k in ("q", "obs", "reward")}
        worst = max(worst, *errs.values())
        print(f"{name:16s} " + "  ".join(f"{k} {e:.2e}" for k, e in errs.items()), flush=True)
    print(f"worst relative error {worst:.3e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
