"""Policies by name: the reference controller, the floors, and trained PPO/SAC runs.

:func:`load_policy` turns a policy spec into an object with the one policy interface
(:class:`coordpf_env.policy.Policy`: ``predict(obs (n, D)) -> (actions (n, 2), state)``).
Every command that takes a policy (``coordpf eval``, ``coordpf bench``) resolves it
here, so they accept the same names:

- ``"lyapunov"``: the paper's controller (SPEC S5) with the scenario's limits;
  ``"lyapunov:gamma=0.1,k2=2"`` overrides :class:`~baselines.lyapunov.LyapunovGains`.
- ``"ilos"``: integral line-of-sight steering with the same speed law and coordination
  (:mod:`baselines.ilos`; recurrent: its integrators are the policy state), with the
  scenario's control period and limits; ``"ilos:delta=5,sigma=0.3"`` overrides
  :class:`~baselines.ilos.ILOSGains`.
- ``"lyapunov@FILE"``, ``"ilos@FILE"``: the gains of a tuned spec file written by
  ``coordpf tune`` (:mod:`baselines.tuned`); ``"lyapunov@DIR"`` takes the scenario's own
  file of a directory of them, ``"lyapunov@tuned"`` the shipped ones.
- ``"mpc"``: nonlinear model predictive control (:mod:`baselines.mpc`, the ``[mpc]``
  extra), ``"mpc:current=blind,horizon=3"`` overrides its
  :class:`~baselines.mpc.MPCSettings`; it reads the simulator state beside the
  observation (``attach``), which ``coordpf eval`` and ``coordpf bench`` provide.
- ``"zero"``: zero commands; ``"random"`` (``"random:seed=3"``): uniform actions.
- ``"ppo"``: the shipped policy :data:`PRETRAINED` (v0); the shipped v1 policies of
  :data:`SHIPPED` by name (``"residual_ppo_v1"``: residual PPO on the reference law
  (training recipe v1); ``"residual_ppo_v1_conditions"``: the same under the S8 current, noise and
  lag presets; ``"residual_ppo_v1_link"``: on the lossy-link layout, ``paper_lossy`` and
  ``paper_harsh``; ``"residual_ppo_v1_auv"``: on backstepping for ``paper_auv`` in a
  0.2 m/s cross current, recurrent through its integral feature; ``"ppo_v1"``: plain
  PPO from scratch on task v1, ``paper``, acting every 0.25 s; ``"mappo_v1"``: MAPPO
  (TorchRL, a centralised critic in training; :mod:`agents.torchrl_train`) on the same
  task; ``"mappo_v1_current"``: MAPPO with the integral feature (``memory.integral``,
  recurrent) on task v1 under ``paper_current``'s cross current; each folder's README
  gives its training command and held-out numbers).
- a run folder written by ``coordpf train ppo``, ``sac``, ``ippo`` or ``mappo``, or one of
  its states (``best/``, ``model/``, ``checkpoints/step_<n>/``): a
  :class:`TrainedPolicy`. In a run folder the best state by evaluation formation
  error (``best/``) is used when present, else the final ``model/``. States are data
  files (:mod:`agents.run_folder`), loaded without unpickling anything. A residual
  run (``state.json``'s ``residual``, :mod:`agents.residual`) is loaded with its
  reference controller built for the scenario, and acts with the composed action.
- a legacy SB3 run folder or model ``.zip`` (with ``*_vecnormalize.pkl`` beside it):
  loading it unpickles code stored in the files, so it needs ``trust=True``
  (``--trust``); convert it once with ``python -m agents.convert_legacy``.
- a run folder written by ``coordpf train rllib`` (it holds ``rllib_run.json``): an
  :class:`agents.rllib_policy.RLlibPolicy` (needs the ``[ray]`` extra).

A :class:`TrainedPolicy` sees raw observations, exactly like the reference controller:
it normalises them with the saved statistics (observations only, never updated) and
calls the SB3 policy deterministically.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path as FsPath
from typing import Any, TypeVar

import numpy as np

from agents.residual import INTEGRATED, Residual, integral_binding, integrate
from agents.run_folder import (
    BEST_DIR,
    MODEL_DIR,
    STATE_FILE,
    NormalizerStats,
    RunFolderError,
    is_legacy,
    is_state,
    read_state,
    run_config,
)
from coordpf_env.observation import MINIMAL_DIM, observation_names
from coordpf_env.policy import Policy, RandomPolicy, ZeroPolicy
from coordpf_env.reward_v1 import as_task_v1
from coordpf_env.scenario import Scenario, get_scenario
from coordpf_env.validate import check_seed, fail

_G = TypeVar("_G")

#: The shipped PPO policy (``"ppo"``).
PRETRAINED = FsPath(__file__).resolve().parent / "pretrained" / "ppo_v0"
#: every shipped policy: name -> its folder under agents/pretrained/
SHIPPED: dict[str, FsPath] = {
    "ppo": PRETRAINED,
    "residual_ppo_v1": PRETRAINED.parent / "residual_ppo_v1",
    "residual_ppo_v1_conditions": PRETRAINED.parent / "residual_ppo_v1_conditions",
    "residual_ppo_v1_link": PRETRAINED.parent / "residual_ppo_v1_link",
    "residual_ppo_v1_auv": PRETRAINED.parent / "residual_ppo_v1_auv",
    "ppo_v1": PRETRAINED.parent / "ppo_v1",
    "mappo_v1": PRETRAINED.parent / "mappo_v1",
    "mappo_v1_current": PRETRAINED.parent / "mappo_v1_current",
}
#: legacy file names (SB3 pickles, loaded only with trust)
LEGACY_MODEL_FILE = "model.zip"
LEGACY_BEST_FILE = "best_model.zip"
NAMED = ("lyapunov", "ilos", "mpc", "zero", "random", "ppo")
TRUST_HINT = ("loading it unpickles objects stored in its files, which can run arbitrary code: "
              "pass --trust only for files you made or trust, or convert them once with "
              "'python -m agents.convert_legacy SRC DST --trust'")


def resolve_spec(spec: str) -> str:
    """A shipped policy's name (:data:`SHIPPED`) -> its folder; other specs unchanged."""
    return str(SHIPPED[spec]) if spec in SHIPPED else spec


