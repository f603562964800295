"""The NMPC policy (baselines.mpc): its model against the env's compiled derivative, convergence,
the current it can cancel, the bounds it keeps, and its spec's errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("casadi", reason="the [mpc] extra (casadi) is not installed")

from agents.policies import load_policy  # noqa: E402
from baselines.mpc import MPCController, MPCSettings, VehicleProblem, _casadi  # noqa: E402
from benchmarks.cases import Case  # noqa: E402
from benchmarks.suite import run_batch  # noqa: E402
from coordpf_env.conditions import Conditions, ConstantCurrent  # noqa: E402
from coordpf_env.core import FleetCore, FleetState  # noqa: E402
from coordpf_env.metrics import episode_metrics  # noqa: E402
from coordpf_env.paths import Circle, Line  # noqa: E402
from coordpf_env.scenario import SCENARIOS, RandomStart, Scenario  # noqa: E402

CROSS = Conditions(current=ConstantCurrent(speed=0.2, direction=math.pi / 2))


def _run(scenario: Scenario, spec: str, seeds: tuple[int, ...] = (1,)) -> tuple[list, object]:
    policy = load_policy(spec, scenario)
    cases = [Case(scenario.name, i, s, scenario) for i, s in enumerate(seeds)]
    return run_batch(scenario, cases, policy), policy


# ------------------------------------------------------------------ the model is the env's
def _frenet_state(core: FleetCore, q: np.ndarray, aux: dict) -> np.ndarray:
    """(s_e, y_e, psi_e, v[, r[, sway]], delta_s) per vehicle of world 0 from the env's frame."""
    st = FleetState(q, np.zeros(1), np.zeros(1, dtype=np.int64), aux)
    o = core.frame(st).obs
    rows = [o.s_e[0], o.y_e[0], o.psi_e[0], o.v[0]]
    if o.beta is not None:  # the AUV: body heading error and surge (what the MPC integrates)
        rows = [o.s_e[0], o.y_e[0], o.psi_e[0] - o.beta[0], o.v[0] * np.cos(o.beta[0]),
                o.r[0], o.sway[0]]
    elif o.r is not None:
        rows.append(o.r[0])
    rows.append(o.delta_s[0])
    return np.stack(rows, axis=-1)


@pytest.mark.parametrize("name, current", [("line", True), ("circle", False),
                                           ("paper_dynamic", False), ("paper_auv", True)])
def test_model_rates_match_the_env_derivative(name: str, current: bool) -> None:
    """The MPC's rates (traced from the project's equations) equal the time derivative of the
    env's own errors along the env's compiled vector field (central difference)."""
    sc = SCENARIOS[name]
    if current:
        sc = dataclasses.replace(sc, conditions=CROSS)
    core = FleetCore(sc, 1)
    state = core.initial_state(np.random.default_rng(3))
    q = state.q.copy()
    if q.shape[0] > 5:
        q[5] = 0.05  # some yaw rate (and the AUV's sway), so every term is exercised
    if q.shape[0] > 6:
        q[6] = 0.02
    q[3] = np.maximum(q[3], 0.4)
    rng = np.random.default_rng(0)
    u_max = np.array(core.input_max)
    cmd = rng.uniform(-0.7, 0.7, size=(2, 1, sc.n_vehicles)) * u_max[:, None, None]
    dq = core.derivative(q, cmd[0], cmd[1], state.aux)
    h = 1e-6
    fd = (_frenet_state(core, q + h * dq, state.aux)
          - _frenet_state(core, q - h * dq, state.aux)) / (2 * h)
    ca = _casadi()
    problem = VehicleProblem(sc, MPCSettings())
    x = _frenet_state(core, q, state.aux)
    own = core.targets(q[4])
    wx, wy = (core.realised.current(state.aux, q[0], q[1]) if current else (0.0, 0.0))
    wx, wy = np.broadcast_to(wx, q[0].shape), np.broadcast_to(wy, q[0].shape)
    slot_sigma = q[4, 0, 0] + np.asarray(sc.along_offsets)
    kap_slot = sc.path.evaluate(slot_sigma).kappa
    for i in range(sc.n_vehicles):
        wt = wx[0, i] * own.cos_theta[0, i] + wy[0, i] * own.sin_theta[0, i]
        wn = -wx[0, i] * own.sin_theta[0, i] + wy[0, i] * own.cos_theta[0, i]
        c = (1 - sc.offsets[i] * kap_slot[i]) * dq[4, 0, 0] if i > 0 else 0.0
        xi = np.insert(x[i], len(x[i]) - 1, 0.0)  # the progress p before delta_s
        rate = np.asarray(problem.rate(xi, cmd[:, 0, i], [own.kappa[0, i], wt, wn, c])).ravel()
        expect = np.insert(fd[i], len(fd[i]) - 1, np.nan)
        keep = np.isfinite(expect)
        if i == 0:
            keep[-1] = False  # the leader's delta_s is 0 by definition
        np.testing.assert_allclose(rate[keep], expect[keep], rtol=1e-6, atol=1e-6)
    assert ca is not None


