"""The per-agent observation layout: one definition of its fields, units and meanings.

:class:`Obs` is the layout. Each field's annotation carries its unit and meaning
(:class:`ObsField`), and everything else is derived from it: the field order
(:data:`OBS_NAMES`), the dimension (:data:`OBS_DIM`), the docs tables
(:data:`OBS_FIELDS`), the rows of the compiled evaluation, which produces every
observation (:func:`coordpf_env.step_kernel.evaluate`, clipped to the scenario's
bounds). The full observation carries every quantity the reference controller (SPEC
S5) needs, so that it acts on observations alone; the first four entries are the
paper's error space and form the ``minimal`` observation. :func:`unpack` names the
fields of observation arrays (what the controllers read); :func:`pack` stacks named
fields into an array.

Optional fields (:data:`OPTIONAL_NAMES`, default None in :class:`Obs`) are appended
after the base layout (full or minimal) when a scenario needs them
(:func:`observation_extras`): ``aoi``, the age of the leader's datum, when sigma_1
travels over a link (S8d); ``r``, ``sway``, ``beta`` for the dynamic vehicle models
(S9). A scenario's layout is :func:`observation_names`.

In graph mode (``Scenario.coordination`` not S4's star: the S10 code path) the layout
ends with K neighbour slots (:data:`NEIGHBOUR_FIELDS`, K the graph's largest in-degree,
:func:`neighbour_slots`): ``nbr<k>_ds``, ``nbr<k>_age``, ``nbr<k>_w`` for the k-th
in-neighbour in ascending vehicle index, zero for an empty slot. They are not fields of
:class:`Obs` (their number depends on the graph): :func:`neighbours` reads them.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Annotated, NamedTuple, get_type_hints

import numpy as np

from coordpf_env.arraytypes import FloatArray

if TYPE_CHECKING:
    from coordpf_env.scenario import Scenario


class ObsField(NamedTuple):
    """One entry of the layout: its name, unit and meaning."""

    name: str
    unit: str
    meaning: str


class _Meta(NamedTuple):
    unit: str
    meaning: str


class Obs(NamedTuple):
    """Named view of observation arrays (each field has the batch shape). The layout."""

    s_e: Annotated[FloatArray, _Meta("m", "along-track error in the target's Frenet frame (S2)")]
    y_e: Annotated[FloatArray, _Meta("m", "cross-track error, left-positive (S2)")]
    psi_e: Annotated[FloatArray, _Meta(
        "rad", "heading error, wrapped to (-pi, pi] (S2; auv3dof: of the course psi + beta, S9)")]
    delta_s: Annotated[FloatArray, _Meta(
        "m", "coordination error s_i^d - s_i (S4); 0 for the leader")]
    v: Annotated[FloatArray, _Meta(
        "m/s", "forward speed (auv3dof: the total speed v_t = |(surge, sway)|, S9)")]
    kappa: Annotated[FloatArray, _Meta("1/m", "curvature of the own path at the target")]
    dkappa: Annotated[FloatArray, _Meta("1/m^2", "its derivative along the own path")]
    s_dot: Annotated[FloatArray, _Meta("m/s", "target speed k1 s_e + v cos psi_e (S2)")]
    v_d: Annotated[FloatArray, _Meta("m/s", "speed reference v_i^d (S4; v_1^d(t) for the leader)")]
    v_d_dot: Annotated[FloatArray, _Meta("m/s^2", "its rate dv_i^d/dt (S4 eq. 17)")]
    # optional fields: present in a scenario's layout only when it needs them
    aoi: Annotated[FloatArray | None, _Meta(
        "s", "age of the follower's last sigma_1 packet, t - t_sent (S8d; 0 for the leader; "
        "only with Scenario.conditions.link); over a graph (S10), the age of the oldest "
        "in-neighbour packet (only where an edge's link is not perfect)")] = None
    r: Annotated[FloatArray | None, _Meta(
        "rad/s", "yaw rate (S9; dynamic_unicycle and auv3dof only)")] = None
    sway: Annotated[FloatArray | None, _Meta("m/s", "sway speed (S9; auv3dof only)")] = None
    beta: Annotated[FloatArray | None, _Meta(
        "rad", "sideslip atan2(sway, surge) = psi_W - psi (S9; auv3dof only)")] = None


#: the neighbour slot's fields (S10), ``<k>`` standing for the slot index 0 .. K - 1
NEIGHBOUR_FIELDS: tuple[ObsField, ...] = (
    ObsField("nbr<k>_ds", "m", "coordination error from the k-th in-neighbour j (ascending "
             "j): s_i(eta_hat_j + b_i) - s_i(sigma_i), the Delta s vehicle i would have if it "
             "heard only j, from j's predicted packet (S10; wrapped to a lap like delta_s); "
             "0 for an empty slot"),
    ObsField("nbr<k>_age", "s", "age t - t_sent of the packet held from that neighbour (S8d "
             "per edge, S10); 0 for an empty slot"),
    ObsField("nbr<k>_w", "1", "its normalised weight a_ij / sum_j a_ij (S10); 0 for an "
             "empty slot"),
)
_NEIGHBOUR = re.compile(r"nbr(\d+)_(ds|age|w)")


def _fields() -> tuple[ObsField, ...]:
    hints = get_type_hints(Obs, include_extras=True)
    return tuple(ObsField(name, *hints[name].__metadata__[0]) for name in Obs._fields)


#: Every observation entry, base then optional (derived from :class:`Obs`).
OBS_FIELDS: tuple[ObsField, ...] = _fields()
#: the optional fields, appended after the base layout where a scenario needs them
OPTIONAL_NAMES: tuple[str, ...] = tuple(n for n, d in Obs._field_defaults.items() if d is None)
#: the base (full) layout, in order
OBS_NAMES: tuple[str, ...] = tuple(n for n in Obs._fields if n not in OPTIONAL_NAMES)
OBS_DIM = len(OBS_NAMES)
MINIMAL_DIM = 4  # (s_e, y_e, psi_e, delta_s)
MINIMAL_NAMES = OBS_NAMES[:MINIMAL_DIM]


def observation_extras(scenario: Scenario) -> tuple[str, ...]:
    """The optional fields a scenario's observation carries, in layout order."""
    cond = scenario.conditions
    link = cond.link if cond is not None else None
    extras = []
    coord = scenario.coordination
    if scenario.n_vehicles > 1 and not coord.is_star:  # S10: the edges' links
        if any(lk.period > 0 or lk.latency > 0 or lk.loss > 0
               for *_, lk in coord.edges(scenario.n_vehicles, link)):
            extras.append("aoi")
    elif link is not None and scenario.n_vehicles > 1:
        extras.append("aoi")
    extras.extend(scenario.vehicle.obs_fields)  # S9: r (and sway, beta for the AUV)
    extras.extend(neighbour_names(neighbour_slots(scenario)))  # S10: the neighbour slots
    return tuple(extras)