def needs_rl(spec: str) -> bool:
    """Whether a spec names a trained policy (needing an extra to load)."""
    return spec in SHIPPED or spec.partition(":")[0].partition("@")[0] not in NAMED


def needed_modules(spec: str) -> tuple[str, ...]:
    """The packages loading ``spec`` imports: none for a named controller (or a path that
    does not exist), ray and torch for a ``coordpf train rllib`` run folder (the ``[ray]``
    extra), torch and stable-baselines3 for every other trained policy (``[rl]``)."""
    from agents.rllib_policy import is_rllib_run

    if not needs_rl(spec):
        return ()
    if spec not in SHIPPED and not FsPath(spec).exists():
        return ()  # loading says "no such file or directory", not "install torch"
    if spec not in SHIPPED and is_rllib_run(spec):
        return ("ray", "torch")
    return ("torch", "stable_baselines3")


def vecnormalize_file(model_path: FsPath) -> FsPath:
    """The legacy VecNormalize pickle saved beside a legacy model ``.zip``.

    ``X.zip`` -> ``X_vecnormalize.pkl``; SB3 checkpoints ``P_<n>_steps.zip`` ->
    ``P_vecnormalize_<n>_steps.pkl`` (``CheckpointCallback``'s naming).
    """
    stem = model_path.stem
    if stem.endswith("_steps"):
        prefix, _, rest = stem[: -len("_steps")].rpartition("_")
        if prefix and rest.isdigit():
            return model_path.with_name(f"{prefix}_vecnormalize_{rest}_steps.pkl")
    return model_path.with_name(stem + "_vecnormalize.pkl")


