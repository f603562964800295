"""``coordpf train mappo|ippo``: multi-agent PPO through TorchRL on the batched fleet.

    coordpf train mappo --scenario paper --task-version v1 --timesteps 6000000 --seed 0 \\
        --out runs/mappo_v1_s0 [--n-worlds W] [--config FILE] [--set ppo.KEY=VALUE ...]
    coordpf train ippo ... (the same options)

Both learners are PPO with one actor shared by every vehicle (parameter sharing, the
actor reads its own vehicle's observation only, so it acts decentralised). They
differ in the critic:

- **IPPO** (independent PPO): each vehicle's value is estimated from its own
  observation (the actor-critic of ``coordpf train ppo``, trained per vehicle).
- **MAPPO** (Yu et al. 2022): a centralised critic on the agent-specific global state,
  ``[own observation, every vehicle's observation in agent order, one-hot vehicle
  index]``; only training uses it (centralised training, decentralised execution).
  The "every vehicle's observation" block is the env's ``state()`` without the
  absolute poses (a path-relative value does not depend on where the paths lie).

What TorchRL contributes: the clipped PPO objective (:class:`torchrl.objectives.ClipPPOLoss`:
ratio clipping, advantage normalisation per minibatch, value loss), generalised
advantage estimation (:func:`torchrl.objectives.value.functional.generalized_advantage_estimate`,
with truncation bootstrapped from the critic's value of the terminal state and
terminations not bootstrapped), the probabilistic actor
(:class:`torchrl.modules.ProbabilisticActor` over an independent Gaussian with a
state-independent log standard deviation) and the TensorDict minibatches. The
environment side is the project's own batched vec env (``W`` worlds x ``N`` vehicles
in one compiled step, :class:`agents.vec_env.CoordPFVecEnv` behind ``VecNormalize``,
exactly the stack of ``coordpf train ppo``): TorchRL's PettingZoo wrapper would step
one world at a time.

The config is ``coordpf train ppo``'s (:func:`agents.train.load_config` with its
layers and checks: ``ppo.*`` holds the PPO hyper-parameters, ``vecnormalize``,
``eval``, ``n_worlds``, ``task_version``...), so a MAPPO run and a PPO run of the same
config differ only in the learner. The actor is an SB3 ``ActorCriticPolicy`` built
from ``ppo.policy_kwargs`` (same MLP, same orthogonal initialisation), so its states
are ordinary PPO states (:mod:`agents.run_folder`): ``coordpf eval``, ``coordpf bench``
and :func:`agents.policies.load_policy` load them unchanged. A MAPPO run also writes
its centralised critic to ``critic.pt`` (a torch state dict; not needed to act).
Run folder: ``config.json`` (``"learner"``: ``mappo``/``ippo``, ``"trainer"``:
``torchrl``), ``best/``, ``model/``, ``eval_log.jsonl``; runs cannot be resumed.
Needs the ``[marl]`` extra (``pip install "coordpf[marl]"``: TorchRL 0.15).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from agents.run_folder import (
    BEST_DIR,
    CONFIG_FILE,
    FORMAT,
    MODEL_DIR,
    NormalizerStats,
    save_state,
    write_json_atomic,
)
from coordpf_env.actions import ACTION_DIM
from coordpf_env.commandline import CommandParser, UsageError, require, run_command
from coordpf_env.scenario import SCENARIOS, scenario_dict
from coordpf_env.view import VERSIONS

#: learner name -> its critic ("local": own observation; "centralised": global state)
LEARNERS: dict[str, str] = {"ippo": "local", "mappo": "centralised"}
#: the centralised critic's weights in a MAPPO run folder
CRITIC_FILE = "critic.pt"
#: what config.json's ``trainer`` says for these runs
TRAINER = "torchrl"


# --------------------------------------------------------------------------- networks
def build_networks(cfg: Mapping[str, Any], learner: str, obs_space: Any,
                   n_agents: int) -> tuple[Any, Any, Any]:
    """(SB3 actor-critic policy, TorchRL actor, TorchRL critic) for ``learner``.

    The actor's loc is the policy's action head on its actor MLP, its scale
    ``exp(log_std)`` (state-independent, SB3's parameterisation). IPPO's critic is the
    policy's own value head on the observation; MAPPO's an MLP (``net_arch`` hidden
    layers, tanh, orthogonal initialisation) on ``critic_obs``.
    """
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.policies import ActorCriticPolicy
    from tensordict.nn import InteractionType, TensorDictModule
    from torchrl.modules import IndependentNormal, ProbabilisticActor

    ppo = cfg["ppo"]
    act_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), dtype=np.float32)
    policy = ActorCriticPolicy(obs_space, act_space, lambda _: ppo["learning_rate"],
                               **ppo["policy_kwargs"])

    class Head(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy

        def forward(self, obs: Any) -> tuple[Any, Any]:
            loc = self.policy.action_net(self.policy.mlp_extractor.forward_actor(obs))
            return loc, self.policy.log_std.exp().expand_as(loc)

    actor = ProbabilisticActor(
        TensorDictModule(Head(), in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=IndependentNormal,
        return_log_prob=True,  # training samples (TorchRL's default would be the mode)
        default_interaction_type=InteractionType.RANDOM)
    if LEARNERS[learner] == "local":
        class Value(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.policy = policy

            def forward(self, obs: Any) -> Any:
                return self.policy.value_net(self.policy.mlp_extractor.forward_critic(obs))

        net: Any = Value()
        key = "observation"
    else:
        net = central_critic(int(obs_space.shape[0]), n_agents,
                             list(ppo["policy_kwargs"].get("net_arch", [64, 64])))
        key = "critic_obs"
    critic = TensorDictModule(net, in_keys=[key], out_keys=["state_value"])
    return policy, actor, critic


def central_critic(obs_dim: int, n_agents: int, hidden: Sequence[int]) -> Any:
    """MAPPO's value MLP on ``[own obs, all N obs, one-hot index]`` (tanh, orthogonal
    initialisation with SB3's gains: sqrt(2) hidden, 1 on the value)."""
    import torch
    nn = torch.nn
    layers: list[Any] = []
    width = obs_dim * (n_agents + 1) + n_agents
    for h in hidden:
        layers += [nn.Linear(width, int(h)), nn.Tanh()]
        width = int(h)
    layers.append(nn.Linear(width, 1))
    for layer in layers:
        if isinstance(layer, nn.Linear):
            gain = 1.0 if layer is layers[-1] else float(np.sqrt(2))
            nn.init.orthogonal_(layer.weight, gain=gain)
            nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


def critic_inputs(obs: np.ndarray, n_agents: int, n_max: int | None = None) -> np.ndarray:
    """MAPPO's agent-specific global state for rows (..., W*N, D) of W worlds of N =
    ``n_agents`` vehicles in agent order: (..., W*N, D*(M+1)+M) = [own row, the world's N
    rows, zeros for M - N absent vehicles, one-hot vehicle index of width M], M = ``n_max``
    (default N; a curriculum of fleet sizes pads every block to its largest)."""
    m = n_agents if n_max is None else n_max
    lead = obs.shape[:-2]
    rows, dim = obs.shape[-2:]
    worlds = rows // n_agents
    per = obs.reshape(*lead, worlds, n_agents, dim)
    fleet = np.zeros((*lead, worlds, 1, m * dim), dtype=obs.dtype)
    fleet[..., : n_agents * dim] = per.reshape(*lead, worlds, 1, n_agents * dim)
    joint = np.broadcast_to(fleet, (*lead, worlds, n_agents, m * dim))
    onehot = np.broadcast_to(np.eye(n_agents, m, dtype=obs.dtype),
                             (*lead, worlds, n_agents, m))
    out = np.concatenate([per, joint, onehot], axis=-1)
    return out.reshape(*lead, rows, dim * (m + 1) + m)


def global_states(obs: np.ndarray, blocks: Sequence[tuple[int, int, int]]) -> np.ndarray:
    """:func:`critic_inputs` of slot rows (..., slots, D) laid out in curriculum blocks
    ``(start, stop, N)``, each padded to the largest N."""
    n_max = max(n for _, _, n in blocks)
    parts = [critic_inputs(obs[..., start:stop, :], n, n_max) for start, stop, n in blocks]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=-2)


