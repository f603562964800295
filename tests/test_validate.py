"""Validation as a mechanism: the specs of coordpf_env.validate, and one test per class
of defect the fuzz run found (accepted-then-crash, unclear errors, valid values
refused, silent coercion, views that disagree)."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import re

import numpy as np
import pytest

from agents.policies import load_policy
from baselines.envs import single_vehicle_env
from baselines.lyapunov import LyapunovGains
from coordpf_env import validate as V
from coordpf_env.env import parallel_env
from coordpf_env.gym_env import FleetEnv
from coordpf_env.paths import Circle, Composite, Lemniscate, Line, Sinusoid, WaypointSpline
from coordpf_env.scenario import (
    SCENARIOS,
    FixedStart,
    RandomStart,
    RewardWeights,
    VehicleLimits,
    config_hash,
    get_scenario,
)
from coordpf_env.vector import FleetVectorEnv

PAPER = SCENARIOS["paper"]
#: the paper's fleet 0.99 m outside its circles (corridor 1 m), leaving them radially at
#: v_max: the first step ends the episode (a start outside the corridor is refused)
LEAVING = {"corridor": 1.0, "start": FixedStart(positions=((50.99, 0.0), (57.99, 0.0)),
                                                headings=(0.0, 0.0), speeds=(2.0, 2.0))}


# --------------------------------------------------------------------------- the specs
def test_number_spec_types_ranges_and_message() -> None:
    s = V.Number(1e-4, 10.0, unit="s")
    assert s.check("X.dt", np.float32(0.5)) == pytest.approx(0.5)
    assert type(s.check("X.dt", np.int64(2))) is float
    assert s.check("X.dt", np.array(3.0)) == 3.0
    for bad in (True, np.bool_(False), "1", [1.0], None, complex(1, 0), math.nan, math.inf):
        with pytest.raises(ValueError, match=r"^X\.dt = .*: must be a finite number in "
                                             r"\[0\.0001, 10\] \[s\]"):
            s.check("X.dt", bad)
    with pytest.raises(ValueError, match=r"^X\.dt = 0\.0: must be a finite number in "
                                         r"\[0\.0001, 10\] \[s\]$"):
        s.check("X.dt", 0.0)
    opened = V.Number(0.0, math.pi / 2, lo_open=True, hi_open=True)
    assert opened.check("g", 1e-300) == 1e-300
    for edge in (0.0, math.pi / 2):
        with pytest.raises(ValueError, match=r"in \(0, pi/2\)"):
            opened.check("g", edge)


def test_integer_flag_text_choice_specs() -> None:
    assert V.Integer(1, 3).check("n", np.int32(3)) == 3
    for bad in (True, 2.0, np.float64(2.0), "2", 0, 4):
        with pytest.raises(ValueError, match=r"^n = .*: must be an integer in \[1, 3\]"):
            V.Integer(1, 3).check("n", bad)
    assert V.Flag().check("f", np.bool_(True)) is True
    for bad in ("False", 0, 1, None, 1.0):
        with pytest.raises(ValueError, match="must be True or False"):
            V.Flag().check("f", bad)
    assert V.Text().check("t", "a") == "a"
    for bad in (None, "", 3, b"a"):
        with pytest.raises(ValueError, match="must be a non-empty string"):
            V.Text().check("t", bad)
    c = V.Choice((None, "human"))
    assert c.check("m", None) is None and c.check("m", "human") == "human"
    with pytest.raises(ValueError, match=r"m = 'ansi': must be one of \[None, 'human'\]"):
        c.check("m", "ansi")
    assert V.Choice((1,)).check("k", 1) == 1
    with pytest.raises(ValueError):
        V.Choice((1,)).check("k", True)  # True == 1, but it is no 1


def test_sequence_specs_store_tuples_of_floats() -> None:
    vec = V.Vector(V.Number(-1.0, 1.0), 1, 3)
    out = vec.check("v", np.array([0, 1], dtype=np.int64))
    assert out == (0.0, 1.0) and all(type(x) is float for x in out)
    assert vec.check("v", [np.float32(0.5)]) == (0.5,)
    with pytest.raises(ValueError, match=r"^v\[1\] = 2\.0: must be a finite number in \[-1, 1\]"):
        vec.check("v", (0.0, 2.0))
    with pytest.raises(ValueError, match=r"^v = \[\]: .* of 1 to 3 numbers"):
        vec.check("v", [])
    for bad in ("01", 0.5, {0.0}, np.zeros((1, 2))):
        with pytest.raises(ValueError, match=r"^v = "):
            vec.check("v", bad)
    pts = V.Points(min_len=2)
    assert pts.check("p", np.array([[0, 1], [2, 3]])) == ((0.0, 1.0), (2.0, 3.0))
    with pytest.raises(ValueError, match=r"^p\[1\] = \(1, 2, 3\): must be an \(x, y\) pair"):
        pts.check("p", [(0, 0), (1, 2, 3)])
    iv = V.Interval(V.Number(-5.0, 5.0))
    assert iv.check("r", np.array([-1, 2])) == (-1.0, 2.0)
    with pytest.raises(ValueError, match=r"^r = \(2, 1\): must be a \(low, high\) pair with "
                                         r"low <= high"):
        iv.check("r", (2, 1))


def test_optional_and_anyof() -> None:
    opt = V.Optional(V.Number(0.0, 1.0))
    assert opt.check("o", None) is None and opt.check("o", 1) == 1.0
    with pytest.raises(ValueError, match=r"o = 2: must be a finite number in \[0, 1\]"):
        opt.check("o", 2)

    class Profile:
        pass

    p = Profile()
    either = V.AnyOf((V.Number(0.0, 10.0, lo_open=True), V.Instance((Profile,))))
    assert either.check("Scenario.v1_d", 2) == 2.0 and either.check("Scenario.v1_d", p) is p
    with pytest.raises(ValueError, match=r"Scenario\.v1_d = 'fast': must be a finite number "
                                         r"in \(0, 10\], or a Profile"):
        either.check("Scenario.v1_d", "fast")


def test_validate_fields_coerces_frozen_dataclass_fields() -> None:
    @dataclasses.dataclass(frozen=True)
    class Cfg:
        x: float = dataclasses.field(default=1.0, metadata=V.spec(V.Number(0.0, 2.0)))
        n: int = dataclasses.field(default=1, metadata=V.spec(V.Integer(1, 5)))
        free: object = None  # no spec: left alone

        def __post_init__(self) -> None:
            V.validate_fields(self)

    c = Cfg(x=np.float32(0.5), n=np.int64(3), free="anything")
    assert type(c.x) is float and type(c.n) is int and c.free == "anything"
    with pytest.raises(ValueError, match=r"^Cfg\.x = 3: must be a finite number in \[0, 2\]"):
        Cfg(x=3)


# --------------------------------------------------------------------------- defect classes
@pytest.mark.parametrize(("build", "field"), [
    (lambda: parallel_env("circle", reward=None), "Scenario.reward"),
    (lambda: parallel_env("paper", horizon=1e30), "Scenario.horizon"),
    (lambda: parallel_env("paper", max_cycles=10**9), "max_cycles"),
    (lambda: parallel_env("paper", dt=1e-300), "Scenario.dt"),
    (lambda: parallel_env("paper", dt=1e-4, horizon=2000.0), "Scenario.horizon"),  # 2e7 steps
    (lambda: parallel_env("paper", substeps=10**7), "Scenario.substeps"),
    (lambda: RewardWeights(*[1e308] * 6), "RewardWeights.cross_track"),
    (lambda: parallel_env("paper", corridor=1e300), "Scenario.corridor"),
    (lambda: RandomStart(sigma0=(0.0, 1e15)), "RandomStart.sigma0[1]"),
    (lambda: FixedStart(((1e15, 0.0),), (0.0,), (0.0,)), "FixedStart.positions[0][0]"),
    (lambda: Circle(radius=1e-300), "Circle.radius"),
    (lambda: Sinusoid(amplitude=1e5, wavelength=0.01), "Sinusoid.amplitude"),
    (lambda: Lemniscate(a=1e4, b=1.0), "Lemniscate.b"),
    (lambda: parallel_env("paper", k1=100.0), "Scenario.k1"),  # k1 dt = 5: RK4 unstable
])
def test_values_that_failed_at_step_n_are_refused_at_construction(build, field: str) -> None:
    """Class 1: accepted, then a crash/overflow/inf at step N -> refused when built."""
    with pytest.raises(ValueError, match=rf"^{re.escape(field)} = .+: "):
        build()


def test_largest_accepted_values_stay_finite() -> None:
    """Class 1, the other side: at the upper bounds a rollout is finite, even the forfeit."""
    weights = RewardWeights(*[V.WEIGHT_MAX] * 6)
    sc = get_scenario("paper", reward=weights, dt=0.1, horizon=V.HORIZON_MAX,
                      **LEAVING)  # terminates at once
    assert sc.max_steps == V.STEPS_MAX
    env = parallel_env(sc)
    obs, _ = env.reset(seed=0)
    _, rew, term, _, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert all(term.values())
    forfeit = 6 * V.WEIGHT_MAX * (V.STEPS_MAX - 1)  # sum(w) * steps left, by hand
    for r in rew.values():
        assert math.isfinite(r) and -forfeit - 6 * V.WEIGHT_MAX <= r <= -forfeit
    wide = parallel_env("line", corridor=V.CORRIDOR_MAX)
    assert np.all(np.isfinite(wide.observation_space("vehicle_0").high))


@pytest.mark.parametrize(("build", "pattern"), [
    (lambda: get_scenario("paper", dt=[0.1]),
     r"^Scenario\.dt = \[0\.1\]: must be a finite number in \[0\.0001, 10\] \[s\] \(got a list\)"),
    (lambda: WaypointSpline(points=[(0.0, 0.0), (1.0, 2.0), (3.0,)]),
     r"^WaypointSpline\.points\[2\] = \(3\.0,\): must be an \(x, y\) pair"),
    (lambda: WaypointSpline(points=[[0.0, 0.0], [1.0, 2.0, 5.0]]),
     r"^WaypointSpline\.points\[1\] = \[1\.0, 2\.0, 5\.0\]: must be an \(x, y\) pair"),
    (lambda: WaypointSpline(points=((0.0, 0.0), (1.0, 0.0), (2.0, 0.0)), closed=True),
     r"^WaypointSpline\.points = .*degenerate"),
    (lambda: load_policy("lyapunov:gamma=abc", "line"), r"gamma = 'abc': must be a number"),
])
def test_errors_name_field_value_and_what_is_allowed(build, pattern: str) -> None:
    """Class 2: unclear errors (a comparison TypeError, numpy's message) are named now."""
    with pytest.raises(ValueError, match=pattern):
        build()


def _vec_env(*args: object, **kwargs: object) -> object:
    """agents.vec_env.CoordPFVecEnv, the SB3 view (skips without the [rl] extra)."""
    pytest.importorskip("stable_baselines3", reason="the SB3 VecEnv view needs the [rl] extra")
    from agents.vec_env import CoordPFVecEnv

    return CoordPFVecEnv(*args, **kwargs)


def _views() -> dict[str, object]:
    """Every view; the SB3 one where stable-baselines3 is installed."""
    views = {"parallel": parallel_env("line"), "fleet": FleetEnv("line"),
             "single": single_vehicle_env("line", vehicle=1), "vector": FleetVectorEnv(2, "line")}
    if importlib.util.find_spec("stable_baselines3") is not None:
        views["sb3"] = _vec_env("line", 2)
    return views


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, np.float64(2.0)])
def test_one_seed_rule_and_message_in_every_view(seed: object) -> None:
    """Class 2/5: reset(seed=bad) gives one message in every view (not numpy's)."""
    messages = set()
    for name, env in _views().items():
        with pytest.raises(ValueError) as err:
            if name == "sb3":
                env.seed(seed)  # type: ignore[attr-defined]
            else:
                env.reset(seed=seed)  # type: ignore[attr-defined]
        messages.add(str(err.value))
    assert messages == {f"seed = {V.show(seed)}: {V.SEED_RULE}"}
    for name, env in _views().items():  # the good ones: Python and numpy ints
        for ok in (0, np.int64(3), np.uint8(4), None):
            (env.seed(ok) if name == "sb3" else env.reset(seed=ok))  # type: ignore[attr-defined]