class TrainedPolicy:
    """A trained SB3 PPO or SAC policy behind the policy interface, fed raw observations.

    Args:
        model: the SB3 policy (``ActorCriticPolicy``, ``SACPolicy``) or model; anything
            with ``predict`` and the per-agent ``observation_space``.
        obs_normalizer: the saved statistics (:class:`NormalizerStats`, or a live
            ``VecNormalize`` in training), or None when the run did not normalise.
        source: where it was loaded from (for messages).
        num_timesteps: training steps behind the weights, when known.
        layout: the names of the observation columns it was trained on, when known.
        task_version: the task it was trained on: "v1" (task v1's control period,
            :mod:`coordpf_env.reward_v1`) or "v0"; it acts in scenarios posed the same way
            (:func:`acting_scenario`).
        residual: for a residual run, its spec bound to the scenario's reference
            (:class:`agents.residual.Residual`): the action is then the composition.
            With the integral feature the policy is recurrent: its state is the rows'
            integrals (n, 3), zeroed where ``episode_start`` is True (SB3's convention,
            as :func:`coordpf_env.episode.run_episodes` passes it), appended to the
            observation the network reads, and advanced by
            :func:`agents.residual.integrate` exactly as in training.
        memory: for a run without a reference trained with the integral feature
            (``memory.integral``, :class:`agents.vec_env.IntegralVecEnv`): the observation
            layout (names) and control period [s] of the scenario it acts in; the policy
            is then recurrent in the same way (its state the rows' integrals).
    """

    def __init__(self, model: Any, obs_normalizer: Any = None, source: str = "",
                 num_timesteps: int | None = None, residual: Residual | None = None,
                 layout: tuple[str, ...] | None = None, task_version: str = "v0",
                 memory: tuple[tuple[str, ...], float] | None = None) -> None:
        self.model = model
        self.task_version = task_version
        #: the observation columns the policy reads, by name (None: unknown, width only)
        self.layout = layout
        self.obs_normalizer = obs_normalizer  # normalize_obs never updates its statistics
        self.source = source
        self.num_timesteps = num_timesteps
        self.residual = residual
        #: a run without a reference trained with the integral feature (``memory.integral``):
        #: the observation layout its integrals read and the control period they advance by
        self.memory = memory
        #: columns the integral feature appends to the network's input (0: none)
        self.n_integral = (residual.spec.n_integral if residual is not None
                           else len(INTEGRATED) if memory is not None else 0)
        #: the raw observation width the policy reads (the network reads n_integral more)
        self.net_dim = int(model.observation_space.shape[0])
        self.obs_dim = self.net_dim - self.n_integral
        #: whether the policy was trained on the minimal observation (D = 4)
        self.minimal_obs = self.obs_dim == MINIMAL_DIM

    def describe(self) -> str:
        """``loaded FILE (N training steps)``: which model a command evaluates."""
        steps = "unknown" if self.num_timesteps is None else f"{self.num_timesteps:,}"
        norm = "with" if self.obs_normalizer is not None else "without"
        extra = "" if self.residual is None else f", {self.residual.spec.describe()}"
        if self.memory is not None:
            extra += ", integral feature (recurrent)"
        if self.task_version == "v1":
            extra += ", task v1: acts at its control period"
        return (f"loaded {self.source} ({steps} training steps, {norm} observation "
                f"normalisation{extra})")

    def normalise(self, observation: np.ndarray) -> np.ndarray:
        """Observations as the network saw them in training (float32)."""
        obs = np.asarray(observation, dtype=np.float32)
        if self.obs_normalizer is None or not self.obs_normalizer.norm_obs:
            return obs
        return np.asarray(self.obs_normalizer.normalize_obs(obs))

    def learned(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """The network's own actions (n, 2) in [-1, 1] (for a residual run: the correction)
        for the network's input (n, net_dim) (with the integral feature: the raw
        observation and the integrals)."""
        obs = np.asarray(observation)
        if obs.shape[-1] != self.net_dim:
            raise ValueError(f"trained policy {self.source!r} expects observations with last "
                             f"dimension {self.net_dim}, got shape {obs.shape}")
        action, state = self.model.predict(self.normalise(obs), state=state,
                                           episode_start=episode_start,
                                           deterministic=deterministic)
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0), state

    def _integral(self, batch: int, state: Any, episode_start: Any) -> np.ndarray:
        """The rows' integrals from the recurrent state (None: zeros), episode starts zeroed."""
        shape = (batch, self.n_integral)
        if state is None:
            integral = np.zeros(shape)
        else:
            integral = np.asarray(state, dtype=np.float64)
            if integral.shape != shape or not np.isfinite(integral).all():
                raise fail(f"trained policy {self.source!r} state", state,
                           f"must be None or a finite array of shape {shape} (the integral "
                           "feature of each observation row)")
        if episode_start is not None:
            start = np.asarray(episode_start)
            if start.shape != (batch,) or start.dtype != np.bool_:
                raise fail(f"trained policy {self.source!r} episode_start", episode_start,
                           f"must be None or a bool array of shape ({batch},)")
            integral = np.where(start[:, None], 0.0, integral)
        return integral

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Normalised actions (n, 2) in [-1, 1] for raw observations (n, D), and the
        state (the integral feature's integrals, else the model's own state)."""
        if self.n_integral == 0:
            if self.residual is None:
                return self.learned(observation, state, episode_start, deterministic)
            obs = np.asarray(observation)
            action, state = self.learned(obs, state, episode_start, deterministic)
            return self.residual.apply(obs, action), state
        obs = np.asarray(observation)
        if obs.ndim != 2 or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"trained policy {self.source!r} expects observations of shape "
                             f"(n, {self.obs_dim}), got {obs.shape}")
        integral = self._integral(obs.shape[0], state, episode_start)
        net_obs = np.concatenate([obs, integral.astype(obs.dtype)], axis=-1)
        action, _ = self.learned(net_obs, None, None, deterministic)
        if self.residual is None:  # the integral feature of memory.integral
            assert self.memory is not None
            names, dt = self.memory
            return action, integrate(integral, obs, names, dt)
        return (self.residual.apply(obs, action, integral),
                self.residual.integrate(integral, obs))


def state_of(path: FsPath) -> FsPath | None:
    """The state directory a path means: itself, its ``best/``, else its ``model/``."""
    for p in (path, path / BEST_DIR, path / MODEL_DIR):
        if is_state(p):
            return p
    return None


def load_legacy(path: FsPath, device: str = "cpu") -> tuple[Any, NormalizerStats | None, FsPath]:
    """Unpickle a legacy SB3 run folder or model ``.zip`` (only call it with trust).

    Returns:
        (the PPO model, its normaliser statistics or None, the model file).
    """
    from stable_baselines3 import PPO

    if path.is_dir():
        model_path = path / LEGACY_BEST_FILE
        if not model_path.is_file():
            model_path = path / LEGACY_MODEL_FILE
    else:
        model_path = path
    if not model_path.is_file():
        raise RunFolderError(f"no PPO model in legacy folder {str(path)!r}: expected "
                             f"{LEGACY_BEST_FILE} or {LEGACY_MODEL_FILE}")
    try:
        model = PPO.load(model_path, device=device)
    except Exception as err:  # SB3 raises many types for a damaged zip
        raise RunFolderError(f"legacy model {str(model_path)!r} is not readable "
                             f"({type(err).__name__}: {str(err)[:80]})") from None
    stats = vecnormalize_file(model_path)
    if not stats.is_file():
        raise RunFolderError(f"legacy model {str(model_path)!r} has no normalisation file "
                             f"{stats.name!r} beside it; without it the policy would see "
                             "raw observations")
    try:
        with open(stats, "rb") as fh:
            vn = pickle.load(fh)  # a VecNormalize without its venv
        normalizer = NormalizerStats.from_vecnormalize(vn)
    except Exception as err:  # a damaged pickle raises anything
        raise RunFolderError(f"legacy normalisation file {str(stats)!r} is not readable "
                             f"({type(err).__name__})") from None
    obs_dim = int(np.prod(model.observation_space.shape or (0,)))
    if normalizer.obs_mean.shape != (obs_dim,):
        raise RunFolderError(f"legacy normalisation file {str(stats)!r} has statistics for "
                             f"{normalizer.obs_mean.shape[0] if normalizer.obs_mean.ndim else 0}"
                             f" observation entries; the model has {obs_dim}")
    return model, normalizer, model_path


def load_ppo(path: str | FsPath, device: str = "cpu", trust: bool = False,
             scenario: str | Scenario | None = None) -> TrainedPolicy:
    """A :class:`TrainedPolicy` (PPO or SAC) from a run folder, a state directory or
    (trusted) a legacy one.

    Args:
        path: the run folder or state.
        device: torch device of a legacy model.
        trust: allow unpickling a legacy folder.
        scenario: the scenario the policy will act in; required for a residual run
            (its reference controller is built for it).

    Raises:
        ValueError: no model there, a damaged or mismatched file, a legacy folder
            without ``trust``, or a residual run without ``scenario``.
    """
    p = FsPath(path)
    if not p.exists():
        raise RunFolderError(f"policy path {str(p)!r} does not exist")
    state_dir = state_of(p) if p.is_dir() else None
    if state_dir is not None:
        state = read_state(state_dir)
        spec = state.residual
        try:
            record = run_config(state_dir)
        except RunFolderError:
            record = {}  # evaluating needs only the state; config.json adds checks
        if isinstance(record.get("config"), dict) and "residual" in record["config"] \
                and record["config"]["residual"] != state.meta.get("residual"):
            raise RunFolderError(
                f"{str(state_dir / STATE_FILE)!r}: residual {state.meta.get('residual')!r} "
                f"differs from the run's config.json ({record['config']['residual']!r}); "
                "the state has been edited")
        residual = None
        if spec is not None:
            if scenario is None:
                raise RunFolderError(f"{str(state_dir)!r} is a residual policy "
                                     f"({spec.describe()}): it acts only with its reference, "
                                     "which needs the scenario (load_policy(spec, scenario))")
            residual = Residual(spec, get_scenario(scenario))
        version = trained_task_version(record)
        memory = None
        if (state.meta.get("memory") or {}).get("integral"):
            if scenario is None:
                raise RunFolderError(f"{str(state_dir)!r} integrates its errors at the "
                                     "scenario's control period: loading it needs the "
                                     "scenario (load_policy(spec, scenario))")
            sc = get_scenario(scenario)
            width = len(state.meta["observation_space"]["low"]) - len(INTEGRATED)
            memory = integral_binding(as_task_v1(sc) if version == "v1" else sc,
                                      minimal=width == MINIMAL_DIM)
        return TrainedPolicy(state.build_policy(), state.normalizer, str(state_dir),
                             state.num_timesteps, residual, state_layout(state.meta, record),
                             version, memory)
    if is_legacy(p):
        if not trust:
            raise RunFolderError(f"{str(p)!r} is a legacy SB3 run folder/model (pickles): "
                                 f"{TRUST_HINT}")
        model, normalizer, model_path = load_legacy(p, device)
        return TrainedPolicy(model.policy, normalizer, str(model_path), int(model.num_timesteps))
    raise RunFolderError(f"no PPO model at {str(p)!r}: expected a run folder of coordpf train "
                         f"(with {BEST_DIR}/ or {MODEL_DIR}/), one of its states, or a legacy "
                         "model .zip")


def state_layout(meta: dict[str, Any], record: dict[str, Any]) -> tuple[str, ...] | None:
    """The observation layout (column names) a state's policy reads: its state.json's
    ``observation_names``, else the layout of its run's training config (config.json),
    else None (unknown: only the width can be checked)."""
    if isinstance(meta.get("observation_names"), list):
        return tuple(meta["observation_names"])
    cfg = record.get("config")
    if not isinstance(cfg, dict):
        return None
    from agents.train import layout_of

    try:
        return layout_of({"curriculum": None, "minimal_obs": False, **cfg})
    except (ValueError, KeyError, TypeError):
        return None


def trained_task_version(record: dict[str, Any]) -> str:
    """The task version a run trained on (its config.json record): "v1" when its first
    training scenario has task v1's reward, else "v0"."""
    scenarios = record.get("scenarios") or [{}]
    return "v1" if isinstance(scenarios[0], dict) and scenarios[0].get("reward_v1") else "v0"


