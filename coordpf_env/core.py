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
``substeps`` sub-steps per period. Commands are clipped to the limits; v is kept in
[0, v_max] (the acceleration is cut at a bound it pushes against). The dynamic models
of S9 have their own rates and speed bounds (:mod:`coordpf_env.vehicles`).

The per-vehicle work runs compiled (:mod:`coordpf_env.step_kernel`): this class holds
the state, the bounds and the per-step numpy bookkeeping of the S8 conditions, and
calls the kernels. Every method takes the leading (worlds, vehicles) shape; the
single-world PettingZoo env, the Gymnasium adapters and the SB3 vector env are views
of this.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from coordpf_env import step_kernel as SK
from coordpf_env.observation import MINIMAL_NAMES, OBS_NAMES, Obs, observation_extras, pack
from coordpf_env.offset import OffsetPath, min_stretch, offset_sample
from coordpf_env.paths import FloatArray
from coordpf_env.realised import Aux, Measurement, RealisedConditions
from coordpf_env.reward import SCALES, TERMS, max_penalty
from coordpf_env.scenario import FixedStart, RandomStart, Scenario
from coordpf_env.speed import ConstantSpeed
from coordpf_env.validate import WORLDS_MAX, Integer, check, check_finite
from coordpf_env.vehicles import AUV3DOF, Kinematic

X, Y, PSI, V, SIGMA = range(5)  # rows of FleetState.q
R, SWAY = 5, 6  # rows the dynamic models add (S9): yaw rate (both), sway speed (AUV)
#: quantity row (step_kernel) of every observation field, in Obs order
QUANTITY_ROW = {name: k for k, name in enumerate(Obs._fields)}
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


