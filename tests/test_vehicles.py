"""SPEC S9 vehicle models: parameters, open-loop behaviour against independent solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from coordpf_env.scenario import config_hash, get_scenario, scenario_dict
from coordpf_env.vehicles import AUV3DOF, DynamicUnicycle, Kinematic

# Prestero (2001), REMUS 100: propeller thrust X_prop = 3.86 N, axial drag X_u|u| = -1.62 kg/m;
# the thrust is the one that holds the vehicle's cruise, u = sqrt(3.86 / 1.62) = 1.54 m/s.
PRESTERO_THRUST = 3.86  # N
PRESTERO_CRUISE = 1.54  # m/s
# REMUS 100 top speed 2.5 m/s (manufacturer): our force_max = 10 N is sized to it.
REMUS_TOP_SPEED = 2.5  # m/s


def _remus_rhs(t: float, s: np.ndarray, force: float, torque: float) -> list[float]:
    """The test's own S9 manoeuvring equations with the REMUS numbers retyped (Prestero)."""
    u, v, r = s
    m, iz = 30.48, 3.45
    mu, mv, mr = m + 0.93, m + 35.5, iz + 4.88
    du = 1.62 * abs(u) * u
    dv = 42.9 * v + 1310.0 * abs(v) * v
    dr = 3.0 * r + 94.0 * abs(r) * r
    return [(force + mv * v * r - du) / mu,
            -(mu * u * r + dv) / mv,
            (torque + (mu - mv) * u * v - dr) / mr]


def _model_rhs(model: AUV3DOF):
    def f(t: float, s: np.ndarray, force: float, torque: float) -> list[float]:
        return [float(x) for x in model.rates(s[0], s[1], s[2], force, torque)]
    return f


def test_remus_steady_surge_matches_prestero() -> None:
    """Open loop from rest under Prestero's thrust: u -> 1.54 m/s (within 0.5 %)."""
    model = AUV3DOF()
    sol = solve_ivp(_model_rhs(model), (0.0, 200.0), [0.0, 0.0, 0.0],
                    args=(PRESTERO_THRUST, 0.0), rtol=1e-10, atol=1e-12)
    u_end = sol.y[0, -1]
    assert u_end == pytest.approx(math.sqrt(PRESTERO_THRUST / 1.62), rel=1e-6)
    assert u_end == pytest.approx(PRESTERO_CRUISE, rel=5e-3)
    assert model.top_speed() == pytest.approx(REMUS_TOP_SPEED, rel=0.02)


@pytest.mark.parametrize("torque", [0.2, -0.5, 1.0])
def test_remus_turn_matches_independent_equations(torque: float) -> None:
    """A turn under constant thrust and torque: the model's rates, integrated, agree with
    the test's own equations (solve_ivp) all along, and settle on the steady turn that
    fsolve finds from those equations."""
    model = AUV3DOF()
    t_eval = np.linspace(0.0, 120.0, 61)
    a = solve_ivp(_model_rhs(model), (0.0, 120.0), [1.0, 0.0, 0.0], args=(3.86, torque),
                  t_eval=t_eval, rtol=1e-10, atol=1e-12)
    b = solve_ivp(_remus_rhs, (0.0, 120.0), [1.0, 0.0, 0.0], args=(3.86, torque),
                  t_eval=t_eval, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.y, b.y, atol=1e-7)
    steady = fsolve(lambda s: _remus_rhs(0.0, s, 3.86, torque), a.y[:, -1], xtol=1e-12)
    np.testing.assert_allclose(a.y[:, -1], steady, atol=1e-6)
    u, v, r = steady
    assert np.sign(v) == -np.sign(r)  # the stern skids outward in a turn
    assert 5.0 < abs(math.hypot(u, v) / r) < 20.0  # finless hull: Munk moment tightens turns


def test_dynamic_unicycle_rates() -> None:
    m = DynamicUnicycle(mass=4.0, inertia=2.0, d_v=1.0, d_r=0.5)
    v_dot, r_dot = m.rates(np.array(2.0), np.array(0.4), np.array(6.0), np.array(1.0))
    assert v_dot == pytest.approx((6.0 - 2.0) / 4.0)
    assert r_dot == pytest.approx((1.0 - 0.2) / 2.0)
    assert m.top_speed() == pytest.approx(m.force_max / 1.0)


@pytest.mark.parametrize("cls, name, value, match", [
    (DynamicUnicycle, "mass", 0.0, r"DynamicUnicycle.mass = 0.0: must be a finite number in \(0"),
    (DynamicUnicycle, "d_v", -1.0, "DynamicUnicycle.d_v = -1.0"),
    (DynamicUnicycle, "force_max", math.inf, "DynamicUnicycle.force_max = inf"),
    (DynamicUnicycle, "inertia", "1", "DynamicUnicycle.inertia = '1'"),
    (AUV3DOF, "y_vdot", 5.0, r"AUV3DOF.y_vdot = 5.0: must be a finite number in \[-1e\+06, 0\]"),
    (AUV3DOF, "d_u2", -0.1, "AUV3DOF.d_u2 = -0.1"),
    (AUV3DOF, "torque_max", float("nan"), "AUV3DOF.torque_max = nan"),
    (AUV3DOF, "mass", True, "AUV3DOF.mass = True"),
])
def test_bad_parameters_name_the_field(cls: type, name: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(**{name: value})


def test_undamped_axis_refused() -> None:
    with pytest.raises(ValueError, match=r"AUV3DOF.d_r1 = 0.0: d_r1 \+ d_r2 must be > 0"):
        AUV3DOF(d_r1=0.0, d_r2=0.0)


def test_scenario_vehicle_field() -> None:
    sc = get_scenario("paper")
    assert isinstance(sc.vehicle, Kinematic)
    assert config_hash(sc) == "b0d86bf22fdd"  # kinematic scenarios keep their hashes
    assert "vehicle" not in scenario_dict(sc)
    auv = get_scenario("paper", vehicle="auv3dof")
    assert auv.vehicle == AUV3DOF()
    assert scenario_dict(auv)["vehicle"]["type"] == "AUV3DOF"
    assert config_hash(auv) != config_hash(get_scenario("paper", vehicle=AUV3DOF(mass=31.0)))
    assert get_scenario("paper", vehicle="dynamic_unicycle").vehicle == DynamicUnicycle()
    with pytest.raises(ValueError, match="Scenario.vehicle = 'boat': must be a Kinematic"):
        get_scenario("paper", vehicle="boat")
    with pytest.raises(ValueError, match="top speed 1.1111 m/s must exceed the largest "
                                         "reference speed 1.6400 m/s"):
        get_scenario("paper", vehicle=AUV3DOF(force_max=2.0))
