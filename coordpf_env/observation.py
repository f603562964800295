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
"""

from __future__ import annotations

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
    return tuple(extras)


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
    return Obs(**dict(zip(names, cols, strict=True)))