# --------------------------------------------------------------------------- training
def advantages(values: np.ndarray, next_values: np.ndarray, rewards: np.ndarray,
               done: np.ndarray, terminated: np.ndarray, gamma: float, lam: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """GAE(gamma, lambda) advantages and value targets, arrays (T, slots) in time order.

    ``values[t]`` is the critic's value of the observation acted on at t,
    ``next_values[t]`` that of the state reached (for an episode that ended at t by
    truncation: its terminal state, bootstrapped; by termination: ignored), ``done``
    ends the lambda-recursion, ``terminated`` drops the bootstrap. TorchRL's
    :func:`~torchrl.objectives.value.functional.generalized_advantage_estimate` does
    the recursion (time on dim -2 of (slots, T, 1) tensors).
    """
    import torch
    from torchrl.objectives.value.functional import generalized_advantage_estimate

    def col(a: np.ndarray, dtype: Any = torch.float32) -> Any:
        return torch.as_tensor(np.ascontiguousarray(a.T[..., None])).to(dtype)

    adv, target = generalized_advantage_estimate(
        gamma, lam, col(values), col(next_values), col(rewards), col(done, torch.bool),
        col(terminated, torch.bool))
    return adv.squeeze(-1).T.numpy(), target.squeeze(-1).T.numpy()


def check_marl_config(cfg: Mapping[str, Any], learner: str) -> None:
    """Refuse what these learners do not train (UsageError/ValueError naming it); the
    rest is :func:`agents.train.check_config`'s."""
    from agents.train import check_config

    if learner not in LEARNERS:
        raise UsageError(f"learner must be one of {sorted(LEARNERS)}, got {learner!r}")
    check_config(cfg)
    if cfg["algorithm"] != "ppo":
        raise UsageError(f"{learner} trains with PPO's config (algorithm 'ppo'), got "
                         f"{cfg['algorithm']!r}")
    if cfg["residual"] is not None or cfg["task"] is not None:
        raise UsageError(f"coordpf train {learner} learns from scratch on the env's own "
                         "reward: residual and task are not supported")
    if cfg["out"] is None:
        raise ValueError("config out (the run directory) must be set, e.g. runs/mappo")


@dataclasses.dataclass
class Rollout:
    """One rollout of T steps over the slots: ``obs`` (T+1, slots, D) (the last row is the
    next rollout's first), ``action`` (T, slots, 2) as sampled (unclipped), ``log_prob``
    (T, slots), ``reward`` (T, slots), ``done`` and ``terminated`` (T, slots), and per step
    with truncated episodes ``(t, rows, obs)``: the truncated rows and the observation at
    t+1 with those rows replaced by their episodes' terminal observations."""

    obs: np.ndarray
    action: np.ndarray
    log_prob: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    terminated: np.ndarray
    truncations: list[tuple[int, np.ndarray, np.ndarray]]


def collect(env: Any, actor: Any, obs: np.ndarray, n_steps: int, log_prob_key: Any) -> Rollout:
    """Step the SB3 vec env ``env`` ``n_steps`` times from ``obs`` with actions sampled by
    the TorchRL ``actor`` (clipped to [-1, 1] for the env, stored as sampled)."""
    import torch
    from tensordict import TensorDict

    slots, dim = obs.shape
    ro = Rollout(np.empty((n_steps + 1, slots, dim), dtype=np.float32),
                 np.empty((n_steps, slots, ACTION_DIM), dtype=np.float32),
                 np.empty((n_steps, slots), dtype=np.float32),
                 np.empty((n_steps, slots), dtype=np.float32),
                 np.zeros((n_steps, slots), dtype=bool), np.zeros((n_steps, slots), dtype=bool),
                 [])
    for t in range(n_steps):
        ro.obs[t] = obs
        with torch.no_grad():
            td = actor(TensorDict({"observation": torch.as_tensor(obs)}, [slots]))
        action = td["action"].numpy()
        ro.action[t] = action
        ro.log_prob[t] = td[log_prob_key].numpy()
        obs, rew, done, infos = env.step(np.clip(action, -1.0, 1.0))
        obs = np.asarray(obs, dtype=np.float32)
        ro.reward[t] = rew
        ro.done[t] = done
        if done.any():
            ended = np.flatnonzero(done)
            truncated = np.array([bool(infos[k].get("TimeLimit.truncated", False))
                                  for k in ended])
            ro.terminated[t, ended[~truncated]] = True
            if truncated.any():
                last = obs.copy()
                for k in ended:
                    last[k] = infos[k]["terminal_observation"]
                ro.truncations.append((t, ended[truncated], last))
    ro.obs[n_steps] = obs
    return ro


def next_state_values(values: np.ndarray, ro: Rollout,
                      values_of: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The values (T, slots) of the states each step reached: ``values[1:]`` (the critic's
    values of ``ro.obs``), except where an episode was truncated, whose rows get
    ``values_of`` of their terminal observation (a terminated episode's next value is
    dropped by GAE; a restarted world's first observation is never bootstrapped from)."""
    out = values[1:].copy()
    for t, rows, last in ro.truncations:
        out[t, rows] = values_of(last)[rows]
    return out


def train_marl(config: Mapping[str, Any], learner: str, overwrite: bool = False,
               command: Sequence[str] | None = None,
               log: Callable[[str], None] = print) -> FsPath:
    """Train IPPO or MAPPO (``learner``) as configured (a resolved PPO config,
    :func:`agents.train.load_config`); returns the run folder."""
    from agents.train import (
        build_env,
        check_out,
        evaluate_for_selection,
        layout_of,
        record_evaluation,
        scenario_from_entry,
        training_entries,
        versions,
    )
    from agents.vec_env import CoordPFVecEnv

    cfg = dict(config)
    check_marl_config(cfg, learner)
    run = FsPath(cfg["out"])
    check_out(run, overwrite)
    import torch
    from tensordict import TensorDict
    from torchrl.objectives import ClipPPOLoss

    ppo = cfg["ppo"]
    torch.set_num_threads(cfg["torch_threads"])
    torch.manual_seed(cfg["seed"])

    env = build_env(cfg)  # VecNormalize(VecMonitor(CoordPFVecEnv)), as coordpf train ppo
    env.seed(cfg["seed"])
    base = env
    while not isinstance(base, CoordPFVecEnv):  # under VecNormalize, VecMonitor, memory
        base = base.venv
    blocks = [(b.offset, b.stop, b.n_vehicles) for b in base.blocks]
    n_agents = max(n for _, _, n in blocks)  # the critic's width (fleets padded to it)
    slots = env.num_envs
    policy, actor, critic = build_networks(cfg, learner, env.observation_space, n_agents)
    central = LEARNERS[learner] == "centralised"
    loss = ClipPPOLoss(actor, critic, clip_epsilon=ppo["clip_range"],
                       entropy_bonus=ppo["ent_coef"] > 0, entropy_coeff=ppo["ent_coef"] or None,
                       critic_coeff=ppo["vf_coef"], loss_critic_type="l2",
                       normalize_advantage=True)
    params = list(loss.parameters())
    optim = torch.optim.Adam(params, lr=ppo["learning_rate"], eps=1e-5)  # SB3's Adam
    log_prob_key = loss.tensor_keys.sample_log_prob

    if overwrite and run.is_dir():
        import shutil

        shutil.rmtree(run)
    run.mkdir(parents=True, exist_ok=True)
    record = {"format": FORMAT, "algorithm": learner, "learner": learner, "trainer": TRAINER,
              "critic": LEARNERS[learner], "residual": None, "config": cfg,
              "versions": {**versions(), "torchrl": _version("torchrl"),
                           "tensordict": _version("tensordict")},
              "seed": cfg["seed"], "command": list(sys.argv if command is None else command),
              "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "resumes": [],
              "scenarios": [scenario_dict(scenario_from_entry(e))
                            for e in training_entries(cfg)]}
    write_json_atomic(run / CONFIG_FILE, record)

    n_steps, gamma, lam = ppo["n_steps"], ppo["gamma"], ppo["gae_lambda"]
    batch = n_steps * slots
    iterations = -(-cfg["timesteps"] // batch)
    if iterations * batch != cfg["timesteps"]:
        log(f"coordpf train {learner}: --timesteps {cfg['timesteps']:,} rounds up to "
            f"{iterations * batch:,} (rollouts of n_steps {n_steps} x {slots} slots)")
    names = layout_of(cfg)
    kwargs = dict(ppo["policy_kwargs"])
    eval_freq = cfg["eval"]["freq"]

    def values_of(obs: np.ndarray) -> np.ndarray:
        """The critic's values of rows (..., slots, D) (no gradient)."""
        x = global_states(obs, blocks) if central else obs
        with torch.no_grad():
            return critic.module(torch.as_tensor(x, dtype=torch.float32)).squeeze(-1).numpy()

    def save(target: FsPath, steps: int, extra: Mapping[str, Any]) -> None:
        save_state(target, policy, NormalizerStats.from_vecnormalize(env), steps, kwargs,
                   extra={"trainer": TRAINER, "learner": learner, **extra},
                   algorithm="ppo", observation_names=names, memory=cfg.get("memory"))

    best, last_eval = float("inf"), -1

    def evaluate(steps: int) -> None:
        nonlocal best, last_eval
        last_eval = steps
        policy.set_training_mode(False)
        mean, score = evaluate_for_selection(cfg, policy, env)
        policy.set_training_mode(True)
        if score < best:
            best = score
            save(run / BEST_DIR, steps, {"eval_formation_rms": mean["formation_rms"],
                                          "eval_score": score,
                                          "selected_by": cfg["eval"]["select_by"]})
        record_evaluation(run, steps, best, mean)
        log(f"coordpf train {learner}: {steps:,} steps, eval formation RMS "
            f"{mean['formation_rms']:.4g} m (best score {best:.4g})")

    obs = np.asarray(env.reset(), dtype=np.float32)
    steps, next_eval = 0, eval_freq
    if cfg["eval"]["at_start"]:
        evaluate(0)
    started = time.perf_counter()
    dim = obs.shape[-1]
    for _ in range(iterations):
        ro = collect(env, actor, obs, n_steps, log_prob_key)
        obs = ro.obs[-1]
        steps += batch
        values = values_of(ro.obs)  # (T+1, slots)
        adv, target = advantages(values[:-1], next_state_values(values, ro, values_of),
                                 ro.reward, ro.done, ro.terminated, gamma, lam)
        data = {"observation": torch.as_tensor(ro.obs[:-1].reshape(batch, dim)),
                "action": torch.as_tensor(ro.action.reshape(batch, ACTION_DIM)),
                log_prob_key: torch.as_tensor(ro.log_prob.reshape(batch)),
                "advantage": torch.as_tensor(adv.reshape(batch, 1)),
                "value_target": torch.as_tensor(target.reshape(batch, 1))}
        if central:
            data["critic_obs"] = torch.as_tensor(
                global_states(ro.obs[:-1], blocks).reshape(batch, -1))
        rollout = TensorDict(data, [batch])
        for _epoch in range(ppo["n_epochs"]):
            order = torch.randperm(batch)
            for start in range(0, batch, ppo["batch_size"]):
                mb = rollout[order[start:start + ppo["batch_size"]]]
                out = loss(mb)
                total = out["loss_objective"] + out["loss_critic"]
                if "loss_entropy" in out.keys():
                    total = total + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(params, ppo["max_grad_norm"])
                optim.step()
        if eval_freq > 0 and steps >= next_eval:
            evaluate(steps)
            while next_eval <= steps:
                next_eval += eval_freq
    if last_eval != steps:
        evaluate(steps)
    save(run / MODEL_DIR, steps, {"wall_s": round(time.perf_counter() - started, 1)})
    if central:
        torch.save(critic.module.state_dict(), run / CRITIC_FILE)
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    record["wall_s"] = round(time.perf_counter() - started, 1)
    write_json_atomic(run / CONFIG_FILE, record)
    env.close()
    return run


def _version(module: str) -> str:
    from importlib.metadata import version

    return version(module)


# --------------------------------------------------------------------------- CLI
def build_parser(learner: str) -> argparse.ArgumentParser:
    """The parser of ``coordpf train mappo|ippo``."""
    critic = ("a centralised critic on the global state" if LEARNERS[learner] == "centralised"
              else "a critic on each vehicle's own observation")
    p = CommandParser(prog=f"coordpf train {learner}",
                      description=f"{learner.upper()} through TorchRL: one shared actor on "
                                  f"each vehicle's observation, {critic}.",
                      epilog="The config is coordpf train ppo's (ppo.* keys); the states load "
                             "in coordpf eval and coordpf bench like PPO's.")
    p.add_argument("--scenario", default=None, help=f"preset, one of {sorted(SCENARIOS)}")
    p.add_argument("--timesteps", type=int, default=None,
                   help="total agent-steps (rounded up to whole rollouts, printed)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--out", default=None, help="run folder (new or empty)")
    p.add_argument("--config", default=None, help="JSON file overlaid on the preset's config")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config entry, e.g. ppo.learning_rate=1e-4 (repeatable)")
    p.add_argument("--curriculum", default=None,
                   help="comma-separated presets trained together, e.g. line,circle,sine,fleet5")
    p.add_argument("--n-worlds", type=int, default=None,
                   help="worlds per scenario (default the config's)")
    p.add_argument("--torch-threads", type=int, default=None, help="torch threads (default 1)")
    p.add_argument("--task-version", default=None, choices=VERSIONS,
                   help="the task: v0 or v1 (0.25 s control period, reward v1, the v1 "
                        "recipe's defaults)")
    p.add_argument("--overwrite", action="store_true", help="replace the run folder --out")
    return p


def main(learner: str, argv: Sequence[str]) -> int:
    """``coordpf train mappo|ippo ...``."""
    from agents.train import load_config

    args = build_parser(learner).parse_args(list(argv))
    curriculum = None if args.curriculum is None else [c for c in args.curriculum.split(",") if c]

    def body() -> int:
        cfg = load_config(args.scenario, args.config, args.set, algorithm="ppo",
                          timesteps=args.timesteps, seed=args.seed, out=args.out,
                          curriculum=curriculum, n_worlds=args.n_worlds,
                          torch_threads=args.torch_threads, task_version=args.task_version)
        check_marl_config(cfg, learner)  # before the imports: a bad config says so first
        require(["torch", "stable_baselines3", "torchrl", "tensordict"], f"training {learner}")
        run = train_marl(cfg, learner, overwrite=args.overwrite,
                         command=["coordpf", "train", learner, *argv])
        print(f"coordpf train {learner}: run saved in {run}")
        return 0

    return run_command(f"coordpf train {learner}", body, args.debug)