def neighbour_slots(scenario: Scenario) -> int:
    """K, the number of neighbour slots of a scenario's observation (S10): the graph's
    largest in-degree in graph mode (coordination not S4's star, N > 1), else 0."""
    coord = scenario.coordination
    if coord.is_star or scenario.n_vehicles < 2:
        return 0
    return int((coord.adjacency(scenario.n_vehicles) > 0.0).sum(axis=1).max())


def neighbour_names(k: int) -> tuple[str, ...]:
    """The names of ``k`` neighbour slots, in layout order: nbr0_ds, nbr0_age, nbr0_w,
    nbr1_ds, ..."""
    return tuple(f.name.replace("<k>", str(slot)) for slot in range(k) for f in NEIGHBOUR_FIELDS)


def observation_field(name: str) -> ObsField:
    """The unit and meaning of a layout entry (an :class:`Obs` field or a neighbour slot's)."""
    match = _NEIGHBOUR.fullmatch(name)
    if match is not None:
        f = next(f for f in NEIGHBOUR_FIELDS if f.name.endswith("_" + match.group(2)))
        return ObsField(name, f.unit, f"slot k = {match.group(1)}: {f.meaning}")
    fields = {f.name: f for f in OBS_FIELDS}
    if name not in fields:
        raise ValueError(f"unknown observation field {name!r}; the fields are "
                         f"{[f.name for f in OBS_FIELDS]} and the neighbour slots nbr<k>_ds, "
                         "nbr<k>_age, nbr<k>_w")
    return fields[name]


def observation_names(scenario: Scenario, minimal: bool = False) -> tuple[str, ...]:
    """A scenario's observation layout: the base (full or minimal) fields, then its extras."""
    return (*(MINIMAL_NAMES if minimal else OBS_NAMES), *observation_extras(scenario))


def pack(obs: Obs, names: tuple[str, ...] = OBS_NAMES, dtype: type = np.float64) -> np.ndarray:
    """Stack the named fields into an array of shape (*batch, len(names))."""
    return np.stack([getattr(obs, n) for n in names], axis=-1).astype(dtype, copy=False)


def unpack(array: np.ndarray, names: tuple[str, ...] = OBS_NAMES) -> Obs:
    """Named view of an array of shape (..., len(names)) laid out as ``names``, which
    must hold the full base layout first (``observation_names(scenario)``)."""
    arr = np.asarray(array)
    if arr.shape[-1] != len(names) or names[:OBS_DIM] != OBS_NAMES:
        raise ValueError(
            f"observation must have the full layout {names} (last dimension {len(names)}), "
            f"got shape {arr.shape}; a scenario's layout is observation_names(scenario)")
    cols = np.moveaxis(arr.astype(np.float64, copy=False), -1, 0)
    return Obs(**{n: c for n, c in zip(names, cols, strict=True)
                  if _NEIGHBOUR.fullmatch(n) is None})


class Neighbours(NamedTuple):
    """The neighbour slots of observation arrays (S10), each of shape (..., K)."""

    ds: FloatArray  # [m] coordination error from each in-neighbour
    age: FloatArray  # [s] age of its packet
    w: FloatArray  # normalised weight (0: empty slot)


def neighbours(array: np.ndarray, names: tuple[str, ...]) -> Neighbours:
    """The neighbour slots of an array of shape (..., len(names)) laid out as ``names``
    (``observation_names(scenario)``); K = 0 (empty arrays) outside graph mode."""
    arr = np.asarray(array, dtype=np.float64)
    if arr.shape[-1] != len(names):
        raise ValueError(f"observation must have the layout {names} (last dimension "
                         f"{len(names)}), got shape {arr.shape}")
    index = {n: j for j, n in enumerate(names)}
    k = sum(1 for n in names if n.endswith("_w") and _NEIGHBOUR.fullmatch(n) is not None)
    cols = [[index[f"nbr{slot}_{part}"] for slot in range(k)] for part in ("ds", "age", "w")]
    return Neighbours(*(arr[..., c] for c in cols))
