"""Record (or check) the outputs of every env view on every preset, bit for bit.

The check of a refactoring that must not change a single number: for every preset it
runs each view of the task under seeded actions (some outside the action box, so the
clipping shows) with short horizons (so auto-resets and restarts happen) and stores
every observation, reward, episode flag and info value, the global state, the
actions of the reference controller and a recorded episode:

- the PettingZoo ParallelEnv (``reset(seed=3)``, 60 steps, ``state()`` each step),
- the Gymnasium ``FleetEnv`` and ``SingleVehicleEnv`` (the others driven by the
  reference controller),
- the Gymnasium vector envs (3 sub-envs, ``max_episode_steps=25``, 60 steps),
- the SB3 ``VecEnv`` (3 worlds, horizon 25 steps, 60 steps),
- :func:`coordpf_env.simulate.simulate` with the reference controller (horizon 4 s).

``--check`` compares every stored array with a new run byte for byte (dtype, shape
and bytes: -0.0 and 0.0 differ, NaN payloads count) and lists what differs::

    python tools/fingerprint.py --write /tmp/before.npz
    python tools/fingerprint.py --check /tmp/before.npz
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

STEPS = 60
SHORT = 25  # steps of the vector views' episodes


def _numbers(prefix: str, value: Any) -> Iterator[tuple[str, np.ndarray]]:
    """(key, array) for every number in a (nested) info value."""
    if isinstance(value, dict):
        for k in sorted(value):
            yield from _numbers(f"{prefix}/{k}", value[k])
    elif isinstance(value, list | tuple):
        for k, v in enumerate(value):
            yield from _numbers(f"{prefix}/{k}", v)
    elif value is not None:
        yield prefix, np.asarray(value)


def _actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return rng.uniform(-1.3, 1.3, shape).astype(np.float32)


def record(names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Every recorded array, keyed ``preset/view/step/field``."""
    from agents.vec_env import CoordPFVecEnv
    from baselines.envs import single_vehicle_env, single_vehicle_vector_env
    from baselines.lyapunov import lyapunov_policy
    from coordpf_env.env import CoordPFParallelEnv
    from coordpf_env.gym_env import FleetEnv
    from coordpf_env.scenario import SCENARIOS, get_scenario
    from coordpf_env.simulate import simulate
    from coordpf_env.vector import FleetVectorEnv

    out: dict[str, np.ndarray] = {}

    def put(key: str, value: Any) -> None:
        for k, v in _numbers(key, value):
            out[k] = v

    for name in names or sorted(SCENARIOS):
        sc = get_scenario(name)
        n = sc.n_vehicles
        rng = np.random.default_rng(7)
        # ParallelEnv
        env = CoordPFParallelEnv(name)
        obs, infos = env.reset(seed=3)
        put(f"{name}/parallel/reset", {"obs": obs, "infos": infos, "state": env.state()})
        for k in range(STEPS):
            if not env.agents:
                obs, infos = env.reset()
                put(f"{name}/parallel/{k}/reset", {"obs": obs, "infos": infos})
            act = _actions(rng, (n, 2))
            res = env.step({a: act[i] for i, a in enumerate(env.agents)})
            put(f"{name}/parallel/{k}", {"step": res, "state": env.state()})
        # the reference controller's actions on the ParallelEnv's observations
        policy = lyapunov_policy(sc)
        put(f"{name}/reference", policy.predict(np.stack(list(obs.values())))[0])
        # Gymnasium single-world views
        fleet = FleetEnv(name)
        put(f"{name}/fleet/reset", fleet.reset(seed=4))
        single = single_vehicle_env(name, vehicle=n - 1)
        put(f"{name}/single/reset", single.reset(seed=5))
        ended = {"fleet": False, "single": False}
        for k in range(STEPS):
            for key, view, dim in (("fleet", fleet, n * 2), ("single", single, 2)):
                if ended[key]:
                    put(f"{name}/{key}/{k}/reset", view.reset())
                step = view.step(_actions(rng, (dim,)))
                ended[key] = bool(step[2] or step[3])
                put(f"{name}/{key}/{k}", step)
        # Gymnasium vector views, with next-step autoresets
        fvec = FleetVectorEnv(3, name, max_episode_steps=SHORT, info_detail=True)
        put(f"{name}/fleet_vector/reset", fvec.reset(seed=6))
        svec = single_vehicle_vector_env(3, name, max_episode_steps=SHORT)
        put(f"{name}/single_vector/reset", svec.reset(seed=8))
        for k in range(STEPS):
            put(f"{name}/fleet_vector/{k}", fvec.step(_actions(rng, (3, n * 2))))
            put(f"{name}/single_vector/{k}", svec.step(_actions(rng, (3, 2))))
        # the SB3 VecEnv, restarting worlds inside the step
        venv = CoordPFVecEnv(get_scenario(name, horizon=SHORT * sc.dt), n_worlds=3)
        venv.seed(9)
        put(f"{name}/sb3/reset", venv.reset())
        for k in range(STEPS):
            o, r, d, i = venv.step(_actions(rng, (venv.num_envs, 2)))
            put(f"{name}/sb3/{k}", {"obs": o, "reward": r, "done": d, "infos": i})
        # one recorded episode of the reference controller
        traj = simulate(get_scenario(name, horizon=4.0), policy, seed=10)
        put(f"{name}/simulate", {k: v for k, v in vars(traj).items()
                                 if isinstance(v, np.ndarray | dict)})
    return out


def compare(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> list[str]:
    """Keys whose arrays differ in dtype, shape or bytes, and keys only one side has."""
    bad = [f"missing: {k}" for k in sorted(set(want) - set(got))]
    bad += [f"extra: {k}" for k in sorted(set(got) - set(want))]
    for k in sorted(set(got) & set(want)):
        a, b = got[k], want[k]
        if a.dtype != b.dtype or a.shape != b.shape or a.tobytes() != b.tobytes():
            bad.append(f"differs: {k} ({a.dtype}{a.shape} vs {b.dtype}{b.shape})")
    return bad


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", help="record into this .npz")
    group.add_argument("--check", help="compare a new run with this .npz")
    parser.add_argument("--preset", action="append", help="only these presets")
    args = parser.parse_args(argv)
    got = record(args.preset)
    if args.write:
        np.savez_compressed(args.write, **got)
        print(f"wrote {len(got)} arrays to {args.write}")
        return 0
    with np.load(args.check) as f:
        want = {k: f[k] for k in f.files}
    if args.preset:
        want = {k: v for k, v in want.items() if k.split("/")[0] in args.preset}
    bad = compare(got, want)
    for line in bad[:50]:
        print(line)
    print(f"{len(got)} arrays, {len(bad)} differences")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