def test_numpy_numbers_and_arrays_are_accepted_and_stored_as_python() -> None:
    """Class 3: numpy scalars/arrays were refused as "must be finite numbers"."""
    sc = get_scenario("paper", dt=np.float64(0.05), k1=np.int64(1), substeps=np.int64(1),
                      offsets=np.array([0.0, -7.0]), along_offsets=np.array([0, 0]))
    assert sc == PAPER and config_hash(sc) == config_hash(PAPER)  # equal and JSON-ready
    assert type(sc.dt) is float and type(sc.substeps) is int
    assert sc.offsets == (0.0, -7.0) and all(type(d) is float for d in sc.offsets)
    sc32 = get_scenario("paper", dt=np.float32(0.1), offsets=(np.int64(0), np.int64(7)))
    assert sc32.dt == float(np.float32(0.1)) and sc32.offsets == (0.0, 7.0)
    fs = FixedStart(np.array([[30.0, -30.0], [35.0, -30.0]]), np.zeros(2), np.full(2, 0.1))
    assert fs == PAPER.start and fs.positions == ((30.0, -30.0), (35.0, -30.0))
    assert Circle(center=np.array([1, 2]), radius=np.float32(5.0)).center == (1.0, 2.0)
    assert LyapunovGains(k2=np.float32(2.0)).k2 == 2.0
    assert VehicleLimits(v_max=np.int64(3)).v_max == 3.0


