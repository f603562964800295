"""Fuzz catalogue: bad and borderline inputs through every public constructor and view.

Importable (not a test file): ``tests/test_fuzz.py`` runs it. Each :class:`Case` is
run and classified by what happens (nothing is assumed about which inputs are bad):

- ``clear error``: a ``ValueError`` whose message names the field/argument (one of
  ``case.names``) and shows the value (one of ``case.markers``);
- ``accepted and fine``: no error, and a short rollout (:data:`ROLLOUT_STEPS` steps of
  the env the object configures) stays finite and inside the spaces, each step within
  :data:`STEP_BUDGET_S` and construction within :data:`BUILD_BUDGET_S`;
- ``bad``: anything else (another exception, an unclear message, a non-finite or
  out-of-space output, a slow step).

``config_cases()`` covers the constructors (Scenario fields, VehicleLimits, the starts,
RewardWeights, every path class, LyapunovGains, the env views' keyword arguments,
policy specs); ``interaction_cases()`` the actions and resets of every view
(ParallelEnv, FleetEnv, SingleVehicleEnv, FleetVectorEnv, CoordPFVecEnv).
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

CLEAR, FINE, BAD = "clear error", "accepted and fine", "bad"
#: the SB3 VecEnv view (CoordPFVecEnv) is covered where stable-baselines3 is installed
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None
ROLLOUT_STEPS = 3
STEP_BUDGET_S = 0.5
BUILD_BUDGET_S = 5.0


class Unfit(Exception):
    """An accepted input whose rollout went wrong (non-finite, outside a space, slow)."""


@dataclass(frozen=True)
class Case:
    """One input: ``run`` builds and exercises it; a clear error names and shows it."""

    label: str
    run: Callable[[], None]
    names: tuple[str, ...]
    markers: tuple[str, ...]


def markers(value: Any) -> tuple[str, ...]:
    """Substrings of which one shows ``value`` in a message.

    A sequence is also shown by its tuple form (configs store tuples) or by the
    entry a message points at (``offsets[1] = nan``).
    """
    out: list[str] = []

    def add(v: Any, depth: int) -> None:
        if isinstance(v, np.ndarray):
            out.append("array(")
        elif isinstance(v, np.generic):
            out.extend([repr(v.item()), repr(v)])
        else:
            text = repr(v)
            out.extend([text, text[:12]])
        if isinstance(v, list | tuple) or (isinstance(v, np.ndarray) and v.ndim > 0) \
                and depth < 2:
            if isinstance(v, list | tuple):
                out.append(repr(tuple(v))[:12])
            for item in list(v)[:8]:
                add(item, depth + 1)

    add(value, 0)
    return tuple(out)


def classify(case: Case) -> tuple[str, str]:
    """(outcome, detail) of running ``case``."""
    try:
        case.run()
    except ValueError as err:
        msg = str(err)
        if any(n in msg for n in case.names) and any(m in msg for m in case.markers):
            return CLEAR, msg
        return BAD, f"unclear ValueError: {msg}"
    except Unfit as err:
        return BAD, str(err)
    except Exception as err:  # noqa: BLE001 - every other exception is a finding
        return BAD, f"{type(err).__name__}: {err}"
    return FINE, ""


# --------------------------------------------------------------------------- rollouts
def _timed(fn: Callable[[], Any], what: str, budget: float) -> Any:
    t = time.perf_counter()
    out = fn()
    took = time.perf_counter() - t
    if took > budget:
        raise Unfit(f"{what} took {took:.2f} s (budget {budget} s)")
    return out


def _ok(space: Any, x: Any, what: str) -> None:
    arr = np.asarray(x)
    if not np.all(np.isfinite(arr)):
        raise Unfit(f"{what} is not finite: {arr}")
    if space is not None and not space.contains(arr.astype(space.dtype)):
        raise Unfit(f"{what} lies outside its space: {arr}")


def _finite(x: Any, what: str) -> None:
    _ok(None, x, what)


def roll_parallel(env: Any, policy: Any = None) -> None:
    """A few steps of a ParallelEnv (random actions, or ``policy``'s)."""
    obs, _ = env.reset(seed=0)
    for a in env.agents:
        env.action_space(a).seed(0)
    for _ in range(ROLLOUT_STEPS):
        for a, o in obs.items():
            _ok(env.observation_space(a), o, f"observation of {a}")
        if not env.agents:
            return
        if policy is None:
            acts = {a: env.action_space(a).sample() for a in env.agents}
        else:
            batch = np.stack([obs[a] for a in env.agents])
            out = np.asarray(policy.predict(batch)[0])
            _ok(None, out, "policy action")
            acts = {a: out[i] for i, a in enumerate(env.agents)}
        obs, rew, *_ = _timed(lambda acts=acts: env.step(acts), "a step", STEP_BUDGET_S)
        _finite(list(rew.values()), "reward")


def roll_gym(env: Any) -> None:
    """A few steps of a single-world Gymnasium env."""
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(ROLLOUT_STEPS):
        _ok(env.observation_space, obs, "observation")
        act = env.action_space.sample()
        obs, rew, term, trunc, _ = _timed(lambda act=act: env.step(act), "a step", STEP_BUDGET_S)
        _finite(rew, "reward")
        if term or trunc:
            return


def roll_vector(env: Any) -> None:
    """A few steps of a Gymnasium vector env."""
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(ROLLOUT_STEPS):
        _ok(env.observation_space, obs, "observation")
        act = env.action_space.sample()
        obs, rew, *_ = _timed(lambda act=act: env.step(act), "a step", STEP_BUDGET_S)
        _finite(rew, "reward")


def roll_sb3(env: Any) -> None:
    """A few steps of the SB3 VecEnv."""
    env.seed(0)
    obs = env.reset()
    env.action_space.seed(0)
    for _ in range(ROLLOUT_STEPS):
        _ok(None, obs, "observation")
        if not all(env.observation_space.contains(o) for o in obs):
            raise Unfit("observation outside its space")
        act = np.stack([env.action_space.sample() for _ in range(env.num_envs)])
        obs, rew, _, _ = _timed(lambda act=act: env.step(act), "a step", STEP_BUDGET_S)
        _finite(rew, "reward")


def exercise(obj: Any) -> None:
    """Roll out the env that ``obj`` (a config object, a policy or an env) configures."""
    from gymnasium import Env
    from gymnasium.vector import VectorEnv

    from baselines.lyapunov import LyapunovController, LyapunovGains
    from coordpf_env.env import CoordPFParallelEnv
    from coordpf_env.paths import Path
    from coordpf_env.policy import Policy
    from coordpf_env.scenario import (
        FixedStart,
        RandomStart,
        RewardWeights,
        Scenario,
        VehicleLimits,
        get_scenario,
    )

    if isinstance(obj, Scenario):
        roll_parallel(_timed(lambda: CoordPFParallelEnv(obj), "env construction",
                             BUILD_BUDGET_S))
    elif isinstance(obj, Path):
        exercise(Scenario(name="fuzz", path=obj, horizon=5.0))
    elif isinstance(obj, VehicleLimits):
        exercise(get_scenario("line", limits=obj))
    elif isinstance(obj, RandomStart):
        exercise(get_scenario("line", start=obj))
    elif isinstance(obj, RewardWeights):
        exercise(get_scenario("line", reward=obj))
    elif isinstance(obj, FixedStart):
        n = len(obj.positions)
        offsets = tuple(3.0 * ((i + 1) // 2) * (-1) ** i for i in range(n))
        exercise(get_scenario("line", offsets=offsets, start=obj))
    elif isinstance(obj, LyapunovGains):
        env = CoordPFParallelEnv("paper")
        roll_parallel(env, LyapunovController(obj, env.scenario.limits))
    elif isinstance(obj, CoordPFParallelEnv):
        roll_parallel(obj)
    elif isinstance(obj, VectorEnv):
        roll_vector(obj)
    elif isinstance(obj, Env):
        roll_gym(obj)
    elif HAS_SB3 and _is_sb3_view(obj):
        roll_sb3(obj)
    elif isinstance(obj, Policy):
        roll_parallel(CoordPFParallelEnv("line"), obj)
    else:  # pragma: no cover - a catalogue entry of an unknown kind
        raise Unfit(f"no rollout for {type(obj).__name__}")


def _is_sb3_view(obj: Any) -> bool:
    from agents.vec_env import CoordPFVecEnv

    return isinstance(obj, CoordPFVecEnv)


def _build_and_exercise(build: Callable[[Any], Any], value: Any) -> Callable[[], None]:
    def run() -> None:
        exercise(_timed(lambda: build(value), "construction", BUILD_BUDGET_S))
    return run


# --------------------------------------------------------------------------- value pools
NOT_NUMBERS: list[Any] = [None, "1", "nan", True, False, np.bool_(True), [1.0], (1.0,),
                          np.array([1.0]), complex(1.0, 0.0), {"v": 1.0}]
NON_FINITE: list[Any] = [math.nan, math.inf, -math.inf, 1e308 * 10, 10**400]


def number_values(lo: float, hi: float, lo_open: bool, hi_open: bool,
                  valid: float) -> list[Any]:
    """Bad and borderline values of a number field with range [lo, hi] (ends may be open)."""
    out: list[Any] = [*NOT_NUMBERS, *NON_FINITE, 1e308, -1e308]
    out += [lo * 0.5 if lo > 0 else lo - 1.0, hi * 2.0 if hi > 0 else hi + 1.0]
    out += [lo] if lo_open else [lo, np.float32(lo) if lo != 0 else np.int64(0)]
    out += [hi] if hi_open else [hi]
    out += [np.float32(valid), np.float64(valid), np.array(valid)]
    if float(valid).is_integer():
        out += [int(valid), np.int64(int(valid))]
    return out


INTEGER_VALUES: list[Any] = [None, "2", 1.5, 2.0, np.float64(2.0), True, np.bool_(False), [2],
                             0, -1, 10**7, 10**30, np.int64(2), np.int32(1), 1]
FLAG_VALUES: list[Any] = ["False", "True", "", 0, 1, 1.0, None, np.int64(1), [True],
                          np.bool_(True), np.bool_(False), True, False]
TEXT_VALUES: list[Any] = [None, 5, b"name", "", ["a"], "ok_name"]


def _cases_for(label: str, names: tuple[str, ...], build: Callable[[Any], Any],
               values: list[Any]) -> Iterator[Case]:
    for i, v in enumerate(values):
        yield Case(f"{label} = {v!r} [{i}]", _build_and_exercise(build, v), names,
                   markers(v))


def _field_names(owner: str, field: str) -> tuple[str, ...]:
    return (f"{owner}.{field}", f"{field} = ", f"{field}[")


# --------------------------------------------------------------------------- constructors
def config_cases() -> list[Case]:
    """>= 300 bad or borderline inputs through every public constructor."""
    from agents.policies import load_policy
    from baselines.envs import single_vehicle_env
    from baselines.lyapunov import LyapunovGains
    from coordpf_env.env import CoordPFParallelEnv
    from coordpf_env.gym_env import FleetEnv
    from coordpf_env.paths import (
        Circle,
        Composite,
        Lemniscate,
        Line,
        Sinusoid,
        WaypointSpline,
        racetrack,
    )
    from coordpf_env.scenario import (
        FixedStart,
        RandomStart,
        RewardWeights,
        VehicleLimits,
        get_scenario,
    )
    from coordpf_env.validate import (
        ACCEL_MAX,
        ANGLE_MAX,
        CORRIDOR_MAX,
        DT_MAX,
        DT_MIN,
        GAIN_MAX,
        HORIZON_MAX,
        SIZE_MAX,
        SIZE_MIN,
        SPEED_MAX,
        WEIGHT_MAX,
        YAW_RATE_MAX,
    )
    from coordpf_env.vector import FleetVectorEnv

    cases: list[Case] = []

    def numbers(owner: str, field: str, build: Callable[[Any], Any], lo: float, hi: float,
                lo_open: bool, hi_open: bool, valid: float) -> None:
        cases.extend(_cases_for(f"{owner}.{field}", _field_names(owner, field), build,
                                number_values(lo, hi, lo_open, hi_open, valid)))

    def others(owner: str, field: str, build: Callable[[Any], Any], values: list[Any]) -> None:
        cases.extend(_cases_for(f"{owner}.{field}", _field_names(owner, field), build, values))

    def scen(field: str) -> Callable[[Any], Any]:
        return lambda v: get_scenario("paper", **{field: v})

    # Scenario
    for field, lo, hi, lo_open, valid in [
            ("k1", 0.0, GAIN_MAX, True, 2.0), ("v1_d", 0.0, SPEED_MAX, True, 1.0),
            ("k_v", 0.0, GAIN_MAX, True, 0.25), ("dt", DT_MIN, DT_MAX, False, 0.1),
            ("horizon", 0.0, HORIZON_MAX, True, 10.0),
            ("corridor", 0.0, CORRIDOR_MAX, True, 20.0)]:
        numbers("Scenario", field, scen(field), lo, hi, lo_open, False, valid)
    others("Scenario", "substeps", scen("substeps"), INTEGER_VALUES)
    others("Scenario", "name", scen("name"), TEXT_VALUES)
    others("Scenario", "path", scen("path"), [None, "circle", 5, Circle(radius=50.0)])
    others("Scenario", "offsets", scen("offsets"), [
        None, 7.0, "0,7", [], (), [0.0, math.nan], [0.0, math.inf], [0.0, "7"], [0.0, True],
        [[0.0, 7.0]], np.array([[0.0, 7.0]]), {0.0, 7.0}, (1.0, 7.0), [0.0, 1e5],
        [0.0, 7.0], np.array([0.0, 7.0]), np.array([0, 7], dtype=np.int64),
        (np.float32(0.0), np.int64(7)), (0.0,) * 300])
    others("Scenario", "along_offsets", scen("along_offsets"), [
        "0", 3.0, [0.0], [0.0, math.nan], [1.0, 0.0], [0.0, "1"], [0.0, True], [0.0, 1e5],
        None, [0.0, 2.0], np.array([0.0, -2.0])])
    others("Scenario", "limits", scen("limits"), [None, (1.0, 1.0, 2.0), {"v_max": 3.0}])
    others("Scenario", "start", scen("start"), [None, "random", (30.0, -30.0)])
    others("Scenario", "reward", scen("reward"), [None, 1.0, {"effort": 0.1}])
    cases.append(Case("Scenario(wheelbase=1.0)", _build_and_exercise(
        lambda v: get_scenario("paper", wheelbase=v), 1.0), ("unknown Scenario field",),
        ("'wheelbase'",)))

    # VehicleLimits, RewardWeights
    for field, hi, valid in [("a_max", ACCEL_MAX, 2.0), ("r_max", YAW_RATE_MAX, 2.0),
                             ("v_max", SPEED_MAX, 3.0)]:
        numbers("VehicleLimits", field, lambda v, f=field: VehicleLimits(**{f: v}),
                0.0, hi, True, False, valid)
    for field in ("cross_track", "heading", "along_track", "coordination", "speed", "effort"):
        numbers("RewardWeights", field, lambda v, f=field: RewardWeights(**{f: v}),
                0.0, WEIGHT_MAX, False, False, 1.0)

    # starts
    def fixed(field: str) -> Callable[[Any], Any]:
        base = {"positions": ((0.0, 0.0), (0.0, 3.0)), "headings": (0.0, 0.0),
                "speeds": (0.1, 0.1)}
        return lambda v: FixedStart(**{**base, field: v})
    others("FixedStart", "positions", fixed("positions"), [
        None, "xy", [(0.0, 0.0)], [(0.0, 0.0), (1.0, 2.0, 3.0)], [(0.0, 0.0), (math.nan, 1.0)],
        [(0.0, 0.0), ("1", 2.0)], [(0.0, 0.0), (True, 1.0)], [(0.0, 0.0), (2e6, 0.0)],
        np.zeros((2, 3)), np.zeros(4), [(0.0, 0.0), 5.0], np.array([[0.0, 0.0], [0.0, 3.0]]),
        [np.array([0.0, 0.0]), np.array([0, 3], dtype=np.int64)]])
    others("FixedStart", "headings", fixed("headings"), [
        None, 0.0, [0.0], [0.0, math.nan], [0.0, "0"], [0.0, 1e9], [0.0, False],
        np.array([0.0, 0.5]), [-ANGLE_MAX, ANGLE_MAX]])
    others("FixedStart", "speeds", fixed("speeds"), [
        None, [0.1], [0.1, -0.1], [0.1, math.inf], [0.1, 5.0], [0.1, "1"], [0.0, 0.0],
        np.array([0.1, 0.2], dtype=np.float32)])

    def rnd(field: str) -> Callable[[Any], Any]:
        return lambda v: RandomStart(**{field: v})
    pair_bad: list[Any] = [None, 1.0, "ab", (1.0,), (1.0, 2.0, 3.0), (2.0, 1.0), (math.nan, 1.0),
                           [[0.0, 1.0], [2.0]], ([0.0], 1.0), (10**400, 0.0),
                           (0.0, math.inf), ("0", 1.0), (False, True), [[0.0, 1.0]]]
    for field, lim, ok in [("sigma0", 1e6, (0.0, 100.0)), ("along", 1e4, (-1.0, 1.0)),
                           ("cross", 1e4, (-2.0, 2.0)), ("heading", math.pi, (-0.3, 0.3)),
                           ("speed", SPEED_MAX, (0.0, 0.5))]:
        lo = 0.0 if field == "speed" else -lim
        others("RandomStart", field, rnd(field), [
            *pair_bad, (lo, 2.0 * lim), (lo - 1.0 - lim, 0.0), ok, np.array(ok), list(ok),
            (np.float32(ok[0]), np.int64(0))])

    # paths
    numbers("Line", "heading", lambda v: Line(heading=v), -ANGLE_MAX, ANGLE_MAX, False, False, 0.5)
    numbers("Line", "length", lambda v: Line(length=v), SIZE_MIN, 1e6, False, False, 50.0)
    point_bad: list[Any] = [None, "xy", 1.0, (1.0,), (1.0, 2.0, 3.0), (math.nan, 0.0),
                            ([0.0], 1.0), [[0.0, 1.0], [2.0]],
                            ("1", 0.0), (True, 0.0), (2e6, 0.0), np.zeros((1, 2)),
                            np.array([3.0, -4.0]), [np.float32(1.0), np.int64(2)]]
    others("Line", "start", lambda v: Line(start=v), point_bad)
    numbers("Circle", "radius", lambda v: Circle(radius=v), SIZE_MIN, SIZE_MAX, False, False,
            20.0)
    numbers("Circle", "start_angle", lambda v: Circle(start_angle=v), -ANGLE_MAX, ANGLE_MAX,
            False, False, 1.0)
    others("Circle", "center", lambda v: Circle(center=v), point_bad)
    others("Circle", "clockwise", lambda v: Circle(radius=30.0, clockwise=v), FLAG_VALUES)
    numbers("Sinusoid", "amplitude", lambda v: Sinusoid(amplitude=v, wavelength=100.0),
            SIZE_MIN, 50.0, False, False, 8.0)  # amplitude <= wavelength / 2
    numbers("Sinusoid", "wavelength", lambda v: Sinusoid(amplitude=SIZE_MIN, wavelength=v),
            SIZE_MIN, SIZE_MAX, False, False, 80.0)
    others("Sinusoid", "amplitude", lambda v: Sinusoid(amplitude=v, wavelength=10.0),
           [5.0, 5.1, 50.0])
    others("Sinusoid", "origin", lambda v: Sinusoid(origin=v), point_bad[:6])
    others("Sinusoid", "heading", lambda v: Sinusoid(heading=v), [math.nan, "0", 1e9, 0.3])
    numbers("Lemniscate", "a", lambda v: Lemniscate(a=v, b=v), SIZE_MIN, SIZE_MAX, False,
            False, 40.0)
    others("Lemniscate", "b", lambda v: Lemniscate(a=60.0, b=v),
           [29.0, 30.0, 120.0, 121.0, 1.0, math.nan, "60", None])
    others("Lemniscate", "center", lambda v: Lemniscate(center=v), point_bad[:6])
    others("WaypointSpline", "points", lambda v: WaypointSpline(points=v), [
        None, "abc", 5.0, [], [(0.0, 0.0)], [(0.0, 0.0), (1.0, 2.0, 3.0)],
        [(0.0, 0.0), (1.0,)], [(0.0, 0.0), (math.nan, 1.0)], [(0.0, 0.0), ("1", 2.0)],
        [(0.0, 0.0), (True, 1.0)], np.zeros((3, 3)), np.zeros(4), [(0.0, 0.0), (0.0, 0.0)],
        [(0.0, 0.0), (5.0, 1.0), (5.0, 1.0), (9.0, 3.0)], [(0.0, 0.0), (1e4 + 1.0, 0.0)],
        [(0.0, 0.0), (2e6, 0.0)], [(float(i), 0.0) for i in range(1001)],
        [(0.0, 0.0), (10.0, 0.0), (0.0, 0.0)], [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)],
        np.array([[0.0, 0.0], [40.0, -10.0], [80.0, 5.0]]),
        [np.array([0.0, 0.0]), np.array([10, 5], dtype=np.int64)]])
    square = ((0.0, 0.0), (20.0, 0.0), (20.0, 20.0), (0.0, 20.0))
    others("WaypointSpline", "closed", lambda v: WaypointSpline(points=square, closed=v),
           FLAG_VALUES)
    others("WaypointSpline", "points", lambda v: WaypointSpline(points=v, closed=True), [
        [(0.0, 0.0), (5.0, 0.0)], [(0.0, 0.0), (5.0, 0.0), (0.0, 0.0)],
        [*square, square[0]], [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]])
    others("Composite", "start", lambda v: Composite(start=v), point_bad)
    others("Composite", "heading", lambda v: Composite(heading=v),
           [math.nan, math.inf, "0", None, True, 1e9, np.float32(0.5), 1])
    others("Composite", "closed", lambda v: Composite(closed=v), FLAG_VALUES)
    others("racetrack", "start", lambda v: racetrack(start=v), point_bad[:8])
    others("racetrack", "heading", lambda v: racetrack(heading=v), [math.nan, "0", None, 0.5])
    others("racetrack", "clockwise", lambda v: racetrack(clockwise=v), FLAG_VALUES)

    # controller gains
    for field in ("k2", "k4", "k_delta", "gamma"):
        numbers("LyapunovGains", field, lambda v, f=field: LyapunovGains(**{f: v}),
                0.0, GAIN_MAX, True, False, 2.0)
    numbers("LyapunovGains", "theta_a", lambda v: LyapunovGains(theta_a=v), 0.0, math.pi / 2,
            True, True, 0.5)

    # env views: their own arguments and a few overrides
    views: dict[str, Callable[..., Any]] = {
        "CoordPFParallelEnv": lambda **kw: CoordPFParallelEnv("line", **kw),
        "FleetEnv": lambda **kw: FleetEnv("line", **kw),
        "SingleVehicleEnv": lambda **kw: single_vehicle_env("line", **kw),
        "FleetVectorEnv": lambda **kw: FleetVectorEnv(2, "line", **kw),
    }
    for view, make in views.items():
        for arg, values in [
                ("minimal_obs", FLAG_VALUES[:8] + [np.bool_(True), True]),
                ("render_mode", ["ansi", "RGB_ARRAY", 1, True, "rgb_array", None]),
                ("reward", [None, 3.0]), ("dt", [[0.1], np.float32(0.05), "0.1"]),
                ("horizon", [1e30, math.nan, 0.3])]:
            names = (f"{arg} = ", f"Scenario.{arg}")
            cases.extend(_cases_for(f"{view}({arg})", names,
                                    lambda v, a=arg, m=make: m(**{a: v}), values))
        cases.extend(_cases_for(f"{view}(scenario)", ("scenario",),
                                lambda v, view=view: {
                                    "CoordPFParallelEnv": CoordPFParallelEnv,
                                    "FleetEnv": FleetEnv}.get(view, FleetEnv)(v),
                                ["nope", 42, None]))
    steps = [0, -1, 2.5, True, "10", 10**7, np.int64(4), 3]
    cases.extend(_cases_for("CoordPFParallelEnv(max_cycles)", ("max_cycles = ",),
                            lambda v: CoordPFParallelEnv("line", max_cycles=v), steps))
    cases.extend(_cases_for("FleetVectorEnv(max_episode_steps)", ("max_episode_steps = ",),
                            lambda v: FleetVectorEnv(2, "line", max_episode_steps=v), steps))
    cases.extend(_cases_for("FleetVectorEnv(num_envs)", ("num_envs = ",),
                            lambda v: FleetVectorEnv(v, "line"), INTEGER_VALUES[:12]))
    cases.extend(_cases_for("SingleVehicleEnv(vehicle)", ("vehicle = ",),
                            lambda v: single_vehicle_env("line", vehicle=v),
                            [3, -1, 1.0, True, "1", None, np.int64(2), 0]))
    if HAS_SB3:
        from agents.vec_env import CoordPFVecEnv

        for arg, values in [("n_worlds", INTEGER_VALUES[:12]),
                            ("minimal_obs", FLAG_VALUES[:8] + [np.bool_(False)]),
                            ("stagger", FLAG_VALUES[:8] + [True]),
                            ("render_mode", ["human", "ansi", 0, "rgb_array"])]:
            cases.extend(_cases_for(f"CoordPFVecEnv({arg})", (f"{arg} = ",),
                                    lambda v, a=arg: CoordPFVecEnv("line", **{a: v}), values))
        cases.extend(_cases_for("CoordPFVecEnv(worlds_per_scenario)", ("worlds_per_scenario",),
                                lambda v: CoordPFVecEnv(scenarios=["line", "sine"],
                                                        worlds_per_scenario=v),
                                [0, [1], [1, 0], [1, True], "2", [1, 2], 2]))
        cases.extend(_cases_for("CoordPFVecEnv(scenarios)", ("scenarios",),
                                lambda v: CoordPFVecEnv(scenarios=v),
                                [[], "line", 5, ("line",)]))

    # policy specs
    specs = ["random:seed=1.5", "random:seed=-1", "random:seed=x", "random:seed=", "random:x=1",
             "random:seed=3", "random", "zero", "zero:seed=1", "lyapunov:gamma=abc",
             "lyapunov:gamma=nan", "lyapunov:gamma=inf", "lyapunov:gamma=1e400",
             "lyapunov:gamma=0", "lyapunov:gamma=-1", "lyapunov:theta_a=1.6",
             "lyapunov:k2=2,k4=0.5", "lyapunov:gamma=1,gamma=2", "lyapunov:=1",
             "lyapunov:speed=1", "lyapunov:gamma", "lyapunov:k_delta=1e4", "", "no_such_policy",
             None, 5]
    cases.extend(_cases_for("load_policy", ("policy spec", "policy"),
                            lambda v: load_policy(v, "line"), specs))
    return cases


# --------------------------------------------------------------------------- actions, resets
def _action_variants(shape: tuple[int, ...]) -> list[tuple[str, Any, tuple[str, ...]]]:
    """(label, action input, markers) for a view whose action has ``shape``."""
    z = np.zeros(shape)

    def poke(v: float) -> np.ndarray:
        a = z.copy()
        a.flat[-1] = v
        return a
    short = shape[:-1] + (shape[-1] - 1,)
    long = shape[:-1] + (shape[-1] + 1,)
    listed = z.tolist()
    with_bool = np.zeros(shape, dtype=object)
    with_bool.flat[0] = True
    return [
        ("nan", poke(math.nan), ("nan",)), ("inf", poke(math.inf), ("inf",)),
        ("-inf", poke(-math.inf), ("inf",)), ("short", np.zeros(short), (f"shape {short}",)),
        ("long", np.zeros(long), (f"shape {long}",)),
        ("extra axis", np.zeros((1, *shape)), (f"shape {(1, *shape)}",)),
        ("scalar", np.float32(0.5), ("shape ()",)), ("python float", 0.5, ("shape ()",)),
        ("bool array", np.zeros(shape, dtype=bool), ("bool",)),
        ("list with a bool", with_bool.tolist(), ("bool",)),
        ("string", "fast", ("'fast'",)), ("None", None, ("None",)),
        ("str array", np.full(shape, "a"), ("'a'", "<U1")),
        ("object array", np.zeros(shape, dtype=object), ("object",)),
        ("complex", np.zeros(shape, dtype=complex), ("complex",)),
        ("ragged", [[0.0], [0.0, 1.0]], ("[[0.0], [0.0, 1.0]]",)),
        ("python inf", poke(float("1e400")).tolist(), ("inf",)),
        ("dict", {"a": 1.0}, ("{'a': 1.0}", "shape ()")),
        # accepted: clipped into the box or converted
        ("zeros", z, ()), ("outside the box", np.full(shape, 5.0), ()),
        ("huge", np.full(shape, 1e308), ()), ("ints", np.ones(shape, dtype=np.int64), ()),
        ("python list", listed, ()), ("float16", np.full(shape, 0.5, dtype=np.float16), ()),
        ("uint8", np.ones(shape, dtype=np.uint8), ()), ("negative zero", np.full(shape, -0.0), ()),
        ("denormal", np.full(shape, 5e-324), ()),
    ]


SEED_VALUES: list[Any] = [-1, 1.5, "3", True, np.bool_(False), np.float64(3.0), b"3", [1],
                          {"seed": 1}, -(2**70), None, 0, np.int64(7), np.uint32(5), 2**70]


def _sb3_view() -> Any:
    from agents.vec_env import CoordPFVecEnv

    return CoordPFVecEnv("line", 2)


def interaction_cases() -> list[Case]:
    """>= 100 bad or borderline actions and resets through every view."""
    from baselines.envs import single_vehicle_env
    from coordpf_env.env import parallel_env
    from coordpf_env.gym_env import FleetEnv
    from coordpf_env.vector import FleetVectorEnv

    made: dict[str, Any] = {}

    def view(name: str) -> Any:
        if name not in made:
            made[name] = {"ParallelEnv": lambda: parallel_env("line"),
                          "FleetEnv": lambda: FleetEnv("line"),
                          "SingleVehicleEnv": lambda: single_vehicle_env("line", vehicle=1),
                          "FleetVectorEnv": lambda: FleetVectorEnv(2, "line"),
                          "CoordPFVecEnv": _sb3_view}[name]()
        return made[name]

    def one_step(name: str, action: Any) -> None:
        env = view(name)
        if name == "ParallelEnv":
            obs, _ = env.reset(seed=0)
            acts = {a: np.zeros(2) for a in env.agents}
            acts["vehicle_1"] = action
            obs, rew, *_ = _timed(lambda: env.step(acts), "a step", STEP_BUDGET_S)
            for a, o in obs.items():
                _ok(env.observation_space(a), o, "observation")
            _finite(list(rew.values()), "reward")
        elif name == "CoordPFVecEnv":
            env.seed(0)
            env.reset()
            obs, rew, _, _ = _timed(lambda: env.step(action), "a step", STEP_BUDGET_S)
            _ok(None, obs, "observation")
            _finite(rew, "reward")
        else:
            env.reset(seed=0)
            obs, rew, *_ = _timed(lambda: env.step(action), "a step", STEP_BUDGET_S)
            _ok(env.observation_space, obs, "observation")
            _finite(rew, "reward")

    def one_reset(name: str, seed: Any) -> None:
        env = view(name)
        if name == "CoordPFVecEnv":
            env.seed(seed)
            obs = env.reset()
        else:
            obs, _ = env.reset(seed=seed)
        if name == "ParallelEnv":
            for a, o in obs.items():
                _ok(env.observation_space(a), o, "observation")
        else:
            _ok(None, obs, "observation")

    shapes = {"ParallelEnv": (2,), "FleetEnv": (6,), "SingleVehicleEnv": (2,),
              "FleetVectorEnv": (2, 6), **({"CoordPFVecEnv": (6, 2)} if HAS_SB3 else {})}
    cases: list[Case] = []
    for name, shape in shapes.items():
        for label, action, marks in _action_variants(shape):
            cases.append(Case(f"{name}.step({label})",
                              lambda n=name, a=action: one_step(n, a), ("action",), marks))
        seeds = SEED_VALUES + ([[1, -2], [1, "a"], [3, 4], (5, None)]
                               if name == "FleetVectorEnv" else [])
        for seed in seeds:
            cases.append(Case(f"{name}.reset(seed={seed!r})",
                              lambda n=name, s=seed: one_reset(n, s), ("seed",), markers(seed)))
    parallel_extra = [("a list", [np.zeros(2)] * 3, ("list",)),
                      ("missing agent", {"vehicle_0": np.zeros(2)}, ("vehicle_1",)),
                      ("unknown agent", {"vehicle_0": np.zeros(2), "vehicle_1": np.zeros(2),
                                         "vehicle_2": np.zeros(2), "robot": np.zeros(2)},
                       ("'robot'",))]

    def raw_parallel(actions: Any) -> None:
        env = view("ParallelEnv")
        env.reset(seed=0)
        env.step(actions)
    for label, actions, marks in parallel_extra:
        cases.append(Case(f"ParallelEnv.step({label})", lambda a=actions: raw_parallel(a),
                          ("actions", "agent"), marks))
    return cases