class Evaluation(NamedTuple):
    """A frame with the reward and the observation of the step that led to it."""

    frame: Frame
    obs: np.ndarray  # (W, N, D) float32, the clipped measured quantities
    terms: FloatArray  # (7, W, N) the reward's terms, in coordpf_env.reward.TERMS order
    reward: FloatArray  # (W, N)
    terminated: np.ndarray  # (W,) bool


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
        #: the operating conditions' stepping (S8), None in the ideal world
        self.realised = (RealisedConditions(cond, self.n, scenario.dt, self.leader_speed)
                         if cond is not None else None)
        #: optional observation fields appended after the base layout (S8d: ``aoi``; S9:
        #: ``r``, ``sway``, ``beta``)
        self.extras = observation_extras(scenario)
        #: the full observation layout: base fields, then the extras
        self.obs_names: tuple[str, ...] = (*OBS_NAMES, *self.extras)
        #: the minimal layout (the paper's error space, then the extras)
        self.minimal_names: tuple[str, ...] = (*MINIMAL_NAMES, *self.extras)
        #: positions of the minimal layout's fields in the full one
        self.minimal_index = np.array([self.obs_names.index(n) for n in self.minimal_names])
        self.offset_paths = [OffsetPath(self.path, d, i) for i, d in enumerate(scenario.offsets)]
        self.lap = (np.array([p.length for p in self.offset_paths]) if self.path.closed else None)
        lim = scenario.limits
        self.a_max, self.r_max, self.v_max = lim.a_max, lim.r_max, lim.v_max
        #: the vehicle model (S9); the kinematic one keeps the S1 code path untouched
        self.vehicle = scenario.vehicle
        self.kinematic = isinstance(self.vehicle, Kinematic)
        self.rows = 5 + len(self.vehicle.extra_rows)
        #: physical magnitude of the two normalised action components
        self.input_max = ((self.a_max, self.r_max) if self.kinematic
                          else self.vehicle.input_bounds())
        self._speed_bounds()
        low, high = self._observation_bounds()
        #: float32-exact observation bounds of the full layout (len(obs_names),)
        self.obs_low: FloatArray = low.astype(np.float32).astype(np.float64)
        self.obs_high: FloatArray = high.astype(np.float32).astype(np.float64)
        self._fixed_sigma = (self._project_fixed_start(scenario.start)
                             if isinstance(scenario.start, FixedStart) else None)
        self.kernel = self._kernel_constants()
        # (quantity rows, low, high) of the full (False) and the minimal (True) layout
        rows = np.array([QUANTITY_ROW[n] for n in self.obs_names], dtype=np.int64)
        mi = self.minimal_index
        self._layouts = {False: (rows, self.obs_low.copy(), self.obs_high.copy()),
                         True: (rows[mi].copy(), self.obs_low[mi].copy(), self.obs_high[mi].copy())}
        self._no_meas = np.zeros((5, 1, 1))
        self._no_drift = np.zeros((1, 2))
        self._no_link = np.zeros((1, 1))
        self._no_action = np.zeros((1, 1, 2))
        self._constant_leader: dict[int, tuple[FloatArray, FloatArray]] = {}

    def _kernel_constants(self) -> tuple[np.ndarray, np.ndarray]:
        """(fs, veh): the constants the compiled step reads (``step_kernel.fleet_arrays``)."""
        sc = self.scenario
        model = (SK.KINEMATIC if self.kinematic else SK.AUV if isinstance(self.vehicle, AUV3DOF)
                 else SK.UNICYCLE)
        current = sc.conditions.current if sc.conditions is not None else None
        kind, cp = current.kernel_params() if current is not None else (0, [])
        return SK.fleet_arrays(
            model, [] if self.kinematic else self.vehicle.kernel_params(), sc.dt / sc.substeps,
            sc.substeps, sc.k1, sc.k_v, self.v_max, self.theta0, sc.corridor, sc.max_steps,
            self.lap is not None, [float(getattr(sc.reward, t)) for t in TERMS[:6]],
            [SCALES[t] for t in TERMS[:5]], max_penalty(sc.reward), kind, cp, self.d, self.b,
            self.follower, self.lap if self.lap is not None else np.zeros(self.n),
            self.input_max)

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
        if isinstance(self.vehicle, AUV3DOF):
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
        return FleetState(q, np.zeros(w), np.zeros(w, dtype=np.int64), aux)

    def reset_worlds(self, state: FleetState, mask: np.ndarray, rng: np.random.Generator) -> None:
        """Re-draw the worlds where ``mask`` (W,) is true, in place."""
        k = int(np.count_nonzero(mask))
        if k == 0:
            return
        state.assign(mask, self.initial_state(rng, k))

    # ------------------------------------------------------------------ geometry
    def targets(self, sigma: FloatArray):  # -> OffsetSample
        """Each vehicle's own-path geometry at baseline arc lengths ``sigma`` (W, N)."""
        return offset_sample(self.path.evaluate(sigma), sigma, self.d, self.theta0)

    # ------------------------------------------------------------------ dynamics
    def derivative(self, q: FloatArray, accel: FloatArray, yaw_rate: FloatArray,
                   aux: Aux | None = None, sensed: Measurement | None = None) -> FloatArray:
        """The vector field dq/dt (rows, W, N) at state rows ``q`` under held commands (S1:
        acceleration and yaw rate; S9: force and torque), as each RK4 stage of
        :meth:`step` evaluates it (the compiled :func:`coordpf_env.step_kernel.derivative`).

        ``aux``: the conditions' state, for the current (S8a); ``sensed``: measurement
        errors held over the step (S8b: the on-board rabbit integrates measured errors).
        """
        qq = np.ascontiguousarray(q, dtype=np.float64)
        a, r = self._commands(qq.shape[1:], accel, yaw_rate)
        out = np.empty_like(qq)
        drift = (self.realised.drift(aux, qq.shape[1])
                 if self.realised is not None and self.realised.current_field is not None
                 and aux is not None else self._no_drift)
        fs, veh = self.kernel
        if drift is self._no_drift:  # no drift given: the field without its current
            fs = fs.copy()
            fs[SK.CURRENT] = 0.0
        SK.derivative(*self.path.kernel, fs, veh, qq, a, r, sensed is not None,
                      self._measurement(sensed), drift, out)
        return out

    def _commands(self, shape: tuple[int, ...], c0: FloatArray, c1: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
        """Commands as contiguous float64 arrays of the batch ``shape``."""
        return (np.ascontiguousarray(np.broadcast_to(c0, shape), dtype=np.float64),
                np.ascontiguousarray(np.broadcast_to(c1, shape), dtype=np.float64))

    def _measurement(self, m: Measurement | None) -> FloatArray:
        """The kernels' (5, W, N) measurement errors: x, y, cos e_psi, sin e_psi, v."""
        if m is None:
            return self._no_meas
        return np.stack([m.x, m.y, m.cos_psi, m.sin_psi, m.v])

    def step(self, state: FleetState, accel: FloatArray, yaw_rate: FloatArray) -> FleetState:
        """Advance every world by one control period (RK4, command held). Returns a new state.

        With operating conditions (S8) the clipped command passes the actuator (S8c;
        ``aux["applied"]`` then holds the applied normalised command), the integration
        sees the current and the held measurement (S8a, S8b), and the conditions
        advance to the new boundary (S8a, S8d). For a dynamic model (S9) ``accel``,
        ``yaw_rate`` are its force and torque. The vehicle-steps run in the compiled
        :func:`coordpf_env.step_kernel.integrate`.
        """
        m0, m1 = self.input_max
        shape = state.q.shape[1:]
        a, r = self._commands(shape, np.clip(accel, -m0, m0), np.clip(yaw_rate, -m1, m1))
        rc = self.realised
        aux, sensed, drift = state.aux, None, self._no_drift
        if rc is not None:
            a, r, aux, sensed = self._conditions(state, a, r)
            if rc.current_field is not None:
                drift = rc.drift(aux, shape[0])
        q = np.ascontiguousarray(state.q)
        out = np.empty_like(q)
        SK.integrate(*self.path.kernel, *self.kernel, q, a, r, sensed is not None,
                     self._measurement(sensed), drift, out)
        t, steps = state.t + self.scenario.dt, state.steps + 1
        if rc is not None:
            aux = rc.advance(aux, t, steps, out[SIGMA][:, 0])
        return FleetState(out, t, steps, aux)

    def _conditions(self, state: FleetState, c0: FloatArray, c1: FloatArray
                    ) -> tuple[FloatArray, FloatArray, Aux, Measurement | None]:
        """The operating conditions over one step (S8): the clipped physical command
        (c0, c1) through the actuator (S8c), the new aux and the held measurement errors
        (S8b)."""
        rc = self.realised
        assert rc is not None
        aux = dict(state.aux)
        if rc.actuation is not None:
            m0, m1 = self.input_max
            u = rc.actuate(aux, np.stack([c0 / m0, c1 / m1], axis=-1))
            c0, c1 = self._commands(c0.shape, u[..., 0] * m0, u[..., 1] * m1)
        return c0, c1, aux, rc.measurement_noise(aux, state.steps)

    # ------------------------------------------------------------------ observation
    def frame(self, state: FleetState) -> Frame:
        """Errors (S2), coordination (S4), reference speeds and the S7 formation error at
        the current state (:meth:`evaluate` without the reward)."""
        return self.evaluate(state).frame

    def evaluate(self, state: FleetState, action: FloatArray | None = None,
                 minimal: bool = False) -> Evaluation:
        """The frame at ``state``, its observation and, given the clipped normalised
        ``action`` (W, N, 2) that led to it, the reward's terms; one compiled pass
        (:func:`coordpf_env.step_kernel.evaluate`).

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
        v1, v1_dot = self._leader(state.t)  # the leader's desired speed and its rate (S4)
        rc = self.realised
        sensed = linked = False
        meas, sigma_hat, aoi = self._no_meas, self._no_link, self._no_link
        if rc is not None:
            m = rc.measurement_noise(state.aux, state.steps)
            if m is not None:
                sensed, meas = True, self._measurement(m)
            if rc.link is not None:
                linked = True
                sigma_hat, aoi = rc.received(state.aux, state.t)
        truth = np.empty((SK.QUANTITIES, w, n))
        measured = np.empty((SK.QUANTITIES, w, n)) if sensed or linked else truth
        extra = np.empty((SK.EXTRA_ROWS, w, n))
        terms = np.empty((len(TERMS), w, n))
        reward = np.empty((w, n))
        terminated = np.empty(w, dtype=np.bool_)
        layout, low, high = self._layouts[minimal]
        obs = np.empty((w, n, layout.shape[0]), dtype=np.float32)
        rewarded = action is not None
        act = (np.ascontiguousarray(action, dtype=np.float64) if rewarded
               else self._no_action)
        SK.evaluate(*self.path.kernel, *self.kernel, q, state.steps, v1, v1_dot, sensed, meas,
                    linked, sigma_hat, aoi, act, rewarded, layout, low, high, truth, measured,
                    extra, terms, reward, terminated, obs)
        return Evaluation(self._frame(truth, measured, extra), obs, terms, reward, terminated)

    def _leader(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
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
        fields = {name: truth[QUANTITY_ROW[name]] for name in self.vehicle.obs_fields}
        true_obs = Obs(**dict(zip(OBS_NAMES, truth, strict=False)), **fields)
        if measured is truth:
            seen = true_obs
        else:
            if "aoi" in self.extras:
                fields["aoi"] = measured[QUANTITY_ROW["aoi"]]
            seen = Obs(**dict(zip(OBS_NAMES, measured, strict=False)), **fields)
        return Frame(true_obs, extra[0], extra[1], extra[2], extra[3], extra[4], seen,
                     extra[5])

    def advance(self, state: FleetState, action: FloatArray, minimal: bool = False
                ) -> tuple[FleetState, Evaluation, FloatArray, FloatArray, FloatArray,
                           np.ndarray]:
        """One task step of the ideal world (no S8 conditions) in one compiled call
        (:func:`coordpf_env.step_kernel.advance`): the normalised ``action`` (W, N, 2)
        clipped, scaled, integrated (:meth:`step`), and the new state evaluated
        (:meth:`evaluate`).

        Returns (new state, its evaluation, the clipped action (W, N, 2), the physical
        commands (W, N) x 2, the count of clipped components (W, N)).
        """
        assert self.realised is None, "advance() is the ideal world's step"
        q = np.ascontiguousarray(state.q)
        w, n = q.shape[1], q.shape[2]
        t, steps = state.t + self.scenario.dt, state.steps + 1
        v1, v1_dot = self._leader(t)
        layout, low, high = self._layouts[minimal]
        act = np.empty((w, n, 2))
        a, r = np.empty((w, n)), np.empty((w, n))
        clipped = np.empty((w, n), dtype=np.int64)
        out = np.empty_like(q)
        truth = np.empty((SK.QUANTITIES, w, n))
        extra = np.empty((SK.EXTRA_ROWS, w, n))
        terms = np.empty((len(TERMS), w, n))
        reward = np.empty((w, n))
        terminated = np.empty(w, dtype=np.bool_)
        obs = np.empty((w, n, layout.shape[0]), dtype=np.float32)
        SK.advance(*self.path.kernel, *self.kernel, q, steps,
                   np.ascontiguousarray(action, dtype=np.float64), v1, v1_dot, layout, low,
                   high, act, a, r, clipped, out, truth, extra, terms, reward, terminated, obs)
        ev = Evaluation(self._frame(truth, truth, extra), obs, terms, reward, terminated)
        return FleetState(out, t, steps, state.aux), ev, act, a, r, clipped

    def formation_error(self, state: FleetState, frame: Frame) -> FloatArray:
        """S7 geometric formation error (W, N) [m] of the state ``frame`` was computed from
        (:attr:`Frame.formation_error`), independent of the targets.

        Followers: distance to the formation slot defined by the leader's target.
        Leader: distance to its own path (local projection, Newton from its target).
        """
        return frame.formation_error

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
        high = np.array([pos, pos, np.pi, ds, speed_hi, kap, dkap, s_dot, self.v_max, v_d_dot])
        low = -high
        low[OBS_NAMES.index("v")] = speed_lo
        low[OBS_NAMES.index("v_d")] = 0.0
        extra_low, extra_high = [], []
        for name in self.extras:
            if name == "aoi":  # at most the episode (the first datum is known at t = 0)
                link = sc.conditions.link if sc.conditions is not None else None
                assert link is not None
                extra_low.append(0.0)
                extra_high.append(sc.horizon + link.latency + link.period + sc.dt)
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

    def observe(self, frame: Frame, minimal: bool = False) -> np.ndarray:
        """The agents' observation (W, N, D) float32 of ``frame.measured``, clipped to
        :attr:`obs_low`/:attr:`obs_high`.

        Layout :attr:`obs_names` (D = OBS_DIM plus the extras); ``minimal`` keeps
        :attr:`minimal_names` (s_e, y_e, psi_e, delta_s, then the extras).
        """
        if minimal:
            arr = pack(frame.measured, self.minimal_names)
            np.clip(arr, self.obs_low[self.minimal_index], self.obs_high[self.minimal_index],
                    out=arr)
        else:
            arr = pack(frame.measured, self.obs_names)
            np.clip(arr, self.obs_low, self.obs_high, out=arr)
        return arr.astype(np.float32)

    # ------------------------------------------------------------------ actions
    def scale_action(self, action: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Normalised action (..., 2) in [-1, 1] -> physical (a [m/s^2], r [rad/s]); a
        dynamic model's (force [N], torque [N m]) (S9)."""
        if not self.kinematic:
            return action[..., 0] * self.input_max[0], action[..., 1] * self.input_max[1]
        return action[..., 0] * self.a_max, action[..., 1] * self.r_max

    def normalise_command(self, accel: FloatArray, yaw_rate: FloatArray) -> FloatArray:
        """Physical (a, r) (or a dynamic model's force, torque) -> normalised action (..., 2),
        clipped to [-1, 1]."""
        a_max, r_max = self.input_max
        accel = check_finite("action_from_command accel", accel)
        yaw_rate = check_finite("action_from_command yaw_rate", yaw_rate)
        return np.clip(np.stack([accel / a_max, yaw_rate / r_max], axis=-1), -1.0, 1.0)
