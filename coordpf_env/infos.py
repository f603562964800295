"""The info dicts of every env view: flat numbers, the same keys at reset and at every step.

Libraries that turn infos into tensors (TorchRL and BenchMARL through it, Gymnasium's
vector info layout, RLlib's connectors) build their specs from the infos of ``reset``
and expect every later step to carry the same keys with values of the same type and
shape. So each view reports the same keys at reset and at every step, each value a
Python float/int (per-agent views) or a fixed-shape numpy array (fleet views):

- ``delta_s`` [m], ``formation_error`` [m] (S7),
- ``clipped_actions`` (action components clipped this step; 0 at reset),
- ``reward_<term>`` for every term of :data:`coordpf_env.reward.TERMS` (the weighted
  terms; they sum to the reward; 0.0 at reset).

With operating conditions (S8) the realised disturbances and link events are added,
per vehicle (:meth:`InfoSchema.conditions`, :data:`CONDITION_INFO_ROWS`): the water
velocity at the vehicle, the errors of its current measurement, the applied (lagged)
command, and the sigma_1 link's age of information, packet arrivals and losses.

The schema is the task's (:class:`InfoSchema`, ``FleetTask.infos``): every key's
per-vehicle values (W, N) in one place, from which each view takes its infos, per
agent (:func:`vehicle_infos`) or per fleet (:func:`fleet_infos`, with the reward terms
averaged and the clipped counts summed over the vehicles).

``info_detail=True`` (a constructor flag of every view) adds the nested
``reward_terms`` dict (term name -> the same values), at reset too; it is off by
default because a nested dict is what those libraries cannot tensorise.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from coordpf_env.arraytypes import BoolArray, FloatArray
from coordpf_env.core import FleetCore, FleetState, Frame, X, Y
from coordpf_env.reward import TERMS

if TYPE_CHECKING:
    from coordpf_env.task import StepResult

#: reward term -> its flat info key
REWARD_INFO_KEYS: dict[str, str] = {t: f"reward_{t}" for t in TERMS}
#: the nested reward dict that ``info_detail=True`` adds
DETAIL_KEY = "reward_terms"
#: the keys of the frame's quantities (a restarted world reports its new episode's)
FRAME_KEYS = ("delta_s", "formation_error")


def is_term_key(key: str) -> bool:
    """Whether an info key is a reward term's ``reward_<term>`` (v0's or task v1's)."""
    return key.startswith("reward_") and key != DETAIL_KEY


