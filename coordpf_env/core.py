"""The batched fleet simulator: W independent worlds of N vehicles, float64.

State per (world, vehicle): pose (x, y, psi), speed v (S1) and the baseline arc
length sigma of the vehicle's virtual target (S2). The core integrates sigma rather
than the target's own arc length s_i; the two are tied exactly by S3a
(s_i = sigma - d_i (theta(sigma) - theta(0))), which also gives the coordination
error in closed form (S4) with no path inversion in the loop.

Dynamics (one vector field for every vehicle):
    x' = v cos psi,  y' = v sin psi,  psi' = r,  v' = a,          (S1)
    sigma' = s_dot / (1 - d_i kappa(sigma)),  s_dot = k1 s_e + v cos psi_e   (S2, S3)
integrated by fixed-step RK4 with the command held over the control period,
``substeps`` sub-steps per period; v is kept in [0, v_max] (the acceleration is cut at
a bound it pushes against). The dynamic models of S9 have their own rates and speed
bounds (:mod:`coordpf_env.vehicles`).

Actions come in normalised, (W, N, 2) in [-1, 1] (:mod:`coordpf_env.actions`): the
compiled step clips them, passes them through the S8c actuator and scales them to the
physical commands, so physical commands exist only inside the step and in what it
reports (:class:`Commands`). The per-vehicle work runs compiled
(:mod:`coordpf_env.step_kernel`): this class holds the state, the bounds and the
per-step numpy bookkeeping of the S8 conditions, and calls the kernels; its
:meth:`FleetCore.evaluate` is the one producer of frames and observations. Every
method takes the leading (worlds, vehicles) shape; the single-world PettingZoo env,
the Gymnasium adapters and the vector envs are views of this.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from coordpf_env import step_kernel as SK
from coordpf_env.actions import input_scale
from coordpf_env.arraytypes import BoolArray, Float32Array, FloatArray, IntArray
from coordpf_env.coordination import coordination_error
from coordpf_env.graphs import RealisedGraph
from coordpf_env.observation import MINIMAL_NAMES, OBS_NAMES, Obs, observation_extras
from coordpf_env.offset import OffsetPath, OffsetSample, min_stretch, offset_sample
from coordpf_env.realised import Aux, Measurement, RealisedConditions
from coordpf_env.reward import PENALTIES, TERMS, max_penalty
from coordpf_env.scenario import FixedStart, RandomStart, Scenario
from coordpf_env.speed import ConstantSpeed
from coordpf_env.validate import WORLDS_MAX, Integer, check
from coordpf_env.vehicles import Kinematic

#: rows of FleetState.q: x, y, psi, v, sigma, then the rows the dynamic models add (S9):
#: yaw rate (both), sway speed (AUV)
X, Y, PSI, V, SIGMA, R, SWAY = SK.X, SK.Y, SK.PSI, SK.V, SK.SIGMA, SK.R, SK.SWAY
#: Observation bound on |delta_s| for open paths [m] (closed paths: half a lap).
DELTA_S_BOUND_OPEN = 100.0


@dataclass
class FleetState:
    """Simulator state. ``q`` has shape (5 + E, W, N): rows x, y, psi, v, sigma, then the
    E rows of the vehicle model (S9: r; r, sway for the AUV); v is the surge speed.

    ``aux`` holds the state of the operating conditions (S8; empty without them):
    arrays with the world axis first (see :mod:`coordpf_env.realised`). States are
    values: a step returns a new state and never changes the arrays of an old one.
    """

    q: FloatArray
    t: FloatArray  # (W,) time [s]
    steps: np.ndarray  # (W,) int64 control steps taken
    aux: Aux = field(default_factory=dict)

    def copy(self) -> FleetState:
        return FleetState(self.q.copy(), self.t.copy(), self.steps.copy(),
                          {k: v.copy() for k, v in self.aux.items()})

    @property
    def num_worlds(self) -> int:
        return int(self.q.shape[1])

    def assign(self, worlds: np.ndarray | slice | int, fresh: FleetState) -> None:
        """Overwrite ``worlds`` (a mask or index of W) with the worlds of ``fresh``, in
        place (``aux`` arrays are replaced, not written, so other states sharing them
        keep theirs)."""
        self.q[:, worlds] = fresh.q
        self.t[worlds] = fresh.t
        self.steps[worlds] = fresh.steps
        for k, v in fresh.aux.items():
            arr = self.aux[k].copy()
            arr[worlds] = v
            self.aux[k] = arr

    @staticmethod
    def concatenate(parts: Sequence[FleetState]) -> FleetState:
        """The worlds of ``parts``, in order, as one state."""
        return FleetState(np.concatenate([p.q for p in parts], axis=1),
                          np.concatenate([p.t for p in parts]),
                          np.concatenate([p.steps for p in parts]),
                          {k: np.concatenate([p.aux[k] for p in parts]) for k in parts[0].aux})


class Frame(NamedTuple):
    """Everything derived from a state at one instant, computed once per step."""

    obs: Obs  # the true quantities (float64, unclipped): reward, metrics, termination
    target_x: FloatArray
    target_y: FloatArray
    target_theta: FloatArray
    slot_x: FloatArray  # formation slot p(sigma_1 + b_i) + d_i n(sigma_1 + b_i)
    slot_y: FloatArray
    measured: Obs  # what the agent observes (S8b/S8d); ``obs`` itself without conditions
    formation_error: FloatArray  # S7 geometric formation error (W, N) [m]

    def splice(self, worlds: np.ndarray, fresh: Frame) -> Frame:
        """This frame with rows ``worlds`` taken from ``fresh`` (one row per world: e.g. the
        first frame of restarted worlds); a new frame, this one unchanged."""
        def put(mine: Any, theirs: Any) -> Any:
            if mine is None or theirs is None:
                return None
            out = mine.copy()
            out[worlds] = theirs
            return out

        def put_obs(mine: Obs, theirs: Obs) -> Obs:
            return Obs(*(put(a, b) for a, b in zip(mine, theirs, strict=True)))

        obs = put_obs(self.obs, fresh.obs)
        measured = obs if self.measured is self.obs else put_obs(self.measured, fresh.measured)
        x, y, theta, sx, sy = (put(a, b) for a, b in zip(self[1:6], fresh[1:6], strict=True))
        return Frame(obs, x, y, theta, sx, sy, measured,
                     put(self.formation_error, fresh.formation_error))


class Evaluation(NamedTuple):
    """A state's frame, its observation and the reward of the step that led to it."""

    frame: Frame
    obs: Float32Array  # (W, N, D) the clipped measured quantities
    terms: FloatArray  # (len(TERMS), W, N) the reward's terms, in coordpf_env.reward.TERMS order
    reward: FloatArray  # (W, N)
    terminated: BoolArray  # (W,)