def acting_scenario(policy: Any, scenario: Scenario) -> Scenario:
    """The scenario as ``policy`` acts in it: a policy trained on task v1
    (``task_version`` "v1") acts at v1's control period, so a v0 scenario is posed as
    task v1 (:func:`coordpf_env.reward_v1.task_v1`: the same starts and cases, the
    agent acting every 0.25 s); any other policy gets ``scenario`` as it is."""
    return as_task_v1(scenario) if getattr(policy, "task_version", "v0") == "v1" else scenario


def check_layout(policy: Any, spec: str, scenario: Scenario) -> None:
    """Refuse a policy whose observation layout (by name) is not the leading columns of
    ``scenario``'s (full or minimal): equal widths with other columns are refused too."""
    layout = getattr(policy, "layout", None)
    if layout is None:
        return
    for minimal in (False, True):
        names = observation_names(scenario, minimal)
        if names[:len(layout)] == layout:
            return
    names = observation_names(scenario, bool(getattr(policy, "minimal_obs", False)))
    at = next((i for i, (a, b) in enumerate(zip(layout, names, strict=False)) if a != b),
              min(len(layout), len(names)))
    theirs = layout[at] if at < len(layout) else "nothing"
    ours = names[at] if at < len(names) else "nothing"
    raise ValueError(f"trained model {spec!r} reads the observation layout "
                     f"[{', '.join(layout)}]; scenario {scenario.name!r} observes "
                     f"[{', '.join(names)}]: column {at} is {theirs!r} for the model, {ours!r} "
                     "in the scenario")


