"""The action rule of every view: what an action is, its scale, the checks naming what is wrong.

An action is a normalised command (u_0, u_1) in [-1, 1]^2 per vehicle: the compiled
step clips it, counts the clipped components, passes it through the S8c actuator and
scales it to the physical command by :func:`input_scale` (S1: acceleration [m/s^2]
and yaw rate [rad/s], by ``Scenario.limits``; S9: force [N] and torque [N m], by the
model's input bounds). Physical commands appear only at the edges: a controller that
computes them turns them into actions with :func:`normalised_action`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from coordpf_env.validate import check_finite, show
from coordpf_env.vehicles import Kinematic

if TYPE_CHECKING:
    from coordpf_env.scenario import Scenario

ACTION_DIM = 2  # (normalised acceleration, normalised yaw rate)


def input_scale(scenario: Scenario) -> tuple[float, float]:
    """Physical magnitude of the two normalised action components: (a_max [m/s^2], r_max
    [rad/s]) for the kinematic model (S1), the model's (force_max [N], torque_max [N m])
    for a dynamic one (S9)."""
    if isinstance(scenario.vehicle, Kinematic):
        return scenario.limits.a_max, scenario.limits.r_max
    return scenario.vehicle.input_bounds()


def normalised_action(c0: ArrayLike, c1: ArrayLike, scale: tuple[float, float]) -> np.ndarray:
    """Physical commands (c0, c1) (S1: a, r; S9: F, N) -> actions (..., 2) float32 in
    [-1, 1]: each divided by its ``scale`` (:func:`input_scale`), then clipped."""
    act = np.stack([np.divide(c0, scale[0]), np.divide(c1, scale[1])], axis=-1)
    return np.clip(act, -1.0, 1.0).astype(np.float32)


def from_command(accel: Any, yaw_rate: Any, scenario: Scenario) -> np.ndarray:
    """A view's ``action_from_command``: the physical commands of ``scenario``'s vehicle,
    each finite (a ValueError naming it otherwise), as normalised actions (clipped)."""
    accel = check_finite("action_from_command accel", accel)
    yaw_rate = check_finite("action_from_command yaw_rate", yaw_rate)
    return normalised_action(accel, yaw_rate, input_scale(scenario))


def _holds_bool(value: Any) -> bool:
    """Whether a (nested) list/tuple holds a bool (np.asarray would turn it into 0/1)."""
    if isinstance(value, bool | np.bool_):
        return True
    return isinstance(value, list | tuple) and any(_holds_bool(v) for v in value)


def check_action(action: Any, who: str, shape: tuple[int, ...] | None = None,
                 finite: bool = True) -> np.ndarray:
    """The one action rule of every view; returns the action as an array.

    An action is a real numeric array (Python/numpy ints or floats; bools are refused:
    a True/False is no normalised command) of the view's ``shape`` (default: any shape
    whose last axis is 2), finite unless ``finite=False`` (a batched view checks
    finiteness by :func:`check_finite_rows`, naming the row). ``who`` is the subject of
    the message, e.g. ``"action for vehicle_1"``.

    Raises:
        ValueError: naming ``who``, what was given and what is allowed.
    """
    what = (f"a real numeric array of shape {shape}" if shape is not None
            else f"a real numeric array of shape (..., {ACTION_DIM})")
    what += " (normalised acceleration, yaw rate)"
    if _holds_bool(action):
        raise ValueError(f"{who} must be {what}; bool values are refused, "
                         f"got {show(action)}")
    try:
        arr = np.asarray(action)
    except (ValueError, TypeError):  # ragged nesting
        raise ValueError(f"{who} must be {what}, got {show(action)}") from None
    if arr.dtype.kind == "b":
        raise ValueError(f"{who} must be {what}; bool arrays are refused, got {show(arr)}")
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{who} must be {what}, got {show(action)} (dtype {arr.dtype})")
    if (arr.shape != shape) if shape is not None else (arr.shape[-1:] != (ACTION_DIM,)):
        raise ValueError(f"{who} must be {what}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{who} must be finite, got {show(arr)}")
    return arr


def check_finite_rows(actions: np.ndarray, who: Callable[[tuple[int, ...]], str],
                      live: np.ndarray | None = None) -> None:
    """ValueError (:func:`check_action`'s) naming the first row of ``actions`` (..., 2)
    with a non-finite entry, among the rows where ``live`` (the batch shape; None: all).

    ``who(index)`` names the row at ``index`` (e.g. its sub-env and vehicle).
    """
    finite = np.isfinite(actions)
    if finite.all():  # the common case, without a reduction along the short last axis
        return
    rows = finite.all(axis=-1)
    if live is not None:
        rows |= ~live
    if not rows.all():
        index = tuple(int(v[0]) for v in np.nonzero(~rows))
        check_action(actions[index], who(index))
