"""The algorithms of ``coordpf train``: what differs between PPO and SAC, each in one place.

Everything else (config layering, the vec env stack, the residual wrapper, evaluation
and checkpoint callbacks, run folders, resume) is shared in :mod:`agents.train` and
:mod:`agents.run_folder`. An :class:`Algorithm` knows

- its SB3 class, its policy class and which of their arguments coordpf sets itself;
- the value rules of its hyper-parameters (checked before anything is written, each
  error naming the key, the value and what is allowed);
- the training state beyond the policy weights: optimiser state dicts (PPO: the
  policy's optimiser; SAC: actor, critic and entropy-coefficient optimisers) and
  JSON fields (``n_updates``; SAC: ``log_ent_coef``), and how to restore them;
- how many agent-steps one training iteration takes (``--timesteps`` rounds up to it).

SAC's replay buffer is not stored in a state: a resumed SAC run starts with an empty
buffer and collects ``learning_starts`` fresh agent-steps with the restored policy
before its next update (weights, target critic, optimisers, entropy coefficient and
normaliser are restored exactly).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

#: arguments of the SB3 algorithm classes coordpf sets itself (not configurable)
SET_BY_COORDPF = ("policy", "env", "seed", "device", "tensorboard_log", "verbose",
                  "_init_setup_model")


# --------------------------------------------------------------------------- value rules
Rule = tuple[Callable[[Any], bool], str]


def _num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)


def _int(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int)


def positive() -> Rule:
    return (lambda v: _num(v) and v > 0, "a number > 0")


def non_negative() -> Rule:
    return (lambda v: _num(v) and v >= 0, "a number >= 0")


def unit(lo_open: bool = True) -> Rule:
    if lo_open:
        return (lambda v: _num(v) and 0 < v <= 1, "a number in (0, 1]")
    return (lambda v: _num(v) and 0 <= v <= 1, "a number in [0, 1]")


def integer(lo: int) -> Rule:
    return (lambda v: _int(v) and v >= lo, f"an integer >= {lo}")


def optional(rule: Rule) -> Rule:
    check, text = rule
    return (lambda v: v is None or check(v), f"null or {text}")


def _ent_coef(v: Any) -> bool:
    if isinstance(v, str):
        if v == "auto":
            return True
        head, sep, tail = v.partition("_")
        try:
            return head == "auto" and bool(sep) and float(tail) > 0 and math.isfinite(float(tail))
        except ValueError:
            return False
    return _num(v) and v > 0


def check_values(kwargs: Mapping[str, Any], rules: Mapping[str, Rule], where: str) -> None:
    """Raise ValueError for the first ``kwargs`` entry that breaks its rule."""
    for key, (ok, allowed) in rules.items():
        if key in kwargs and not ok(kwargs[key]):
            raise ValueError(f"config {where}{key} must be {allowed}, got {kwargs[key]!r}")


# --------------------------------------------------------------------------- algorithms
class Algorithm:
    """PPO's and SAC's common interface (subclasses fill in the differences)."""

    name = ""
    #: policy constructor arguments the algorithm passes itself
    policy_set_by_algo: tuple[str, ...] = ("observation_space", "action_space", "lr_schedule",
                                           "use_sde")
    #: algorithm arguments that take Python objects (not expressible in JSON configs)
    not_configurable: tuple[str, ...] = ()
    rules: Mapping[str, Rule] = {}

    def model_class(self) -> Any:
        raise NotImplementedError

    def policy_class(self) -> Any:
        raise NotImplementedError

    def check_kwargs(self, kwargs: Any) -> None:
        """``<name>.*`` against the class's parameters and the value rules,
        ``<name>.policy_kwargs.*`` against the policy's parameters (ValueError naming the key)."""
        import inspect

        where = f"{self.name}."
        if not isinstance(kwargs, Mapping):
            raise ValueError(f"config {self.name} must be an object, got {kwargs!r}")
        allowed = [k for k in inspect.signature(self.model_class().__init__).parameters
                   if k not in ("self", *SET_BY_COORDPF, *self.not_configurable)]
        unknown_keys(list(kwargs), allowed, where)
        check_values(kwargs, self.rules, where)
        pk = kwargs.get("policy_kwargs") or {}
        if not isinstance(pk, Mapping):
            raise ValueError(f"config {where}policy_kwargs must be an object, got {pk!r}")
        allowed_pk = [k for k in inspect.signature(self.policy_class().__init__).parameters
                      if k not in ("self", *self.policy_set_by_algo)]
        unknown_keys(list(pk), allowed_pk, f"{where}policy_kwargs.")

    #: the config key that sizes the algorithm's buffer, and what the buffer is
    buffer_key = ""
    buffer_text = ""

    def buffer_floats(self, kwargs: Mapping[str, Any], slots: int, obs_dim: int,
                      act_dim: int) -> int:
        """float32 entries of the buffer SB3 allocates for ``kwargs`` on ``slots`` envs."""
        raise NotImplementedError

    def optimizer_state(self, model: Any) -> dict[str, Any]:
        raise NotImplementedError

    def training_meta(self, model: Any) -> dict[str, Any]:
        """JSON fields of a training state beyond the weights."""
        return {"n_updates": int(model._n_updates)}

    def restore(self, model: Any, optimizer: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        """Load a training state's optimiser state and JSON fields into ``model``."""
        model._n_updates = int(meta.get("n_updates", 0))

    def iteration_steps(self, model: Any) -> int:
        """Agent-steps of one training iteration (``learn`` stops on a multiple of it)."""
        raise NotImplementedError

    def iteration_text(self, model: Any) -> str:
        raise NotImplementedError

    def on_resume(self, model: Any, start: int) -> str | None:
        """Adjust a model resumed at ``start`` steps; returns a line to log, if any."""
        return None


class PPOAlgorithm(Algorithm):
    name = "ppo"
    rules = {"learning_rate": positive(), "n_steps": integer(1), "batch_size": integer(2),
             "n_epochs": integer(1), "gamma": unit(), "gae_lambda": unit(lo_open=False),
             "clip_range": positive(), "ent_coef": non_negative(), "vf_coef": non_negative(),
             "max_grad_norm": positive(), "target_kl": optional(positive())}

    buffer_key = "n_steps"
    buffer_text = "rollout buffer (n_steps x slots x (observation + action + 6))"

    def buffer_floats(self, kwargs: Mapping[str, Any], slots: int, obs_dim: int,
                      act_dim: int) -> int:
        # SB3 RolloutBuffer: observations, actions, and rewards, returns, episode starts,
        # values, log-probabilities, advantages
        return int(kwargs.get("n_steps", 2048)) * slots * (obs_dim + act_dim + 6)

    def model_class(self) -> Any:
        from stable_baselines3 import PPO

        return PPO

    def policy_class(self) -> Any:
        from stable_baselines3.common.policies import ActorCriticPolicy

        return ActorCriticPolicy

    def optimizer_state(self, model: Any) -> dict[str, Any]:
        return dict(model.policy.optimizer.state_dict())

    def restore(self, model: Any, optimizer: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        model.policy.optimizer.load_state_dict(dict(optimizer))
        super().restore(model, optimizer, meta)

    def iteration_steps(self, model: Any) -> int:
        return int(model.n_steps * model.env.num_envs)

    def iteration_text(self, model: Any) -> str:
        return (f"whole rollouts of n_steps {model.n_steps} x {model.env.num_envs} slots = "
                f"{self.iteration_steps(model):,} agent-steps")


class SACAlgorithm(Algorithm):
    name = "sac"
    not_configurable = ("action_noise", "replay_buffer_class", "replay_buffer_kwargs")
    rules = {"learning_rate": positive(), "buffer_size": integer(1),
             "learning_starts": integer(0), "batch_size": integer(1), "tau": unit(),
             "gamma": unit(), "train_freq": integer(1),
             "gradient_steps": (lambda v: _int(v) and (v >= 1 or v == -1),
                                "an integer >= 1, or -1 (one per agent-step collected)"),
             "n_steps": integer(1),
             "ent_coef": (_ent_coef, "'auto', 'auto_<initial value > 0>' or a number > 0"),
             "target_update_interval": integer(1),
             "target_entropy": (lambda v: v == "auto" or _num(v), "'auto' or a number"),
             "optimize_memory_usage": (lambda v: isinstance(v, bool), "true or false"),
             "use_sde": (lambda v: isinstance(v, bool), "true or false"),
             "sde_sample_freq": integer(-1), "stats_window_size": integer(1)}

    buffer_key = "buffer_size"
    buffer_text = "replay buffer (buffer_size x (2 observations + action + 3))"

    def buffer_floats(self, kwargs: Mapping[str, Any], slots: int, obs_dim: int,
                      act_dim: int) -> int:
        # SB3 ReplayBuffer: buffer_size // slots rows of slots transitions, each holding
        # the observation, the next one, the action, the reward, done and timeout
        rows = max(int(kwargs.get("buffer_size", 1_000_000)) // slots, 1)
        return rows * slots * (2 * obs_dim + act_dim + 3)

    def model_class(self) -> Any:
        from stable_baselines3 import SAC

        return SAC

    def policy_class(self) -> Any:
        from stable_baselines3.sac.policies import SACPolicy

        return SACPolicy

    def optimizer_state(self, model: Any) -> dict[str, Any]:
        out = {"actor": model.actor.optimizer.state_dict(),
               "critic": model.critic.optimizer.state_dict()}
        if model.ent_coef_optimizer is not None:
            out["ent_coef"] = model.ent_coef_optimizer.state_dict()
        return out

    def training_meta(self, model: Any) -> dict[str, Any]:
        meta = super().training_meta(model)
        if model.ent_coef_optimizer is not None:  # float32 -> float is exact, and back
            meta["log_ent_coef"] = float(model.log_ent_coef.detach().cpu().item())
        return meta

    def restore(self, model: Any, optimizer: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        import torch

        learned = model.ent_coef_optimizer is not None
        needed = ["actor", "critic", *(["ent_coef"] if learned else [])]
        missing = [k for k in needed if k not in optimizer]
        if missing or (learned and not isinstance(meta.get("log_ent_coef"), int | float)):
            raise ValueError(f"the SAC training state lacks {missing or ['log_ent_coef']} "
                             "(ent_coef 'auto' needs its learned coefficient and optimiser)")
        model.actor.optimizer.load_state_dict(dict(optimizer["actor"]))
        model.critic.optimizer.load_state_dict(dict(optimizer["critic"]))
        if learned:
            model.ent_coef_optimizer.load_state_dict(dict(optimizer["ent_coef"]))
            with torch.no_grad():
                model.log_ent_coef.fill_(float(meta["log_ent_coef"]))
        super().restore(model, optimizer, meta)

    def iteration_steps(self, model: Any) -> int:
        return int(model.train_freq.frequency * model.env.num_envs)

    def iteration_text(self, model: Any) -> str:
        return (f"whole iterations of train_freq {model.train_freq.frequency} x "
                f"{model.env.num_envs} slots = {self.iteration_steps(model):,} agent-steps")

    def on_resume(self, model: Any, start: int) -> str:
        fresh = int(model.learning_starts)
        model.learning_starts = start + fresh
        return (f"coordpf train: the replay buffer is not stored; collecting {fresh:,} "
                "agent-steps with the restored policy before the next update")


#: ``coordpf train NAME``: the SB3 algorithms
ALGORITHMS: dict[str, Algorithm] = {"ppo": PPOAlgorithm(), "sac": SACAlgorithm()}


def get_algorithm(name: Any) -> Algorithm:
    """The algorithm called ``name`` (ValueError naming the allowed ones)."""
    if not isinstance(name, str) or name not in ALGORITHMS:
        raise ValueError(f"config algorithm must be one of {sorted(ALGORITHMS)}, got {name!r}")
    return ALGORITHMS[name]


def algorithm_of(model: Any) -> Algorithm:
    """The algorithm of a live SB3 model."""
    for algo in ALGORITHMS.values():
        if isinstance(model, algo.model_class()):
            return algo
    raise ValueError(f"coordpf run folders hold PPO or SAC models, got {type(model).__name__}")


def unknown_keys(given: list[str], allowed: list[str], where: str) -> None:
    """Raise ValueError for the first key not in ``allowed`` (with a close match, if any)."""
    import difflib

    for key in given:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown config key {where + key!r}{hint}; allowed: "
                             f"{sorted(allowed)}")