def _parse_params(text: str, spec: str) -> dict[str, str]:
    """``"a=1,b=2"`` -> ``{"a": "1", "b": "2"}`` (values still text; each is typed by its user)."""
    out: dict[str, str] = {}
    for item in filter(None, text.split(",")):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not key or key in out:
            raise ValueError(f"policy spec {spec!r}: parameters must be distinct name=number "
                             f"pairs separated by commas, got {item!r}")
        out[key] = value
    return out


def _number(spec: str, key: str, text: str) -> float:
    """A parameter's text as a float (the spec's own checks then bound it)."""
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"policy spec {spec!r}: {key} = {text!r}: must be a number") from None


def _seed(spec: str, text: str) -> int:
    """A ``seed=`` parameter: the digits of an integer >= 0 (``1.5``, ``-1``, ``x`` refused)."""
    try:
        seed = check_seed(int(text))
    except ValueError:
        raise fail(f"policy spec {spec!r}: seed", text, "must be an integer >= 0") from None
    assert seed is not None
    return seed


def _gains(spec: str, cls: type[_G], params: dict[str, str]) -> _G:
    """A controller's gains dataclass ``cls`` from a spec's ``name=number`` parameters."""
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(params) - fields)
    if unknown:
        raise ValueError(f"policy spec {spec!r}: unknown {cls.__name__} field(s) "
                         f"{unknown}; allowed: {sorted(fields)}")
    values = {k: _number(spec, k, v) for k, v in params.items()}
    try:
        return cls(**values)
    except ValueError as err:
        raise ValueError(f"policy spec {spec!r}: {err}") from None