@pytest.mark.parametrize(("build", "field"), [
    (lambda: Circle(radius=30.0, clockwise="False"), "Circle.clockwise"),
    (lambda: WaypointSpline(closed=1), "WaypointSpline.closed"),
    (lambda: Composite(closed="no"), "Composite.closed"),
    (lambda: Circle(radius="30"), "Circle.radius"),
    (lambda: Line(heading=True), "Line.heading"),
    (lambda: get_scenario("paper", k1=True), "Scenario.k1"),
    (lambda: get_scenario("paper", substeps=2.0), "Scenario.substeps"),
    (lambda: get_scenario("paper", name=None), "Scenario.name"),
    (lambda: get_scenario("paper", name=7), "Scenario.name"),
    (lambda: RandomStart(speed=(False, True)), "RandomStart.speed[0]"),
    (lambda: load_policy("random:seed=1.5", "line"), "policy spec 'random:seed=1.5': seed"),
    (lambda: load_policy("random:seed=-1", "line"), "policy spec 'random:seed=-1': seed"),
    (lambda: parallel_env("line", minimal_obs=1), "minimal_obs"),
    (lambda: _vec_env("line", stagger="yes"), "stagger"),
])
def test_no_silent_coercion(build, field: str) -> None:
    """Class 4: strings, bools and floats are refused, not coerced into other types."""
    with pytest.raises(ValueError, match=rf"^{re.escape(field)} = "):
        build()
    assert Circle(radius=30.0, clockwise=np.bool_(True)).clockwise is True


