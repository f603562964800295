"""Nonlinear model predictive control (CasADi, SQP): the oracle reference of the benchmark.

Coordination: **one problem per vehicle, on the leader's predicted sigma_1** (the S4
information structure). The leader's problem is pure path following; follower i predicts
the leader's target as the followers of S4 do, sigma_1(t + tau) = sigma_1 + int v_1^d
(the paper's sigma_1' ~ v_1^d), and steers towards its slot. A centralised problem over
the fleet would let the leader slow down for a lagging follower, which S4's star (the
leader hears nobody) rules out, and its size grows with N while N small problems of
6-8 states each solve in milliseconds: the per-vehicle problems keep the paper's
coordination and real time.

Model: the scenario's own vehicle model in the Frenet frame of the vehicle's target,
written with the project's equation functions, which CasADi traces as they are
(:func:`coordpf_env.frenet.error_rates` and :func:`~coordpf_env.frenet.target_speed` for
S2, :func:`coordpf_env.vehicles.unicycle_rates` / :func:`~coordpf_env.vehicles.auv_rates`
for S9; the AUV's errors are those of its flow frame, as the env's): states
(s_e, y_e, psi_e, v[, r[, sway]], p, delta_s) with p the target's progress along its
own path since the solve and delta_s the S4 error, whose rate is
(1 - d kappa(sigma_1 + b)) v_1^d - s_dot. The own path's curvature, the slot speed and
the current (S8a; its components in the target's frame: ``oracle``; zero: ``blind``) are
parameters of each shooting interval, taken from the path at the target's progress
predicted by the previous plan (the first solve of an episode is repeated on its own
plan). Integration: RK4 steps of at most 0.1 s over each control period (the command
held), multiple shooting over ``horizon / period`` intervals, solved by SQP (exact
Hessian, CasADi's ``sqpmethod`` with its active-set QP solver ``qrqp``).

Objective per node: w_formation e_f^2 + w_cross y_e^2 + w_along s_e^2 +
w_heading (1 - cos psi_e) + w_coordination delta_s^2 + w_speed (s_dot - v_ref)^2 +
w_effort |(u - u_ref) / u_max|^2, with e_f^2 = (s_e - delta_s)^2 + y_e^2 for a
follower (the vehicle's offset from its slot, delta_s ahead of its target on its own
path; S7's formation error to first order in the curvature) and y_e^2 for the leader
(its distance to the path), s_dot the target's speed (S2), v_ref = v_1^d(t) for the
leader (so its target moves as the followers predict) and (1 - d kappa(slot)) v_1^d for
a follower (delta_s' = 0). The S2/S4 terms are light: in a current the vehicle sits
s_e = w_t / k1 ahead of its target at steady state (the target law is water-relative),
so a follower at its slot has delta_s = s_e != 0, and heavy S2/S4 terms would hold it
off its slot. u_ref is 0 (``effort=absolute``, the default: the command itself is
charged) or u_ss(x), the command that holds the velocity states of x steady
(``effort=steady``, :meth:`VehicleProblem.steady_input`: on the S9 models the surge
force that balances the damping at speed and the torque that holds the yaw rate; zero
for the kinematic model, where both modes coincide), so that holding a dynamic vehicle
on its path at speed costs nothing. The last node's error terms are weighted
``terminal`` times. Constraints: the
actuator bounds (S1: |a| <= a_max, |r| <= r_max and 0 <= v <= v_max; S9: |F| <= F_max,
|N| <= N_max), and the dynamics. Warm start: the previous plan shifted by one period
(primal and dual); where the SQP fails (large errors make the problem strongly
non-convex), IPOPT solves the same problem from the same guess.

What the controller reads: the observation (the errors, as every policy sees them,
measured under S8b, with the follower's delta_s from its received sigma_1 under S8d) and,
from the simulator state, its own target's sigma (the virtual target runs on board, S8b)
and, for ``oracle``, the water velocity (S8a). It does not model the actuator lag of
S8c. :meth:`MPCController.attach` gives it the state; ``coordpf eval`` and ``coordpf
bench`` attach it.

The control period may be a multiple of the env's step (the command is held over it):
``period`` is rounded to a whole number of steps (at least one).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coordpf_env.frenet import error_rates, target_speed
from coordpf_env.observation import observation_names, unpack
from coordpf_env.offset import offset_sample
from coordpf_env.scenario import Scenario
from coordpf_env.validate import Choice, Integer, Number, fail, spec, validate_fields
from coordpf_env.vehicles import AUV3DOF, DynamicUnicycle, Kinematic, auv_rates, unicycle_rates

CURRENT_MODES = ("oracle", "blind")
#: what the effort term charges: the command's deviation from the input that holds the
#: velocity states steady (``steady``), or the command itself (``absolute``)
EFFORT_MODES = ("steady", "absolute")
#: longest RK4 step of the prediction model [s] (each period takes the fewest such steps)
RK4_STEP_MAX = 0.1
_W = Number(0.0, 1e6, unit="")


@dataclass(frozen=True)
class MPCSettings:
    """Horizon, control period, cost weights and solver limits of the MPC.

    Attributes:
        horizon: prediction horizon [s], in (0, 60].
        period: control period [s] (rounded to a multiple of the env's dt), in (0, 10].
        current: ``oracle`` (the model knows the water velocity, S8a) or ``blind``.
        w_*: the weights of the objective (module docstring), each in [0, 1e6].
        effort: ``absolute`` (the effort term charges u; the default) or ``steady`` (it
            charges u - u_ss(x), u_ss the input that holds the velocity states steady at x).
        terminal: factor on the last node's error terms, in [0, 1e6].
        max_iter: SQP iterations per solve, 1..1000.
    """

    horizon: float = field(default=4.0, metadata=spec(Number(0.0, 60.0, lo_open=True,
                                                              unit="s")))
    period: float = field(default=0.2, metadata=spec(Number(0.0, 10.0, lo_open=True,
                                                             unit="s")))
    current: str = field(default="oracle", metadata=spec(Choice(CURRENT_MODES)))
    w_formation: float = field(default=1.0, metadata=spec(_W))
    w_cross: float = field(default=0.5, metadata=spec(_W))
    w_along: float = field(default=0.02, metadata=spec(_W))
    w_heading: float = field(default=0.1, metadata=spec(_W))
    w_coordination: float = field(default=0.02, metadata=spec(_W))
    w_speed: float = field(default=0.5, metadata=spec(_W))
    w_effort: float = field(default=0.05, metadata=spec(_W))
    effort: str = field(default="absolute", metadata=spec(Choice(EFFORT_MODES)))
    terminal: float = field(default=5.0, metadata=spec(_W))
    max_iter: int = field(default=20, metadata=spec(Integer(1, 1000)))

    def __post_init__(self) -> None:
        validate_fields(self)


def _casadi() -> Any:
    import casadi as ca

    try:  # numpy functions of casadi values return casadi values (the equations use ufuncs)
        ca.GlobalOptions.setNumpyMode(-1)
    except AttributeError:  # pragma: no cover - casadi before 3.7
        pass
    return ca


class VehicleProblem:
    """The symbolic model, the NLP and its solver for the vehicles of one scenario.

    Args:
        scenario: the task (its vehicle model, k1, dt, substeps, limits).
        settings: the MPC settings.
    """

    def __init__(self, scenario: Scenario, settings: MPCSettings) -> None:
        ca = _casadi()
        self.scenario, self.settings = scenario, settings
        model = scenario.vehicle
        self.model = model
        self.steps = max(1, int(round(settings.period / scenario.dt)))  # env steps per period
        self.period = self.steps * scenario.dt
        self.m = max(1, int(round(settings.horizon / self.period)))  # shooting intervals
        self.h = scenario.dt / scenario.substeps
        self.sub = self.steps * scenario.substeps
        lim = scenario.limits
        if isinstance(model, Kinematic):
            self.names: tuple[str, ...] = ("s_e", "y_e", "psi_e", "v", "p", "delta_s")
            self.u_max = (lim.a_max, lim.r_max)
        else:
            extra = ("r", "sway") if isinstance(model, AUV3DOF) else ("r",)
            self.names = ("s_e", "y_e", "psi_e", "v", *extra, "p", "delta_s")
            self.u_max = model.input_bounds()
        self.nx = len(self.names)
        self.ix = {n: k for k, n in enumerate(self.names)}
        self.rk_steps = max(1, math.ceil(self.period / RK4_STEP_MAX - 1e-9))
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", 2)
        #: per interval: own-path curvature, current along/across the path [m/s], the
        #: follower's slot speed (1 - d kappa(slot)) v_1^d [m/s]
        geo = ca.SX.sym("geo", 4)
        f = ca.Function("f", [x, u, geo], [self.rates(ca, x, u, geo)])
        h = self.period / self.rk_steps
        xk = x
        for _ in range(self.rk_steps):  # RK4, the command held over the period
            k1 = f(xk, u, geo)
            k2 = f(xk + 0.5 * h * k1, u, geo)
            k3 = f(xk + 0.5 * h * k2, u, geo)
            k4 = f(xk + h * k3, u, geo)
            xk = xk + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.step = ca.Function("step", [x, u, geo], [xk])
        self.rate = f
        self._build_nlp(ca)

    # ------------------------------------------------------------------ model
    def flow(self, ca: Any, x: Any) -> tuple[Any, Any]:
        """(course error, speed) of the S2 errors: psi_e and v, or for the AUV the flow
        frame's psi_e + beta and v_t = |(u, sway)| (S9)."""
        ix = self.ix
        psi_e, v = x[ix["psi_e"]], x[ix["v"]]
        if not isinstance(self.model, AUV3DOF):
            return psi_e, v
        sway = x[ix["sway"]]
        return psi_e + ca.atan2(sway, v), ca.sqrt(v * v + sway * sway + 1e-12)

    def target_speed(self, ca: Any, x: Any) -> Any:
        """The target's speed s_dot = k1 s_e + v_t cos(course error) (S2) at state x."""
        course, v_t = self.flow(ca, x)
        return target_speed(x[self.ix["s_e"]], v_t, ca.cos(course), self.scenario.k1)

    def rates(self, ca: Any, x: Any, u: Any, geo: Any) -> Any:
        """dx/dt of the prediction model (module docstring): S2 + the S9 model's rates, with
        ``geo`` = (kappa, w_t, w_n, c) of the interval."""
        ix, sc, m = self.ix, self.scenario, self.model
        s_e, y_e, psi_e, v = x[ix["s_e"]], x[ix["y_e"]], x[ix["psi_e"]], x[ix["v"]]
        kappa, w_t, w_n, c = geo[0], geo[1], geo[2], geo[3]
        course, v_t = self.flow(ca, x)
        r = x[ix["r"]] if "r" in ix else u[1]
        s_dot = target_speed(s_e, v_t, ca.cos(course), sc.k1)
        se_dot, ye_dot, _ = error_rates(s_e, y_e, course, v_t, 0.0, kappa, s_dot)
        _, _, psi_dot = error_rates(s_e, y_e, psi_e, v, r, kappa, s_dot)  # r - kappa s_dot
        rows = [se_dot + w_t, ye_dot + w_n, psi_dot]
        if isinstance(m, Kinematic):
            rows.append(u[0])
        elif isinstance(m, DynamicUnicycle):
            rows.extend(unicycle_rates(v, r, u[0], u[1], m.mass, m.inertia, m.d_v, m.d_r))
        else:
            u_dot, sway_dot, r_dot = auv_rates(v, x[ix["sway"]], r, u[0], u[1],
                                               *m.kernel_params())
            rows.extend([u_dot, r_dot, sway_dot])
        rows.extend([s_dot, c - s_dot])
        return ca.vertcat(*rows)

    def steady_input(self, ca: Any, x: Any) -> Any:
        """u_ss(x): the command that holds the velocity states of x steady (their rates
        zero). The kinematic model's velocity state v has rate a, so u_ss = (0, 0) (the yaw
        rate r is a command, not a state); the S9 models are affine in (F, N), so
        u_ss = -B^-1 f(x, 0) with B = df/du of the actuated rows (v and r: the surge force
        that balances the damping at speed, the torque that holds the yaw rate)."""
        if isinstance(self.model, Kinematic):
            return ca.DM.zeros(2)
        rows = [self.ix["v"], self.ix["r"]]
        u = ca.SX.sym("u", 2)
        f = self.rates(ca, x, u, ca.DM.zeros(4))[rows]
        f0 = ca.substitute(f, u, ca.DM.zeros(2))
        return ca.solve(ca.jacobian(f, u), -f0)

    # ------------------------------------------------------------------ NLP
    def _build_nlp(self, ca: Any) -> None:
        s, m, nx = self.settings, self.m, self.nx
        ix = self.ix
        X = ca.SX.sym("X", nx, m + 1)
        U = ca.SX.sym("U", 2, m)
        # parameters: x0, per interval (kappa, w_t, w_n, c) and v_ref, the follower flag
        x0 = ca.SX.sym("x0", nx)
        geo = ca.SX.sym("geo", 4, m)
        vref = ca.SX.sym("vref", m)
        fol = ca.SX.sym("follower")
        params = ca.vertcat(x0, ca.vec(geo), vref, fol)
        cons = [X[:, 0] - x0]
        cost = 0
        umax = self.u_max
        for k in range(m):
            cons.append(X[:, k + 1] - self.step(X[:, k], U[:, k], geo[:, k]))
            xn = X[:, k + 1]
            s_e, y_e, psi_e, ds = (xn[ix["s_e"]], xn[ix["y_e"]], xn[ix["psi_e"]],
                                   xn[ix["delta_s"]])
            s_dot = self.target_speed(ca, xn)
            e_f = fol * ((s_e - ds) ** 2 + y_e**2) + (1 - fol) * y_e**2
            err = (s.w_formation * e_f + s.w_cross * y_e**2 + s.w_along * s_e**2
                   + s.w_heading * (1 - ca.cos(psi_e)) + s.w_coordination * fol * ds**2
                   + s.w_speed * (s_dot - vref[k]) ** 2)
            cost += (s.terminal if k == m - 1 else 1.0) * err
            du = U[:, k] - self.steady_input(ca, X[:, k]) if s.effort == "steady" else U[:, k]
            cost += s.w_effort * ((du[0] / umax[0]) ** 2 + (du[1] / umax[1]) ** 2)
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        nlp = {"x": w, "p": params, "f": cost, "g": ca.vertcat(*cons)}
        # SQP (exact Hessian, regularised to convex QPs) with CasADi's active-set QP solver:
        # warm-started, a few iterations per control period; IPOPT (interior point, about
        # 8x slower here) takes over from the same guess where the SQP fails
        opts = {"qpsol": "qrqp", "max_iter": s.max_iter, "tol_pr": 1e-6, "tol_du": 1e-4,
                "convexify_strategy": "regularize", "print_header": False,
                "print_iteration": False, "print_time": False, "print_status": False,
                "error_on_fail": False,
                "qpsol_options": {"print_iter": False, "print_header": False,
                                  "error_on_fail": False}}
        self.solver = ca.nlpsol("mpc", "sqpmethod", nlp, opts)
        self.fallback = ca.nlpsol("mpc_ipopt", "ipopt", nlp, {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": 200, "ipopt.tol": 1e-6, "error_on_fail": False})
        n_w = nx * (m + 1) + 2 * m
        lbw, ubw = np.full(n_w, -np.inf), np.full(n_w, np.inf)
        xs = np.arange(nx * (m + 1)).reshape(m + 1, nx)  # column-major vec of X: node-major
        if isinstance(self.model, Kinematic):  # S1: 0 <= v <= v_max after the first node
            lbw[xs[1:, ix["v"]]] = 0.0
            ubw[xs[1:, ix["v"]]] = self.scenario.limits.v_max
        us = nx * (m + 1) + np.arange(2 * m).reshape(m, 2)
        for j in range(2):
            lbw[us[:, j]], ubw[us[:, j]] = -umax[j], umax[j]
        self.lbw, self.ubw = lbw, ubw
        self.n_g = nx * (m + 1)
        self.x_index, self.u_index = xs, us

    def solve(self, params: np.ndarray, guess: np.ndarray, lam_x: np.ndarray | None,
              lam_g: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """One NLP solve: (w, lam_x, lam_g, status) with status 0: the SQP converged,
        1: IPOPT did after the SQP failed, 2: neither (w is IPOPT's last iterate)."""
        kw: dict[str, Any] = {"x0": guess, "p": params, "lbx": self.lbw, "ubx": self.ubw,
                              "lbg": 0.0, "ubg": 0.0}
        if lam_x is not None and lam_g is not None:
            kw["lam_x0"], kw["lam_g0"] = lam_x, lam_g
        status = 0
        sol = self.solver(**kw)
        if not self.solver.stats()["success"]:
            kw.pop("lam_x0", None)
            kw.pop("lam_g0", None)
            sol = self.fallback(**kw)
            status = 1 if self.fallback.stats()["success"] else 2
        return (np.asarray(sol["x"]).ravel(), np.asarray(sol["lam_x"]).ravel(),
                np.asarray(sol["lam_g"]).ravel(), status)


@dataclass
class Plan:
    """One observation row's MPC memory: its last solution and the command it holds."""

    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    action: np.ndarray  # (2,) normalised command held over the period
    count: int = 0  # env steps since the last solve


@dataclass
class MPCMemory:
    """The policy state: the plans of the rows (None until a row's first solve)."""

    plans: list[Plan | None]


@dataclass
class SolveStats:
    """Per-solve wall times [s] and how many solves did not converge."""

    times: list[float] = field(default_factory=list)
    #: per control period of one world: the wall time of all its vehicles' solves [s]
    period_times: list[float] = field(default_factory=list)
    #: solves IPOPT finished after the SQP failed, and solves neither finished
    fallback: int = 0
    failed: int = 0
    #: the largest |command / bound| of any plan (<= 1: the solver kept the bounds)
    max_ratio: float = 0.0

    def summary(self) -> dict[str, float]:
        t = np.asarray(self.times) if self.times else np.zeros(1)
        per = np.asarray(self.period_times) if self.period_times else np.zeros(1)
        return {"solves": len(self.times), "fallback": self.fallback, "failed": self.failed,
                "median_s": float(np.median(t)), "p99_s": float(np.percentile(t, 99)),
                "max_s": float(np.max(t)), "period_median_s": float(np.median(per)),
                "period_p99_s": float(np.percentile(per, 99)), "max_ratio": self.max_ratio}


class MPCController:
    """The NMPC policy for one scenario (module docstring).

    Args:
        scenario: the task.
        settings: horizon, period, weights, solver limits.
    """

    def __init__(self, scenario: Scenario, settings: MPCSettings | None = None) -> None:
        self.scenario = scenario
        self.settings = settings if settings is not None else MPCSettings()
        self.problem = VehicleProblem(scenario, self.settings)
        self.names = observation_names(scenario)
        self.n = scenario.n_vehicles
        self.d = np.asarray(scenario.offsets, dtype=np.float64)
        self.b = np.asarray(scenario.along_offsets, dtype=np.float64)
        self.stats = SolveStats()
        self._source: Callable[[], Any] | None = None
        self._core: Any = None

    # ------------------------------------------------------------------ state feed
    def attach(self, core: Any, state: Callable[[], Any]) -> None:
        """Give the controller the simulator: ``core`` (a :class:`~coordpf_env.core.FleetCore`
        of the scenario) and ``state()``, the current :class:`~coordpf_env.core.FleetState`
        of the worlds whose observations :meth:`predict` gets."""
        self._core, self._source = core, state

    # ------------------------------------------------------------------ geometry
    def _own_sigma(self, sigma: np.ndarray, d: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """Baseline parameters whose own-path arc lengths are s_i(sigma) + ds (Newton, S3a)."""
        path, theta0 = self.scenario.path, self.scenario.path.theta0
        start = offset_sample(path.evaluate(sigma), sigma, d, theta0).arc_length
        target = start + ds
        out = sigma + ds
        for _ in range(4):
            own = offset_sample(path.evaluate(out), out, d, theta0)
            out = out + (target - own.arc_length) / own.stretch
        return out

    def _parameters(self, rows: np.ndarray, obs: Any, state: Any, x0: np.ndarray,
                    progress: np.ndarray) -> np.ndarray:
        """The parameter vectors (len(rows), P) of the rows' problems at ``state``, with the
        geometry taken at the targets' predicted own-path ``progress`` (len(rows), m) [m]."""
        pb, sc, path = self.problem, self.scenario, self.scenario.path
        w_idx, veh = rows // self.n, rows % self.n
        d = self.d[veh]
        sigma = state.q[4, w_idx, veh]
        sig = self._own_sigma(np.repeat(sigma[:, None], pb.m, 1), d[:, None], progress)
        own = offset_sample(path.evaluate(sig), sig, d[:, None], path.theta0)
        wt, wn = np.zeros_like(sig), np.zeros_like(sig)
        realised = self._core.realised if self._core is not None else None
        if (self.settings.current == "oracle" and realised is not None
                and realised.current_field is not None):
            aux = {k: v[w_idx] for k, v in state.aux.items()}
            # S8a at the target's predicted positions, displaced to the vehicle's cross-track
            y_e = obs.y_e[:, None]
            wx, wy = realised.current(aux, own.x - y_e * own.sin_theta,
                                      own.y + y_e * own.cos_theta)
            wt = wx * own.cos_theta + wy * own.sin_theta
            wn = -wx * own.sin_theta + wy * own.cos_theta
        # the follower's slot speed on the predicted sigma_1 (S4), at the intervals' middles
        t0 = state.t[w_idx][:, None]
        t_mid = t0 + (np.arange(pb.m) + 0.5) * pb.period
        lead = sc.leader_speed
        v1 = np.broadcast_to(lead.value(t_mid), t_mid.shape)
        follower = veh > 0
        slot0 = self._own_sigma(sigma, d, np.where(follower, obs.delta_s, 0.0))
        slot = slot0[:, None] + np.broadcast_to(lead.distance(t0, t_mid), t_mid.shape)
        c = np.where(follower[:, None], (1.0 - d[:, None] * path.evaluate(slot).kappa) * v1,
                     0.0)
        vref = np.where(follower[:, None], c, v1)
        geo = np.stack([own.kappa, wt, wn, c], axis=1)  # (rows, 4, m)
        geo = np.transpose(geo, (0, 2, 1)).reshape(len(rows), -1)  # column-major vec
        return np.concatenate([x0, geo, vref, follower.astype(np.float64)[:, None]], axis=1)

    def _progress(self, w: np.ndarray) -> np.ndarray:
        """The plan's own-path progress at the intervals' middles [m]."""
        pb = self.problem
        p = w[pb.x_index[:, pb.ix["p"]]]
        return 0.5 * (p[:-1] + p[1:])

    def _initial(self, o: Any) -> np.ndarray:
        """The rows' initial prediction states from their observations."""
        ix = self.problem.ix
        x0 = np.zeros((o.s_e.shape[0], self.problem.nx))
        x0[:, ix["s_e"]], x0[:, ix["y_e"]], x0[:, ix["psi_e"]] = o.s_e, o.y_e, o.psi_e
        x0[:, ix["v"]] = o.v
        if "r" in ix:
            x0[:, ix["r"]] = o.r
        if "sway" in ix:  # S9 AUV: body heading error and surge from course, v_t and beta
            x0[:, ix["psi_e"]] = o.psi_e - o.beta
            x0[:, ix["v"]] = o.v * np.cos(o.beta)
            x0[:, ix["sway"]] = o.sway
        x0[:, ix["delta_s"]] = o.delta_s
        return x0

    # ------------------------------------------------------------------ warm start
    def _guess(self, plan: Plan | None, x0: np.ndarray) -> tuple[np.ndarray, Any, Any]:
        pb = self.problem
        ix = pb.ix
        if plan is None:
            xs = np.tile(x0, (pb.m + 1, 1))
            t = np.arange(pb.m + 1) * pb.period
            xs[:, ix["p"]] = max(float(x0[ix["v"]]), 0.1) * t
            w = np.concatenate([xs.ravel(), np.zeros(2 * pb.m)])
            return w, None, None
        xs = plan.w[: pb.nx * (pb.m + 1)].reshape(pb.m + 1, pb.nx)
        us = plan.w[pb.nx * (pb.m + 1):].reshape(pb.m, 2)
        xs = np.vstack([xs[1:], xs[-1:]])
        xs[:, ix["p"]] -= xs[0, ix["p"]]
        turn = 2.0 * math.pi * np.round((x0[ix["psi_e"]] - xs[0, ix["psi_e"]]) / (2 * math.pi))
        xs[:, ix["psi_e"]] += turn
        xs[0] = x0
        us = np.vstack([us[1:], us[-1:]])
        return np.concatenate([xs.ravel(), us.ravel()]), plan.lam_x, plan.lam_g

    # ------------------------------------------------------------------ policy
    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, MPCMemory]:
        """Policy interface: normalised actions (n, 2) and the rows' plans (the state).

        Rows are world-major, vehicles in agent order (as the episode loop stacks them);
        a row solves at its first step and then every ``period``, holding its command
        in between.
        """
        if self._source is None:
            raise ValueError("the mpc policy reads its targets' sigma (and, as the oracle, the "
                             "current) from the simulator: call attach(core, state) first "
                             "(coordpf eval and coordpf bench do)")
        obs = np.asarray(observation, dtype=np.float64)
        rows_n = obs.shape[0]
        if obs.ndim != 2 or rows_n % self.n:
            raise fail("MPCController.predict observation", obs.shape,
                       f"must be (W * {self.n}, {len(self.names)}) rows of whole worlds")
        memory = state if isinstance(state, MPCMemory) and len(state.plans) == rows_n \
            else MPCMemory([None] * rows_n)
        if episode_start is not None:
            for r in np.flatnonzero(np.asarray(episode_start)):
                memory.plans[r] = None
        due = np.array([p is None or p.count >= self.problem.steps for p in memory.plans])
        actions = np.zeros((rows_n, 2), dtype=np.float32)
        if due.any():
            rows = np.flatnonzero(due)
            o = unpack(obs[rows], self.names)
            x0 = self._initial(o)
            guesses = [self._guess(memory.plans[r], x0[k]) for k, r in enumerate(rows)]
            world = self._source()
            progress = np.stack([self._progress(g[0]) for g in guesses])
            params = self._parameters(rows, o, world, x0, progress)
            spent = np.zeros(rows_n // self.n)
            for k, r in enumerate(rows):
                t0 = time.perf_counter()
                fresh = memory.plans[r] is None
                plan = self._solve(guesses[k], params[k])
                if fresh:  # a first solve: again, with the geometry along its own plan
                    redo = self._parameters(rows[k:k + 1], _row(o, k), world, x0[k:k + 1],
                                            self._progress(plan.w)[None])
                    plan = self._solve((plan.w, plan.lam_x, plan.lam_g), redo[0])
                memory.plans[r] = plan
                spent[r // self.n] += time.perf_counter() - t0
            self.stats.period_times.extend(spent[np.unique(rows // self.n)].tolist())
        for row, held in enumerate(memory.plans):
            assert held is not None
            actions[row] = held.action
            held.count += 1
        return actions, memory

    def _solve(self, guess: tuple[np.ndarray, Any, Any], params: np.ndarray) -> Plan:
        pb = self.problem
        w0, lam_x, lam_g = guess
        t0 = time.perf_counter()
        w, lx, lg, status = pb.solve(params, w0, lam_x, lam_g)
        self.stats.times.append(time.perf_counter() - t0)
        if not np.all(np.isfinite(w)):
            status = 2
            w, lx, lg = w0, np.zeros_like(w0), np.zeros(pb.n_g)
        self.stats.fallback += status == 1
        self.stats.failed += status == 2
        self.stats.max_ratio = max(self.stats.max_ratio,
                                   float(np.max(np.abs(w[pb.u_index] / np.asarray(pb.u_max)))))
        u0 = w[pb.u_index[0]]
        action = np.clip(u0 / np.asarray(pb.u_max), -1.0, 1.0).astype(np.float32)
        return Plan(w, lx, lg, action, 0)


def _row(o: Any, k: int) -> Any:
    """Row ``k`` of a named observation batch, as a batch of one."""
    return type(o)(*(None if f is None else f[k:k + 1] for f in o))


def settings_from_params(params: dict[str, str], spec_text: str) -> MPCSettings:
    """:class:`MPCSettings` from a spec's ``name=value`` parameters (``current`` is a word)."""
    fields = {f.name: f for f in dataclasses.fields(MPCSettings)}
    unknown = sorted(set(params) - set(fields))
    if unknown:
        raise ValueError(f"policy spec {spec_text!r}: unknown MPCSettings field(s) {unknown}; "
                         f"allowed: {sorted(fields)}")
    values: dict[str, Any] = {}
    for k, text in params.items():
        if k in ("current", "effort"):  # the word-valued settings
            values[k] = text
            continue
        try:
            num = float(text)
        except ValueError:
            raise ValueError(f"policy spec {spec_text!r}: {k} = {text!r}: must be a number") \
                from None
        values[k] = int(num) if k == "max_iter" and num.is_integer() else num
    try:
        return MPCSettings(**values)
    except ValueError as err:
        raise ValueError(f"policy spec {spec_text!r}: {err}") from None


def mpc_policy(scenario: Scenario, params: dict[str, str] | None = None,
               spec_text: str = "mpc") -> MPCController:
    """The MPC for a scenario, with the settings of a spec's parameters."""
    return MPCController(scenario, settings_from_params(params or {}, spec_text))