def _load_tuned(policy: str, path: str, scenario: Scenario) -> Policy:
    """``POLICY@PATH``: the tuned spec file for ``scenario`` (:mod:`baselines.tuned`), checked
    and loaded as the inline spec of its gains."""
    from baselines.ilos import ILOSGains
    from baselines.lyapunov import LyapunovGains
    from baselines.tuned import gains_of, inline_spec, read_spec, spec_file

    file = spec_file(policy, path, scenario.name)
    doc = read_spec(file, policy)
    cls = LyapunovGains if policy == "lyapunov" else ILOSGains
    gains = gains_of(doc, tuple(f.name for f in dataclasses.fields(cls)), str(file))
    try:
        return load_policy(inline_spec(policy, gains), scenario)
    except ValueError as err:
        raise ValueError(f"tuned spec {str(file)!r}: {err}") from None


def load_policy(spec: str, scenario: str | Scenario = "paper", trust: bool = False) -> Policy:
    """The policy named by ``spec`` for ``scenario`` (see the module docstring).

    Args:
        spec: a policy name (with parameters) or a path.
        scenario: preset name or Scenario (the controller takes its limits).
        trust: allow unpickling a legacy SB3 folder (runs code stored in it).

    Raises:
        ValueError: unknown name, bad parameter, a path that does not exist, or a
            damaged / untrusted model.
    """
    if not isinstance(spec, str) or not spec:
        raise fail("policy spec", spec, "must be a non-empty string")
    sc = get_scenario(scenario)
    from baselines.tuned import split_spec

    tuned = split_spec(spec)
    if tuned is not None:
        return _load_tuned(*tuned, sc)
    name, _, params_text = spec.partition(":")
    if name in NAMED and name != "ppo":
        params = _parse_params(params_text, spec)
        if name == "lyapunov":
            from baselines.lyapunov import LyapunovController, LyapunovGains

            if sc.vehicle.name != "kinematic":  # S9: backstepping on the S5 law
                from baselines.backstepping import BacksteppingController, BacksteppingGains

                # the given S5 gains over the backstepping defaults (gamma = 0.1 there)
                base, given = BacksteppingGains(), _gains(spec, LyapunovGains, params)
                s5 = dataclasses.replace(base.s5, **{k: getattr(given, k) for k in params})
                return BacksteppingController(sc, dataclasses.replace(base, s5=s5))
            return LyapunovController(_gains(spec, LyapunovGains, params), limits=sc.limits,
                                      names=observation_names(sc))
        if name == "ilos":
            from baselines.ilos import ILOSGains, ilos_policy

            return ilos_policy(sc, _gains(spec, ILOSGains, params))
        if name == "mpc":
            from baselines.mpc import mpc_policy

            return mpc_policy(sc, params, spec)
        if name == "zero":
            if params:
                raise ValueError(f"policy spec {spec!r}: 'zero' takes no parameters")
            return ZeroPolicy()
        unknown = sorted(set(params) - {"seed"})
        if unknown:
            raise ValueError(f"policy spec {spec!r}: 'random' takes only seed=..., got {unknown}")
        return RandomPolicy(_seed(spec, params["seed"]) if "seed" in params else 0)
    if name in SHIPPED and spec != name:
        raise ValueError(f"policy spec {spec!r}: {name!r} takes no parameters")
    path = FsPath(resolve_spec(spec))
    if not path.exists():
        raise ValueError(f"policy {spec!r}: no such file or directory (a policy is one of "
                         f"{sorted(set(NAMED) | set(SHIPPED))}, optionally 'lyapunov:gamma=0.1', "
                         "'ilos:delta=5' or 'lyapunov@tuned', or a training run folder)")
    # --- a coordpf train rllib run folder (its marker file): agents.rllib_policy
    from agents.rllib_policy import is_rllib_run, load_rllib

    if path.is_dir() and is_rllib_run(path):
        rllib = load_rllib(path)
        if not rllib.shared and len(rllib.vehicle_modules) != sc.n_vehicles:
            raise ValueError(f"RLlib run {spec!r} has one policy per vehicle of a "
                             f"{len(rllib.vehicle_modules)}-vehicle fleet; scenario "
                             f"{sc.name!r} has {sc.n_vehicles} vehicles")
        return rllib
    # --- end rllib
    policy = load_ppo(path, trust=trust, scenario=sc)
    check_layout(policy, spec, sc)
    full, minimal = (len(observation_names(sc)), len(observation_names(sc, minimal=True)))
    if policy.obs_dim not in (full, minimal):  # the scenario's layout (S8d, S9 extras)
        raise ValueError(f"trained model {spec!r} has observation dimension {policy.obs_dim}; "
                         f"scenario {sc.name!r} observations have {full} (or {minimal} "
                         "minimal)")
    return policy