@pytest.mark.parametrize("name", ["line", "paper_dynamic", "paper_auv"])
def test_steady_input_holds_the_velocities(name: str) -> None:
    """u_ss(x) of the effort term against the S9 equations solved by hand for the force and
    torque that zero v' and r' (m_u u' = F + m_v v r - d_u(u), m_r r' = N + (m_u - m_v) u v
    - d_r(r) for the AUV; F = d_v v, N = d_r r for the dynamic unicycle; 0 kinematic)."""
    sc = SCENARIOS[name]
    ca = _casadi()
    problem = VehicleProblem(sc, MPCSettings())
    x = ca.SX.sym("x", problem.nx)
    u_ss = ca.Function("u_ss", [x], [problem.steady_input(ca, x)])
    m, ix = sc.vehicle, problem.ix
    for seed in range(3):
        x0 = np.random.default_rng(seed).normal(size=problem.nx)
        got = np.asarray(u_ss(x0)).ravel()
        if "sway" in ix:
            u, v, r = x0[ix["v"]], x0[ix["sway"]], x0[ix["r"]]
            expect = [m.d_u1 * u + m.d_u2 * abs(u) * u - m.m_v * v * r,
                      m.d_r1 * r + m.d_r2 * abs(r) * r - (m.m_u - m.m_v) * u * v]
        elif "r" in ix:
            expect = [m.d_v * x0[ix["v"]], m.d_r * x0[ix["r"]]]
        else:
            expect = [0.0, 0.0]
        np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-9)


def test_steady_effort_holds_a_dynamic_vehicle_on_its_path() -> None:
    """On the dynamic unicycle (S9) holding speed needs a steady force F = d_v v: charged as
    effort (``effort=absolute``, the default) it costs formation error for good; charged
    about the steady input (``effort=steady``) it does not."""
    sc = Scenario(name="dyn_line", path=Line(start=(0.0, 0.0), heading=0.0, length=400.0),
                  offsets=(0.0, 4.0), start=RandomStart(cross=(1.0, 1.0), heading=(0.0, 0.0)),
                  horizon=40.0, vehicle=SCENARIOS["paper_dynamic"].vehicle)
    tail = {}
    for spec in ("mpc:effort=steady", "mpc"):
        traj = _run(sc, spec)[0][0]
        assert not traj.terminated
        tail[spec] = float(np.mean(traj.formation_error[-50:]))
    assert tail["mpc:effort=steady"] < 0.2 * tail["mpc"]


# ------------------------------------------------------------------ closed loop
def _start(sc: Scenario, cross: float, heading: float) -> Scenario:
    return dataclasses.replace(sc, start=RandomStart(
        sigma0=sc.start.sigma0 if isinstance(sc.start, RandomStart) else (0.0, 0.0),
        along=(-1.0, 1.0), cross=(cross, cross), heading=(heading, heading)), horizon=30.0)


@pytest.mark.parametrize("name", ["line", "circle"])
@pytest.mark.parametrize("cross, heading", [(0.5, 0.1), (8.0, 1.2)])
def test_converges_from_small_and_large_errors(name: str, cross: float, heading: float) -> None:
    sc = _start(SCENARIOS[name], cross, heading)
    trajs, policy = _run(sc, "mpc")
    traj = trajs[0]
    assert not traj.terminated
    assert float(np.max(traj.formation_error[-1])) < 0.01
    assert policy.stats.failed <= len(policy.stats.times) // 50