def nested_terms(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The ``reward_terms`` dict (term name -> value) of an info dict's ``reward_<term>`` keys."""
    return {key[len("reward_"):]: value for key, value in flat.items() if is_term_key(key)}


def add_detail(info: dict[str, Any], detail: bool) -> dict[str, Any]:
    """``info`` with the nested ``reward_terms`` dict added when ``detail`` (in place)."""
    if detail:
        info[DETAIL_KEY] = nested_terms(info)
    return info


#: (key, type per agent, unit, meaning, the condition that adds it) of the S8 infos
CONDITION_INFO_ROWS: tuple[tuple[str, str, str, str, str], ...] = (
    ("current_x", "float", "m/s", "water velocity at the vehicle, x (S8a)", "current"),
    ("current_y", "float", "m/s", "water velocity at the vehicle, y (S8a)", "current"),
    ("sensing_error_x", "float", "m", "error of the measured x (S8b)", "sensing"),
    ("sensing_error_y", "float", "m", "error of the measured y (S8b)", "sensing"),
    ("sensing_error_psi", "float", "rad", "error of the measured heading (S8b)", "sensing"),
    ("sensing_error_v", "float", "m/s", "error of the measured speed (S8b)", "sensing"),
    ("applied_accel", "float", "-", "applied normalised acceleration after lag/rate limit "
     "(S8c)", "actuation"),
    ("applied_yaw_rate", "float", "-", "applied normalised yaw rate (S8c)", "actuation"),
    ("aoi", "float", "s", "age of the held sigma_1 packet (S8d; 0 for the leader)", "link"),
    ("packet_received", "int", "-", "1 if a sigma_1 packet arrived at this step (S8d)", "link"),
    ("packets_lost", "int", "-", "sigma_1 packets lost on this link so far (S8d)", "link"),
)


class InfoSchema:
    """The info columns of a task: every key's per-vehicle values (W, N), the same keys at
    reset and at every step. Every view makes its infos from these columns
    (:meth:`columns`): per agent (:func:`vehicle_infos`) or per fleet
    (:func:`fleet_infos`), for one world or batched over many.

    Args:
        core: the task's core (its scenario's conditions add their keys).
        terms: the reward's terms (default :data:`coordpf_env.reward.TERMS`, reward v0).
    """

    def __init__(self, core: FleetCore, terms: tuple[str, ...] = TERMS) -> None:
        self.core = core
        #: reward term -> its flat info key
        self.reward_keys = {t: f"reward_{t}" for t in terms}
        rc = core.realised
        on = ({"current": rc.current_field is not None, "sensing": rc.sensing is not None,
               "actuation": rc.actuation is not None, "link": rc.link is not None}
              if rc is not None else {})
        #: the S8 keys of the scenario (none in the ideal world)
        self.condition_keys = tuple(row[0] for row in CONDITION_INFO_ROWS if on.get(row[4]))
        #: every key, in order
        self.keys = (*FRAME_KEYS, "clipped_actions", *self.reward_keys.values(),
                     *self.condition_keys)

    def columns(self, state: FleetState, frame: Frame, res: StepResult | None = None,
                live: BoolArray | None = None) -> dict[str, np.ndarray]:
        """key -> (W, N) values at ``state`` (``frame`` its frame), after the step ``res``:
        zero reward terms and counts at a reset (``res`` None) and in the worlds that
        are not ``live`` (W,) (restarting ones)."""
        shape = state.q.shape[1:]
        out: dict[str, np.ndarray] = {"delta_s": frame.obs.delta_s,
                                      "formation_error": frame.formation_error}
        if res is None:
            out["clipped_actions"] = np.zeros(shape, dtype=np.int64)
            out.update({key: np.zeros(shape) for key in self.reward_keys.values()})
        elif live is None:
            out["clipped_actions"] = res.clipped
            out.update({key: res.terms[t] for t, key in self.reward_keys.items()})
        else:
            mask = live[:, None]
            out["clipped_actions"] = np.where(mask, res.clipped, 0)
            out.update({key: np.where(mask, res.terms[t], 0.0)
                        for t, key in self.reward_keys.items()})
        out.update(self.conditions(state))
        return out

    def conditions(self, state: FleetState) -> dict[str, np.ndarray]:
        """The realised conditions at ``state``, per world and vehicle: key -> (W, N) array
        (float64; int64 for the counts). Empty in the ideal world."""
        rc = self.core.realised
        if rc is None:
            return {}
        aux, out = state.aux, {}
        shape = state.q.shape[1:]
        if rc.current_field is not None:
            wx, wy = rc.current(aux, state.q[X], state.q[Y])
            out["current_x"] = np.broadcast_to(wx, shape).astype(np.float64)
            out["current_y"] = np.broadcast_to(wy, shape).astype(np.float64)
        m = rc.measurement_noise(aux, state.steps)
        if m is not None:
            out.update(sensing_error_x=m.x, sensing_error_y=m.y, sensing_error_psi=m.psi,
                       sensing_error_v=m.v)
        if rc.actuation is not None:
            out["applied_accel"] = aux["applied"][..., 0].copy()
            out["applied_yaw_rate"] = aux["applied"][..., 1].copy()
        if rc.link is not None:
            _, aoi = rc.received(aux, state.t)
            aoi[:, 0] = 0.0
            out["aoi"] = aoi
            out["packet_received"] = aux["received"].astype(np.int64)
            out["packets_lost"] = aux["lost"].copy()
        return out


def vehicle_infos(columns: Mapping[str, np.ndarray], vehicle: int) -> dict[str, np.ndarray]:
    """One vehicle's infos, batched over the worlds: key -> (W,) (a copy)."""
    return {key: value[:, vehicle].copy() for key, value in columns.items()}


def fleet_infos(columns: Mapping[str, np.ndarray], rewards: FloatArray
                ) -> dict[str, np.ndarray]:
    """A fleet's infos, batched over the worlds: the per-vehicle quantities (W, N) as they
    are (``delta_s``, ``formation_error``, the conditions), ``agent_rewards`` (W, N)
    = ``rewards``, and per world (W,) the clipped components summed and each reward
    term averaged over the vehicles (as the fleet's reward is the mean)."""
    out: dict[str, np.ndarray] = {key: np.array(columns[key]) for key in FRAME_KEYS}
    out["agent_rewards"] = rewards
    out["clipped_actions"] = columns["clipped_actions"].sum(axis=1)
    out.update({key: np.mean(value, axis=1) for key, value in columns.items()
                if is_term_key(key)})
    out.update({key: value.copy() for key, value in columns.items()
                if key not in out and not is_term_key(key) and key != "clipped_actions"})
    return out


def vector_layout(flat: dict[str, Any], num_envs: int, detail: bool) -> dict[str, Any]:
    """Gymnasium's vector info layout of batched ``flat`` infos: every sub-env reports every key.

    ``infos[key]`` batched, ``infos['_' + key]`` the mask (all true); ``detail`` adds
    the nested ``reward_terms`` dict in the same layout.
    """
    infos: dict[str, Any] = {}
    items = list(flat.items())
    if detail:
        items.append((DETAIL_KEY, vector_layout(nested_terms(flat), num_envs, False)))
    for key, values in items:
        infos[key] = values
        infos["_" + key] = np.ones(num_envs, dtype=bool)
    return infos


#: (key, type per agent, unit, meaning) of the ParallelEnv's per-agent infos
_INFO_ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("delta_s", "float", "m", "coordination error (S4; 0 for the leader)"),
    ("formation_error", "float", "m", "geometric formation error (S7)"),
    ("clipped_actions", "int", "-", "action components outside [-1, 1] this step (0 at reset)"),
    ("clipped_actions_total", "int", "-", "the same, summed over the episode"),
    *((key, "float", "-", f"weighted reward term `{t}` (0.0 at reset)")
      for t, key in REWARD_INFO_KEYS.items()),
)
#: every key of the ParallelEnv's per-agent infos, at reset and at every step
INFO_KEYS: tuple[str, ...] = tuple(row[0] for row in _INFO_ROWS)


def info_table() -> str:
    """Markdown table of the ParallelEnv's per-agent info keys (the same at reset and step)."""
    rows = ["| key | type | unit | meaning |", "|---|---|---|---|"]
    rows += [f"| `{k}` | {typ} | {unit} | {meaning} |" for k, typ, unit, meaning in _INFO_ROWS]
    rows += [f"| `{k}` | {typ} | {unit} | {meaning}; only with `Scenario.conditions.{on}` |"
             for k, typ, unit, meaning, on in CONDITION_INFO_ROWS]
    return "\n".join(rows)