def _bool_step(name: str, env: object) -> None:
    if name == "parallel":
        env.reset(seed=0)  # type: ignore[attr-defined]
        env.step({a: np.zeros(2, dtype=bool) for a in env.agents})  # type: ignore[attr-defined]
    elif name == "sb3":
        env.reset()  # type: ignore[attr-defined]
        env.step(np.zeros((env.num_envs, 2), dtype=bool))  # type: ignore[attr-defined]
    else:
        env.reset(seed=0)  # type: ignore[attr-defined]
        env.step(np.zeros(env.action_space.shape, dtype=bool))  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["parallel", "fleet", "single", "vector", "sb3"])
def test_bool_actions_refused_by_every_view(name: str) -> None:
    """Class 5: bool arrays are refused by every view."""
    env = _vec_env("line", 2) if name == "sb3" else _views()[name]
    with pytest.raises(ValueError, match=r"action.* must be a real numeric array .*bool arrays "
                                         r"are refused"):
        _bool_step(name, env)


@pytest.mark.parametrize("make", [lambda **kw: FleetEnv("paper", **kw),
                                  lambda **kw: single_vehicle_env("paper", vehicle=1, **kw)])
@pytest.mark.parametrize("end", ["truncated", "terminated"])
def test_single_world_gym_views_refuse_step_after_the_end(make, end: str) -> None:
    """Class 5: the Gymnasium views kept stepping past the horizon; the ParallelEnv raises."""
    kwargs = {"horizon": 2 * PAPER.dt} if end == "truncated" else LEAVING
    env = make(**kwargs)
    zero = np.zeros(env.action_space.shape, np.float32)
    env.reset(seed=0)
    flags = [env.step(zero)[2:4]]
    if end == "truncated":
        flags.append(env.step(zero)[2:4])
    assert flags[-1] == ((False, True) if end == "truncated" else (True, False))
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(zero)
    env.reset()
    env.step(zero)  # a reset makes it usable again