# --------------------------------------------------------------------------- layouts
class LayoutAdapter:
    """A policy fed the first ``dim`` columns of a longer observation layout.

    The optional fields (S8d ``aoi``) are appended after the base layout, so the
    leading columns are the layout the policy was built for. State and episode starts
    pass through (a recurrent policy keeps its state).
    """

    def __init__(self, policy: Policy, dim: int) -> None:
        self.policy = policy
        self.dim = dim
        self.minimal_obs = bool(getattr(policy, "minimal_obs", False))

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)[..., : self.dim]
        return self.policy.predict(obs, state=state, episode_start=episode_start,
                                   deterministic=deterministic)


def policy_obs_dim(policy: Policy) -> int | None:
    """The observation width a policy reads, when it says (``names`` or ``obs_dim``)."""
    names = getattr(policy, "names", None)
    if names is not None:
        return len(names)
    dim = getattr(policy, "obs_dim", None)
    return int(dim) if dim is not None else None


def fit_layout(policy: Policy, scenario: Scenario) -> Policy:
    """``policy`` as is, or behind a :class:`LayoutAdapter` when it reads fewer columns
    than ``scenario``'s observation layout holds (optional fields come after the base
    layout, so the leading columns are the policy's own)."""
    dim = policy_obs_dim(policy)
    minimal = bool(getattr(policy, "minimal_obs", False))
    width = len(observation_names(scenario, minimal))
    if dim is None or dim >= width:
        return policy
    return LayoutAdapter(policy, dim)


def load_for(spec: str, scenario: Scenario, trust: bool = False) -> Policy:
    """`load_policy` of ``spec`` for ``scenario``; a trained policy
    whose observation layout is that of the scenario without its operating conditions
    (a PPO model trained in the ideal world, without the S8d ``aoi``) is loaded for the
    ideal scenario and fed the leading columns it reads (:func:`fit_layout`)."""
    try:
        return load_policy(spec, scenario, trust=trust)
    except ValueError:
        if scenario.conditions is None:
            raise
        # the same spec against the scenario without conditions (only its layout differs);
        # a spec that is bad for another reason fails again here with its own message
        return load_policy(spec, dataclasses.replace(scenario, conditions=None), trust=trust)