@pytest.mark.parametrize("start", ["preset", "near"])
def test_converges_on_paper(start: str) -> None:
    sc = dataclasses.replace(SCENARIOS["paper"], horizon=80.0)
    if start == "near":  # both vehicles 0.5 m outside their circles, heading along them
        sc = dataclasses.replace(sc, start=dataclasses.replace(
            sc.start, positions=((50.5, 0.0), (57.5, 0.0)), headings=(math.pi / 2,) * 2,
            speeds=(1.0, 1.1)))
    trajs, _ = _run(sc, "mpc")
    traj = trajs[0]
    assert not traj.terminated
    assert float(np.max(traj.formation_error[-1])) < 0.01
    lyap = _run(sc, "lyapunov")[0][0]
    assert episode_metrics(traj)["formation_rms"] <= episode_metrics(lyap)["formation_rms"]


def test_oracle_removes_the_steady_cross_track_offset() -> None:
    """A 0.2 m/s cross current on a line: the paper's law keeps a steady offset of ~0.2 m
    (SPEC S8a); the MPC that knows the current removes it, the blind one does not."""
    sc = Scenario(name="cross_line", path=Line(start=(0.0, 0.0), heading=0.0, length=400.0),
                  offsets=(0.0,), start=RandomStart(cross=(2.0, 2.0), heading=(0.0, 0.0)),
                  horizon=80.0, conditions=CROSS)
    tail = {}
    for spec in ("lyapunov", "mpc", "mpc:current=blind"):
        traj = _run(sc, spec)[0][0]
        tail[spec] = float(np.mean(np.abs(traj.y_e[-100:])))
    assert 0.19 < tail["lyapunov"] < 0.22
    assert tail["mpc"] < 0.01
    assert tail["mpc:current=blind"] > 0.05


def test_respects_every_bound() -> None:
    """Tight limits (a quarter of the default acceleration and yaw rate): every planned
    command lies within its bound, the applied ones never reach past it, v stays in
    [0, v_max]."""
    sc = dataclasses.replace(SCENARIOS["sine"], name="tight",
                             limits=dataclasses.replace(SCENARIOS["sine"].limits, a_max=0.25,
                                                        r_max=0.25, v_max=1.8),
                             start=RandomStart(cross=(4.0, 4.0), heading=(1.0, 1.0)),
                             horizon=40.0)
    trajs, policy = _run(sc, "mpc")
    traj = trajs[0]
    assert np.all(np.abs(traj.accel) <= 0.25 + 1e-9)
    assert np.all(np.abs(traj.yaw_rate) <= 0.25 + 1e-9)
    assert np.all((traj.v >= 0.0) & (traj.v <= 1.8 + 1e-9))
    assert policy.stats.max_ratio <= 1.0 + 1e-6  # the solver's plans keep the bounds
    assert np.mean(traj.saturated) > 0.0  # the bounds were active: the test tests them


def test_real_time_on_paper_circle() -> None:
    """Solve times are recorded per solve, at the control period."""
    sc = dataclasses.replace(SCENARIOS["paper"], path=Circle(center=(0.0, 0.0), radius=50.0),
                             horizon=10.0)
    _, policy = _run(sc, "mpc")
    s = policy.stats.summary()
    assert s["solves"] == 2 * 50 + 2  # every 4 of 200 steps, two vehicles, a repeated first
    assert len(policy.stats.period_times) == 50  # per period: both vehicles' solves
    assert policy.problem.period == pytest.approx(0.2) and policy.problem.steps == 4
    assert 0.0 < s["median_s"] <= s["p99_s"] <= s["max_s"]


# ------------------------------------------------------------------ spec and misuse
@pytest.mark.parametrize("spec, words", [
    ("mpc:current=sideways", ["current", "sideways"]),
    ("mpc:foo=1", ["unknown", "foo"]),
    ("mpc:horizon=-1", ["horizon", "-1"]),
    ("mpc:period=x", ["period", "number"]),
])
def test_bad_specs_name_the_field(spec: str, words: list[str]) -> None:
    with pytest.raises(ValueError) as err:
        load_policy(spec, "line")
    for w in words:
        assert w in str(err.value)


def test_predict_without_the_state_feed_is_a_clear_error() -> None:
    policy = MPCController(SCENARIOS["line"])
    with pytest.raises(ValueError, match="attach"):
        policy.predict(np.zeros((3, 10)))