class Commands(NamedTuple):
    """What the action rule made of one step's normalised actions (W, N)."""

    action: FloatArray  # (W, N, 2) the clipped normalised action (what the reward charges)
    clipped: IntArray  # (W, N) action components that were outside [-1, 1]
    accel: FloatArray  # (W, N) the applied physical commands (after the S8c actuator;
    yaw_rate: FloatArray  # S9: force [N], torque [N m])


class ObservationLayout(NamedTuple):
    """An observation layout as the compiled evaluation reads it."""

    rows: IntArray  # (D,) the quantity row (step_kernel.ROW) of each entry
    low: FloatArray  # (D,) float32-exact bounds
    high: FloatArray


class KernelConstants(NamedTuple):
    """A fleet's constants as the compiled step reads them."""

    fleet: FloatArray  # laid out by step_kernel.FLEET
    vehicles: FloatArray  # (step_kernel.VEHICLE_ROWS.size, N)


class FleetCore:
    """Batched simulator of one :class:`Scenario` over ``num_worlds`` worlds.

    Args:
        scenario: the task.
        num_worlds: W, the number of independent worlds stepped together.
    """

    def __init__(self, scenario: Scenario, num_worlds: int = 1) -> None:
        self.scenario = scenario
        self.num_worlds = check("num_worlds", num_worlds, Integer(1, WORLDS_MAX))
        self.n = scenario.n_vehicles
        self.path = scenario.path
        self.theta0 = self.path.theta0
        self.d = np.asarray(scenario.offsets, dtype=np.float64)  # (N,)
        self.b = np.asarray(scenario.along_offsets, dtype=np.float64)  # (N,)
        self.follower = np.arange(self.n) > 0
        self.leader_speed = scenario.leader_speed  # v_1^d(t), S4
        cond = scenario.conditions
        coord = scenario.coordination
        #: the S10 graph's packets and integral states, None for S4's star
        self.graph = (RealisedGraph(coord, self.n, scenario.dt, self.leader_speed,
                                    cond.link if cond is not None else None)
                      if not coord.is_star and self.n > 1 else None)
        if self.graph is not None and cond is not None and cond.link is not None:
            cond = dataclasses.replace(cond, link=None)  # the graph's edges carry it
        #: the operating conditions' stepping (S8), None in the ideal world
        self.realised = (RealisedConditions(cond, self.n, scenario.dt, self.leader_speed)
                         if cond is not None else None)
        #: optional observation fields appended after the base layout (S8d: ``aoi``; S9:
        #: ``r``, ``sway``, ``beta``; S10: the neighbour slots, last)
        self.extras = observation_extras(scenario)
        #: the full observation layout: base fields, then the extras
        self.obs_names: tuple[str, ...] = (*OBS_NAMES, *self.extras)
        #: the minimal layout (the paper's error space, then the extras)
        self.minimal_names: tuple[str, ...] = (*MINIMAL_NAMES, *self.extras)
        #: positions of the minimal layout's fields in the full one
        self.minimal_index = np.array([self.obs_names.index(n) for n in self.minimal_names])
        #: entries of the neighbour slots (S10: 3 K, appended after the compiled layout)
        self.neighbour_entries = 3 * (self.graph.slots_observed if self.graph is not None
                                      else 0)
        self.offset_paths = [OffsetPath(self.path, d, i) for i, d in enumerate(scenario.offsets)]
        self.lap = (np.array([p.length for p in self.offset_paths]) if self.path.closed else None)
        lim = scenario.limits
        self.a_max, self.r_max, self.v_max = lim.a_max, lim.r_max, lim.v_max
        #: the vehicle model (S9); the kinematic one keeps the S1 code path untouched
        self.vehicle = scenario.vehicle
        self.kinematic = isinstance(self.vehicle, Kinematic)
        self.rows = 5 + len(self.vehicle.extra_rows)
        #: physical magnitude of the two normalised action components
        self.input_max = input_scale(scenario)
        self._speed_bounds()
        low, high = self._observation_bounds()
        #: float32-exact observation bounds of the full layout (len(obs_names),)
        self.obs_low: FloatArray = low.astype(np.float32).astype(np.float64)
        self.obs_high: FloatArray = high.astype(np.float32).astype(np.float64)
        self._fixed_sigma = (self._project_fixed_start(scenario.start)
                             if isinstance(scenario.start, FixedStart) else None)
        self.kernel = self._kernel_constants()
        #: the compiled step's leading arguments: the path's arrays, then the fleet's
        self._fixed = (*self.path.kernel, *self.kernel)
        # the compiled evaluation writes every entry but the neighbour slots (appended)
        compiled = len(self.obs_names) - self.neighbour_entries
        rows = np.array([SK.ROW[n] for n in self.obs_names[:compiled]], dtype=np.int64)
        mi = self.minimal_index[:len(self.minimal_index) - self.neighbour_entries]
        self._layouts = {False: ObservationLayout(rows, self.obs_low[:compiled].copy(),
                                                  self.obs_high[:compiled].copy()),
                         True: ObservationLayout(rows[mi].copy(), self.obs_low[mi].copy(),
                                                 self.obs_high[mi].copy())}
        self._constant_leader: dict[int, tuple[FloatArray, FloatArray]] = {}

    def observation_layout(self, minimal: bool = False) -> ObservationLayout:
        """The full (or ``minimal``) observation layout the compiled evaluation reads."""
        return self._layouts[minimal]

    def _kernel_constants(self) -> KernelConstants:
        """The constants the compiled step reads (:data:`~coordpf_env.step_kernel.FLEET`,
        :data:`~coordpf_env.step_kernel.VEHICLE_ROWS`)."""
        sc = self.scenario
        current = sc.conditions.current if sc.conditions is not None else None
        kind, cp = current.kernel_params() if current is not None else (0, [])
        lag, rate = self.realised.actuator() if self.realised is not None else (0.0, 0.0)
        fleet = SK.FLEET.pack({
            "model": self.vehicle.code, "substep": sc.dt / sc.substeps,
            "substeps": sc.substeps, "target_gain": sc.k1, "coordination_gain": sc.k_v,
            "v_max": self.v_max, "theta0": self.theta0, "corridor": sc.corridor,
            "max_steps": sc.max_steps, "closed": float(self.lap is not None),
            "input_max": self.input_max, "lag_gain": lag, "rate_step": rate,
            "weights": [float(getattr(sc.reward, t)) for t in TERMS[:len(PENALTIES) + 1]],
            "scales": [p.scale for p in PENALTIES], "max_penalty": max_penalty(sc.reward),
            "current": kind, "vehicle_params": self.vehicle.kernel_params(),
            "current_params": cp})
        follower = self.graph.follower if self.graph is not None else self.follower
        vehicles = SK.VEHICLE_ROWS.pack_rows(
            {"offset": self.d, "slot": self.b, "follower": follower,
             "lap": self.lap if self.lap is not None else np.zeros(self.n)}, self.n)
        return KernelConstants(fleet, vehicles)

    def _speed_bounds(self) -> None:
        """The speed bounds every box is derived from (S1; S9: the model's
        :meth:`~coordpf_env.vehicles.VehicleModel.motion_bounds`, not ``limits.v_max``,
        since force and damping, not the limits, set a dynamic model's top speed).

        Each bound of a dynamic model is widened by its rate times the sub-step h (an RK4
        stage passes a bound by at most that). Sets ``surge_range`` (the state row v),
        ``speed_range`` (the observed speed: v_t), ``ground_speed`` (the largest
        water-relative speed |R(psi) [u, v]|) and ``model_bounds`` (the bounds of the S9
        observation fields r, sway, beta).
        """
        sc = self.scenario
        h = sc.dt / sc.substeps
        self.model_bounds: dict[str, float] = {}
        if self.kinematic:  # S1: v in [0, v_max]; an RK4 stage passes v_max by a_max h
            self.surge_range = self.speed_range = (0.0, self.v_max)
            self.ground_speed = self.v_max + self.a_max * h
            return
        b = self.vehicle.motion_bounds(self.v_max)  # every start speed is <= v_max
        surge = b.speed + b.speed_rate * h
        self.surge_range = (-surge, surge)  # a reversing thrust drives it backwards
        self.model_bounds = {"r": b.yaw_rate + b.yaw_accel * h, "beta": math.pi}
        if "sway" in self.vehicle.extra_rows:
            sway = b.sway + b.sway_rate * h
            self.model_bounds["sway"] = sway
            self.ground_speed = math.hypot(surge, sway)
            self.speed_range = (0.0, self.ground_speed)  # v_t = |(u, v)|
        else:
            self.ground_speed = surge
            self.speed_range = self.surge_range  # the unicycle's v_t is its signed v

    # ------------------------------------------------------------------ start
    def _project_fixed_start(self, start: FixedStart) -> FloatArray:
        return np.array([p.project(*q) for p, q in zip(self.offset_paths, start.positions,
                                                        strict=True)])

    def initial_state(self, rng: np.random.Generator, num_worlds: int | None = None) -> FleetState:
        """Initial conditions of ``num_worlds`` (default W) worlds, drawn from ``rng``."""
        w = self.num_worlds if num_worlds is None else num_worlds
        n = self.n
        st = self.scenario.start
        q = np.zeros((self.rows, w, n))  # dynamic models start with r = sway = 0
        if isinstance(st, FixedStart):
            assert self._fixed_sigma is not None
            q[X] = np.array(st.positions)[:, 0]
            q[Y] = np.array(st.positions)[:, 1]
            q[PSI] = st.headings
            q[V] = st.speeds
            q[SIGMA] = self._fixed_sigma
        else:
            assert isinstance(st, RandomStart)
            sigma1 = rng.uniform(*st.sigma0, size=(w, 1))
            along = rng.uniform(*st.along, size=(w, n)) * self.follower
            cross = rng.uniform(*st.cross, size=(w, n))
            heading = rng.uniform(*st.heading, size=(w, n))
            q[V] = rng.uniform(*st.speed, size=(w, n))
            q[SIGMA] = sigma1 + self.b + along
            tgt = self.targets(q[SIGMA])
            q[X] = tgt.x - cross * tgt.sin_theta
            q[Y] = tgt.y + cross * tgt.cos_theta
            q[PSI] = tgt.theta + heading
        aux = (self.realised.initial(rng, w, q[SIGMA][:, 0]) if self.realised is not None
               else {})
        if self.graph is not None:
            aux.update(self.graph.initial(rng, w, q[SIGMA] - self.b))
        return FleetState(q, np.zeros(w), np.zeros(w, dtype=np.int64), aux)

    def reset_worlds(self, state: FleetState, mask: np.ndarray, rng: np.random.Generator) -> None:
        """Re-draw the worlds where ``mask`` (W,) is true, in place."""
        k = int(np.count_nonzero(mask))
        if k == 0:
            return
        state.assign(mask, self.initial_state(rng, k))

    # ------------------------------------------------------------------ geometry
    def targets(self, sigma: FloatArray) -> OffsetSample:
        """Each vehicle's own-path geometry at baseline arc lengths ``sigma`` (W, N)."""
        return offset_sample(self.path.evaluate(sigma), sigma, self.d, self.theta0)

    # ------------------------------------------------------------------ dynamics
    def derivative(self, q: FloatArray, accel: FloatArray, yaw_rate: FloatArray,
                   aux: Aux | None = None, sensed: Measurement | None = None) -> FloatArray:
        """The vector field dq/dt (rows, W, N) at state rows ``q`` under held physical
        commands (S1: acceleration and yaw rate; S9: force and torque), as each RK4 stage
        of :meth:`step` evaluates it (the compiled :func:`coordpf_env.step_kernel.derivative`).

        ``aux``: the conditions' state, for the current (S8a); ``sensed``: measurement
        errors held over the step (S8b: the on-board rabbit integrates measured errors).
        """
        qq = np.ascontiguousarray(q, dtype=np.float64)
        shape = qq.shape[1:]
        a = np.ascontiguousarray(np.broadcast_to(accel, shape), dtype=np.float64)
        r = np.ascontiguousarray(np.broadcast_to(yaw_rate, shape), dtype=np.float64)
        out = np.empty_like(qq)
        fleet, vehicles = self.kernel
        if (self.realised is not None and self.realised.current_field is not None
                and aux is not None):
            drift = self.realised.drift(aux, shape[0])
        else:  # no drift given: the field without its current
            drift = SK.NO_DRIFT
            fleet = fleet.copy()
            fleet[SK.CURRENT] = 0.0
        SK.derivative(*self.path.kernel, fleet, vehicles, qq, a, r, sensed is not None,
                      self._measurement(sensed), drift, out)
        return out

    def _measurement(self, m: Measurement | None) -> FloatArray:
        """The kernels' (5, W, N) measurement errors: x, y, cos e_psi, sin e_psi, v."""
        if m is None:
            return SK.NO_MEASUREMENT
        return np.stack([m.x, m.y, m.cos_psi, m.sin_psi, m.v])

    def step(self, state: FleetState, action: FloatArray) -> tuple[FleetState, Commands]:
        """Advance every world by one control period under the normalised ``action``
        (W, N, 2) (RK4, command held): the new state and what acted.

        The compiled :func:`coordpf_env.step_kernel.step` clips the action, passes it
        through the actuator (S8c; ``aux["applied"]`` then holds the applied normalised
        command) and scales it (S1: acceleration, yaw rate; S9: force, torque); the
        integration sees the current and the held measurement (S8a, S8b); then the
        conditions advance to the new boundary (S8a, S8d).
        """
        q = np.ascontiguousarray(state.q)
        w, n = q.shape[1], q.shape[2]
        act = np.empty((w, n, 2))
        a, r = np.empty((w, n)), np.empty((w, n))
        clipped = np.empty((w, n), dtype=np.int64)
        out = np.empty_like(q)
        t, steps = state.t + self.scenario.dt, state.steps + 1
        action = np.ascontiguousarray(action, dtype=np.float64)
        rc = self.realised
        if rc is None and self.graph is None:
            SK.step(*self._fixed, q, action, False, act, False,
                    SK.NO_MEASUREMENT, SK.NO_DRIFT, act, act, a, r, clipped, out)
            return FleetState(out, t, steps, state.aux), Commands(act, clipped, a, r)
        aux = dict(state.aux)
        actuated = rc is not None and rc.actuation is not None
        before = np.ascontiguousarray(aux["applied"]) if actuated else act
        applied = np.empty((w, n, 2)) if actuated else act
        m = rc.measurement_noise(aux, state.steps) if rc is not None else None
        drift = (rc.drift(aux, w) if rc is not None and rc.current_field is not None
                 else SK.NO_DRIFT)
        SK.step(*self._fixed, q, action, actuated, before, m is not None,
                self._measurement(m), drift, act, applied, a, r, clipped, out)
        if actuated:
            aux["applied"] = applied
        if rc is not None:
            aux = rc.advance(aux, t, steps, out[SIGMA][:, 0])
        if self.graph is not None:
            self._graph_step(state, aux, t, steps, out)
        return FleetState(out, t, steps, aux), Commands(act, clipped, a, r)

    def _graph_step(self, state: FleetState, aux: Aux, t: FloatArray, steps: np.ndarray,
                    out: FloatArray) -> None:
        """S10 after a step from ``state`` to rows ``out`` at ``t``, into ``aux``: the
        integral advanced by the Delta s each vehicle computed at the step's start from
        what it had received, then the edges' packets of the new state."""
        graph = self.graph
        assert graph is not None
        if graph.coordination.integral:
            aux["zeta"] = graph.integrate(state.aux["zeta"],
                                          self.graph_delta_s(state.q[SIGMA], state))
        graph.advance(aux, t, steps, out[SIGMA] - self.b)

    def graph_datum(self, sigma: FloatArray, state: FleetState
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """S10 at ``state`` with target parameters ``sigma`` (W, N): (the true datum c_i
        (W, N) from the in-neighbours' eta, the datum each vehicle computes from its
        packets, the age of its oldest in-neighbour packet [s])."""
        graph = self.graph
        assert graph is not None
        eta = sigma - self.b
        predicted, age = graph.received(state.aux, state.t)
        return (graph.datum(eta[:, graph.sender], eta), graph.datum(predicted, eta),
                graph.ages(age))

    def graph_delta_s(self, sigma: FloatArray, state: FleetState) -> FloatArray:
        """Delta s_i = s_i(c_i + b_i) - s_i(sigma_i) (W, N) from the received datum (S10)."""
        _, seen, _ = self.graph_datum(sigma, state)
        return coordination_error(self.targets(seen + self.b).arc_length,
                                  self.targets(sigma).arc_length, self.lap)

    def neighbour_observation(self, state: FleetState) -> FloatArray:
        """The neighbour slots (W, N, 3 K) of ``state`` (S10), unclipped: per in-edge
        i <- j, the coordination error s_i(eta_hat_j + b_i) - s_i(sigma_i) [m] (wrapped to
        a lap on a closed path), the held packet's age [s] and the normalised weight."""
        graph = self.graph
        assert graph is not None
        predicted, age = graph.received(state.aux, state.t)
        i = graph.receiver
        own = self.targets(state.q[SIGMA]).arc_length[:, i]
        sig = predicted + self.b[i]
        heard = offset_sample(self.path.evaluate(sig), sig, self.d[i], self.theta0).arc_length
        error = coordination_error(heard, own, self.lap[i] if self.lap is not None else None)
        return graph.neighbour_slots(error, age)

    def advance(self, state: FleetState, action: FloatArray, minimal: bool = False
                ) -> tuple[FleetState, Commands, Evaluation]:
        """One task step: :meth:`step` under the normalised ``action`` (W, N, 2), then
        :meth:`evaluate` of the new state with the reward of the clipped action. The
        ideal world (no S8 conditions) does both in one compiled call
        (:func:`coordpf_env.step_kernel.advance`).

        Returns (the new state, what acted, the new state's evaluation).
        """
        if self.realised is not None or self.graph is not None:
            new, cmd = self.step(state, action)
            return new, cmd, self.evaluate(new, cmd.action, minimal)
        q = np.ascontiguousarray(state.q)
        w, n = q.shape[1], q.shape[2]
        t, steps = state.t + self.scenario.dt, state.steps + 1
        v1, v1_dot = self.leader(t)
        rows, low, high = self._layouts[minimal]
        act = np.empty((w, n, 2))
        a, r = np.empty((w, n)), np.empty((w, n))
        truth = np.empty((SK.QUANTITIES, w, n))
        extra = np.empty((SK.EXTRA_ROWS, w, n))
        terms = np.empty((len(TERMS), w, n))
        reward = np.empty((w, n))
        clipped = np.empty((w, n), dtype=np.int64)
        out = np.empty_like(q)
        terminated = np.empty(w, dtype=np.bool_)
        obs = np.empty((w, n, rows.shape[0]), dtype=np.float32)
        SK.advance(*self._fixed, q, steps, np.ascontiguousarray(action, dtype=np.float64), v1,
                   v1_dot, rows, low, high, act, a, r, clipped, out, truth, extra, terms, reward,
                   terminated, obs)
        ev = Evaluation(self._frame(truth, truth, extra), obs, terms, reward, terminated)
        return FleetState(out, t, steps, state.aux), Commands(act, clipped, a, r), ev

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, state: FleetState, action: FloatArray | None = None,
                 minimal: bool = False) -> Evaluation:
        """The frame at ``state``, its observation and, given the clipped normalised
        ``action`` (W, N, 2) that led to it, the reward's terms; one compiled pass
        (:func:`coordpf_env.step_kernel.evaluate`), the one producer of frames and
        observations. Evaluate only the worlds you need: each world's evaluation is
        its own, so that of a few restarted worlds is that of their own state.

        A dynamic model's errors are those of its flow frame (S9: course psi_W = psi +
        beta and total speed v_t in place of psi and v), and its observation carries
        the model's fields (r; sway and beta for the AUV).

        ``Frame.obs`` holds the true quantities; ``Frame.measured`` what the agents
        observe: the same object in the ideal world, else computed from the measured
        pose (S8b) and the followers' predicted sigma_1 (S8d, with the age of
        information ``aoi``). ``minimal`` selects the minimal observation layout.
        """
        q = np.ascontiguousarray(state.q)
        w, n = q.shape[1], q.shape[2]
        v1, v1_dot = self.leader(state.t)  # the leader's desired speed and its rate (S4)
        rc = self.realised
        sensed = linked = False
        meas, sigma_hat, aoi = SK.NO_MEASUREMENT, SK.NO_LINK, SK.NO_LINK
        if rc is not None:
            m = rc.measurement_noise(state.aux, state.steps)
            if m is not None:
                sensed, meas = True, self._measurement(m)
            if rc.link is not None:
                linked = True
                sigma_hat, aoi = rc.received(state.aux, state.t)
        graphed = self.graph is not None
        datum, integral, pi = SK.NO_LINK, False, SK.NO_INTEGRAL
        if self.graph is not None:
            linked = True
            datum, sigma_hat, aoi = self.graph_datum(q[SIGMA], state)
            if self.graph.coordination.integral:
                integral = True
                pi = np.stack(self.graph.integral_terms(state.aux["zeta"]))
        truth = np.empty((SK.QUANTITIES, w, n))
        measured = np.empty((SK.QUANTITIES, w, n)) if sensed or linked else truth
        extra = np.empty((SK.EXTRA_ROWS, w, n))
        terms = np.empty((len(TERMS), w, n))
        reward = np.empty((w, n))
        terminated = np.empty(w, dtype=np.bool_)
        rows, low, high = self._layouts[minimal]
        obs = np.empty((w, n, rows.shape[0]), dtype=np.float32)
        rewarded = action is not None
        act = (np.ascontiguousarray(action, dtype=np.float64) if rewarded
               else SK.NO_ACTION)
        SK.evaluate(*self._fixed, q, state.steps, v1, v1_dot, sensed, meas,
                    linked, sigma_hat, aoi, graphed, datum, integral, pi, act, rewarded, rows,
                    low, high, truth, measured, extra, terms, reward, terminated, obs)
        if self.neighbour_entries:  # S10: the neighbour slots, clipped like the rest
            k = self.neighbour_entries
            slots = np.clip(self.neighbour_observation(state), self.obs_low[-k:],
                            self.obs_high[-k:])
            slots[terminated & ~np.isfinite(slots).all(axis=(1, 2))] = 0.0
            obs = np.concatenate([obs, slots.astype(np.float32)], axis=-1)
        return Evaluation(self._frame(truth, measured, extra), obs, terms, reward, terminated)

    def frame(self, state: FleetState) -> Frame:
        """The frame at ``state`` (:meth:`evaluate`'s): errors (S2), coordination (S4),
        reference speeds, targets, slots and the S7 formation error."""
        return self.evaluate(state).frame

    def leader(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """v_1^d(t) and its rate at times ``t`` (W,), as contiguous (W,) arrays (S4)."""
        w = t.shape[0]
        cached = self._constant_leader.get(w)
        if cached is not None:
            return cached
        tt = t[:, None]
        v1 = np.ascontiguousarray(np.broadcast_to(self.leader_speed.value(tt), (w, 1))[:, 0],
                                  dtype=np.float64)
        v1_dot = np.ascontiguousarray(np.broadcast_to(self.leader_speed.rate(tt), (w, 1))[:, 0],
                                      dtype=np.float64)
        if isinstance(self.leader_speed, ConstantSpeed):
            self._constant_leader[w] = (v1, v1_dot)
        return v1, v1_dot

    def _frame(self, truth: FloatArray, measured: FloatArray, extra: FloatArray) -> Frame:
        """The :class:`Frame` views of the kernels' quantity and extra rows."""
        fields = {name: truth[SK.ROW[name]] for name in self.vehicle.obs_fields}
        true_obs = Obs(**dict(zip(OBS_NAMES, truth, strict=False)), **fields)
        if measured is truth:
            seen = true_obs
        else:
            if "aoi" in self.extras:
                fields["aoi"] = measured[SK.ROW["aoi"]]
            seen = Obs(**dict(zip(OBS_NAMES, measured, strict=False)), **fields)
        return Frame(true_obs, extra[0], extra[1], extra[2], extra[3], extra[4], seen,
                     extra[5])

    # ------------------------------------------------------------------ episode
    def truncated(self, state: FleetState) -> np.ndarray:
        """(W,) bool: the horizon is reached."""
        return state.steps >= self.scenario.max_steps

    # ------------------------------------------------------------------ observation box
    def _observation_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Finite per-entry bounds of the full observation layout, from the scenario."""
        sc = self.scenario
        sig = self.path.sample_period()
        base = self.path.evaluate(sig)
        own = offset_sample(base, sig, self.d[:, None], self.theta0)
        kap = max(float(np.max(np.abs(own.kappa))) * 1.05, 0.01)
        dkap = max(float(np.max(np.abs(own.dkappa))) * 1.05, 0.01)
        pos = 2.0 * sc.corridor
        speed_lo, speed_hi = self.speed_range
        s_dot = sc.k1 * pos + max(-speed_lo, speed_hi)
        stretch_max = float(np.max(own.stretch))
        v1 = self.leader_speed
        ff = (float(np.max(np.abs(self.d[:, None] * base.dkappa))) * v1.max_speed**2
              + stretch_max * v1.max_rate)
        v_d_dot = ff + (2.0 / np.pi) * sc.k_v * (stretch_max * v1.max_speed + s_dot) + 1e-3
        if self.lap is not None:
            ds = float(np.max(self.lap)) / 2.0
        else:
            ds = DELTA_S_BOUND_OPEN
        v_d_dot += sc.coordination.k_i * ds  # S10: the integral's rate k_I Delta s
        high = np.array([pos, pos, np.pi, ds, speed_hi, kap, dkap, s_dot, self.v_max, v_d_dot])
        low = -high
        low[OBS_NAMES.index("v")] = speed_lo
        low[OBS_NAMES.index("v_d")] = 0.0
        extra_low, extra_high = [], []
        for name in self.extras:
            part = name.rsplit("_", 1)[-1] if name.startswith("nbr") else name
            if part in ("aoi", "age"):  # at most the episode (the first datum is known at 0)
                if self.graph is not None:
                    late = self.graph.max_age
                else:
                    link = sc.conditions.link if sc.conditions is not None else None
                    assert link is not None
                    late = link.latency + link.period
                extra_low.append(0.0)
                extra_high.append(sc.horizon + late + sc.dt)
            elif part == "ds":  # S10: a neighbour's coordination error, bounded as delta_s
                extra_low.append(-ds)
                extra_high.append(ds)
            elif part == "w":  # S10: a normalised weight
                extra_low.append(0.0)
                extra_high.append(1.0)
            else:  # S9 fields
                bound = self.model_bounds[name]
                extra_low.append(-bound)
                extra_high.append(bound)
        return np.concatenate([low, extra_low]), np.concatenate([high, extra_high])

    def position_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Float32-exact box ((x_lo, y_lo), (x_hi, y_hi)) [m] holding every vehicle's position.

        The intersection of two boxes, each holding every position an episode can reach:

        - start + drive: the start positions (every position a random start can draw)
          widened by the farthest drive of a horizon, (ground_speed + |w|_max) * horizon
          (``ground_speed`` of :meth:`_speed_bounds`: v_max + a_max h for S1, the
          model's motion bounds for S9; a current (S8a) adds at most its largest speed).
        - path + corridor: while an episode runs, each vehicle is within sqrt(2) *
          corridor of its target (|s_e|, |y_e| <= corridor), and the target's baseline
          arc length moves at |sigma'| <= (k1 (corridor + 2 step) + |v|_max) / min(1 - d
          kappa) (S2, S3), ``step`` one control period's drive. So the targets lie on the
          own paths sampled over the start sigma range widened by that rate times the
          horizon (a closed path: one lap covers it); the box of those samples, widened
          by sqrt(2) * corridor, one step (the terminating step's drive) and half the
          sample spacing, holds every vehicle.
        """
        sc = self.scenario
        current = sc.conditions.current if sc.conditions is not None else None
        speed = self.ground_speed + (current.max_speed() if current is not None else 0.0)
        step = speed * sc.dt
        spacing = 0.05
        st = sc.start
        if isinstance(st, FixedStart):
            assert self._fixed_sigma is not None
            pts = np.array(st.positions, dtype=np.float64)
            start_lo, start_hi = pts.min(axis=0), pts.max(axis=0)
            sig_lo = sig_hi = self._fixed_sigma
        else:
            assert isinstance(st, RandomStart)
            along = np.where(self.follower, 1.0, 0.0)
            sig_lo = st.sigma0[0] + self.b + along * st.along[0]
            sig_hi = st.sigma0[1] + self.b + along * st.along[1]
            lo, hi, spacing = self._own_path_box(sig_lo, sig_hi)
            cross = max(abs(c) for c in st.cross) + spacing / 2
            start_lo, start_hi = lo - cross, hi + cross
        reach = speed * sc.horizon
        stretch = min(min_stretch(self.path, d)[0] for d in self.d)
        drift = (sc.k1 * (sc.corridor + 2.0 * step) + max(-self.speed_range[0],
                                                           self.speed_range[1])
                 ) / stretch * sc.horizon
        lo, hi, spacing = self._own_path_box(np.asarray(sig_lo) - drift,
                                             np.asarray(sig_hi) + drift)
        margin = math.sqrt(2.0) * sc.corridor + step + spacing / 2
        low = np.maximum(start_lo - reach, lo - margin)
        high = np.minimum(start_hi + reach, hi + margin)
        low32, high32 = low.astype(np.float32), high.astype(np.float32)  # widen to float32
        low32 = np.where(low32 > low, np.nextafter(low32, np.float32(-np.inf)), low32)
        high32 = np.where(high32 < high, np.nextafter(high32, np.float32(np.inf)), high32)
        return low32.astype(np.float64), high32.astype(np.float64)

    def _own_path_box(self, sig_lo: FloatArray, sig_hi: FloatArray
                      ) -> tuple[FloatArray, FloatArray, float]:
        """Box (lo (2,), hi (2,)) of every vehicle's own path over [sig_lo_i, sig_hi_i]
        (baseline arc lengths, (N,) each), and the largest sample spacing used [m]."""
        lo, hi, spacing = np.full(2, np.inf), np.full(2, -np.inf), 0.0
        for i in range(self.n):
            a, b = float(sig_lo[i]), float(sig_hi[i])
            if self.path.closed and b - a >= self.path.length:
                sig = self.path.sample_period()
            else:
                sig = np.linspace(a, b, min(max(int(math.ceil((b - a) / 0.05)), 1), 20_000) + 1)
            spacing = max(spacing, float(sig[1] - sig[0]) if sig.size > 1 else 0.0)
            own = offset_sample(self.path.evaluate(sig), sig, self.d[i], self.theta0)
            xy = np.stack([own.x, own.y])
            lo, hi = np.minimum(lo, xy.min(axis=1)), np.maximum(hi, xy.max(axis=1))
        return lo, hi, spacing
