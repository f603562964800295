"""The batched fleet simulator: W independent worlds of N vehicles, float64, numpy.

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
of S9 (``_step_dynamic``) have their own rates and speed bounds (:mod:`coordpf_env.vehicles`).

Every method broadcasts over the leading (worlds, vehicles) shape; the single-world
PettingZoo env, the Gymnasium adapters and the SB3 vector env are views of this.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import numpy as np

from coordpf_env.coordination import coordination_error, desired_speed, desired_speed_rate
from coordpf_env.frenet import frenet_errors, target_speed
from coordpf_env.observation import MINIMAL_NAMES, OBS_NAMES, Obs, observation_extras, pack
from coordpf_env.offset import OffsetPath, OffsetSample, min_stretch, offset_point, offset_sample
from coordpf_env.paths import FloatArray
from coordpf_env.realised import Aux, Measurement, RealisedConditions
from coordpf_env.scenario import FixedStart, RandomStart, Scenario
from coordpf_env.validate import WORLDS_MAX, Integer, check
from coordpf_env.vehicles import AUV3DOF, DynamicUnicycle, Kinematic

X, Y, PSI, V, SIGMA = range(5)  # rows of FleetState.q
R, SWAY = 5, 6  # rows the dynamic models add (S9): yaw rate (both), sway speed (AUV)
_ROW = {"r": R, "sway": SWAY}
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
                   out: FloatArray | None = None,
                   heading_trig: tuple[FloatArray, FloatArray] | None = None,
                   sensed: Measurement | None = None,
                   current: Callable[[FloatArray, FloatArray],
                                     tuple[FloatArray, FloatArray]] | None = None) -> FloatArray:
        """The vector field dq/dt at state rows ``q`` (5, W, N) under a held command.

        ``heading_trig`` optionally supplies (cos psi, sin psi) of ``q`` when the caller
        already has them (the RK4 step does). ``sensed``: the measurement errors held
        over the step (S8b: the on-board rabbit integrates the measured errors);
        ``current``: the water velocity at positions (S8a), added to the ground velocity.
        """
        x, y, psi, v, sigma = q
        p = self.path.pose(sigma)
        px, py = offset_point(p.x, p.y, p.cos_theta, p.sin_theta, self.d)
        cpsi, spsi = heading_trig if heading_trig is not None else (np.cos(psi), np.sin(psi))
        if sensed is None:
            s_e, _, cos_pe, _ = frenet_errors(x, y, cpsi, spsi, px, py, p.cos_theta,
                                              p.sin_theta)
            v_meas = v
        else:
            s_e, _, cos_pe, _ = frenet_errors(x + sensed.x, y + sensed.y,
                                              *sensed.heading(cpsi, spsi), px, py,
                                              p.cos_theta, p.sin_theta)
            v_meas = v + sensed.v
        if out is None:
            out = np.empty_like(q)
        np.multiply(v, cpsi, out=out[X])
        np.multiply(v, spsi, out=out[Y])
        if current is not None:
            wx, wy = current(x, y)
            out[X] += wx
            out[Y] += wy
        out[PSI] = yaw_rate
        blocked = ((v <= 0.0) & (accel < 0.0)) | ((v >= self.v_max) & (accel > 0.0))
        np.copyto(out[V], accel)
        out[V][blocked] = 0.0
        # S2 target law, mapped to the baseline parameter: sigma' = s_dot / (1 - d kappa)
        np.divide(target_speed(s_e, v_meas, cos_pe, self.scenario.k1), 1.0 - self.d * p.kappa,
                  out=out[SIGMA])
        return out

    def clip_command(self, accel: FloatArray, yaw_rate: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
        """S1 bounds |a| <= a_max, |r| <= r_max."""
        return (np.clip(accel, -self.a_max, self.a_max), np.clip(yaw_rate, -self.r_max, self.r_max))

    def step(self, state: FleetState, accel: FloatArray, yaw_rate: FloatArray) -> FleetState:
        """Advance every world by one control period (RK4, command held). Returns a new state.

        With operating conditions (S8) the clipped command passes the actuator (S8c;
        ``aux["applied"]`` then holds the applied normalised command), the integration
        sees the current and the held measurement (S8a, S8b), and the conditions
        advance to the new boundary (S8a, S8d). For a dynamic model (S9) ``accel``,
        ``yaw_rate`` are its force and torque.
        """
        if not self.kinematic:
            return self._step_dynamic(state, accel, yaw_rate)
        a, r = self.clip_command(accel, yaw_rate)
        a = np.broadcast_to(a, state.q.shape[1:])
        r = np.broadcast_to(r, state.q.shape[1:])
        rc = self.realised
        a, r, aux, sensed, current = self._conditions(state, a, r)
        h = self.scenario.dt / self.scenario.substeps
        q = state.q.copy()
        k = np.empty((4, *q.shape))
        tmp = np.empty_like(q)
        # psi' = r is constant over the step, so the RK4 stage headings are psi, psi + r h/2
        # (twice) and psi + r h: their cosines and sines follow by angle addition.
        ch, sh = np.cos(0.5 * h * r), np.sin(0.5 * h * r)
        cf, sf = 1.0 - 2.0 * sh * sh, 2.0 * sh * ch  # cos, sin of r h
        for _ in range(self.scenario.substeps):
            c0, s0 = np.cos(q[PSI]), np.sin(q[PSI])
            half = (c0 * ch - s0 * sh, s0 * ch + c0 * sh)
            trig = ((c0, s0), half, half, (c0 * cf - s0 * sf, s0 * cf + c0 * sf))
            self.derivative(q, a, r, out=k[0], heading_trig=trig[0], sensed=sensed,
                            current=current)
            for i, c in ((1, 0.5 * h), (2, 0.5 * h), (3, h)):
                np.multiply(k[i - 1], c, out=tmp)
                tmp += q
                self.derivative(tmp, a, r, out=k[i], heading_trig=trig[i], sensed=sensed,
                                current=current)
            k[1] += k[2]  # q += h/6 (k1 + 2 k2 + 2 k3 + k4)
            k[1] *= 2.0
            k[1] += k[0]
            k[1] += k[3]
            k[1] *= h / 6.0
            q += k[1]
            np.clip(q[V], 0.0, self.v_max, out=q[V])
        t, steps = state.t + self.scenario.dt, state.steps + 1
        if rc is not None:
            aux = rc.advance(aux, t, steps, q[SIGMA][:, 0])
        return FleetState(q, t, steps, aux)

    def _conditions(self, state: FleetState, c0: FloatArray, c1: FloatArray
                    ) -> tuple[FloatArray, FloatArray, Aux, Measurement | None,
                               Callable[[FloatArray, FloatArray],
                                        tuple[FloatArray, FloatArray]] | None]:
        """The operating conditions over one step (S8): the clipped physical command
        (c0, c1) through the actuator (S8c), the new aux, the held measurement errors
        (S8b) and the current field (S8a)."""
        rc = self.realised
        sensed = current = None
        aux = state.aux
        if rc is not None:
            aux = dict(aux)
            if rc.actuation is not None:
                m0, m1 = self.input_max
                u = rc.actuate(aux, np.stack([c0 / m0, c1 / m1], axis=-1))
                c0, c1 = u[..., 0] * m0, u[..., 1] * m1
            sensed = rc.measurement_noise(aux, state.steps)
            if rc.current_field is not None:
                current = partial(rc.current, aux)
        return c0, c1, aux, sensed, current

    # ------------------------------------------------------------------ dynamic models (S9)
    def flow_frame(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                 FloatArray, FloatArray]:
        """S9 / paper eq. 5: (ground-relative velocity x', y'; course cos psi_W, sin psi_W;
        total speed v_t) of a dynamic model's state rows ``q``. The velocity is relative
        to the water: a current (S8a) adds to it. The unicycle's course is its heading
        and v_t = v (signed); at v_t = 0 the AUV's course is its heading."""
        psi, u = q[PSI], q[V]
        cpsi, spsi = np.cos(psi), np.sin(psi)
        if not isinstance(self.vehicle, AUV3DOF):
            return u * cpsi, u * spsi, cpsi, spsi, u
        sway = q[SWAY]
        vx, vy = u * cpsi - sway * spsi, u * spsi + sway * cpsi  # R(psi) [u, v] (eq. 3)
        v_t = np.hypot(u, sway)
        moving = v_t > 0.0
        safe = np.where(moving, v_t, 1.0)
        return (vx, vy, np.where(moving, vx / safe, cpsi), np.where(moving, vy / safe, spsi),
                v_t)

    def _derivative_dynamic(self, q: FloatArray, force: FloatArray, torque: FloatArray,
                            sensed: Measurement | None = None,
                            current: Callable[[FloatArray, FloatArray],
                                              tuple[FloatArray, FloatArray]] | None = None
                            ) -> FloatArray:
        """dq/dt of a dynamic model (S9) under held force and torque: eq. 3 kinematics
        (the current, S8a, adds to the water-relative velocity R(psi) [u, v]), the model's
        own rates (:mod:`coordpf_env.vehicles`), and the S2 target law on the flow-frame
        errors (course psi_W, total speed v_t; measured ones under S8b)."""
        x, y, sigma = q[X], q[Y], q[SIGMA]
        vx, vy, cw, sw, v_t = self.flow_frame(q)
        p = self.path.pose(sigma)
        px, py = offset_point(p.x, p.y, p.cos_theta, p.sin_theta, self.d)
        out = np.empty_like(q)
        out[X], out[Y], out[PSI] = vx, vy, q[R]
        if current is not None:
            wx, wy = current(x, y)
            out[X] += wx
            out[Y] += wy
        if sensed is not None:
            x, y, v_t = x + sensed.x, y + sensed.y, v_t + sensed.v
            cw, sw = sensed.heading(cw, sw)
        s_e, _, cos_pe, _ = frenet_errors(x, y, cw, sw, px, py, p.cos_theta, p.sin_theta)
        model = self.vehicle
        if isinstance(model, AUV3DOF):
            out[V], out[SWAY], out[R] = model.rates(q[V], q[SWAY], q[R], force, torque)
        else:
            assert isinstance(model, DynamicUnicycle)
            out[V], out[R] = model.rates(q[V], q[R], force, torque)
        out[SIGMA] = target_speed(s_e, v_t, cos_pe, self.scenario.k1) / (1.0 - self.d * p.kappa)
        return out

    def _step_dynamic(self, state: FleetState, force: FloatArray, torque: FloatArray
                      ) -> FleetState:
        """One control period of a dynamic model: classic RK4, inputs clipped and held."""
        f_max, n_max = self.input_max
        f = np.broadcast_to(np.clip(force, -f_max, f_max), state.q.shape[1:])
        n = np.broadcast_to(np.clip(torque, -n_max, n_max), state.q.shape[1:])
        f, n, aux, sensed, current = self._conditions(state, f, n)
        h = self.scenario.dt / self.scenario.substeps
        q = state.q.copy()
        for _ in range(self.scenario.substeps):
            k1 = self._derivative_dynamic(q, f, n, sensed, current)
            k2 = self._derivative_dynamic(q + 0.5 * h * k1, f, n, sensed, current)
            k3 = self._derivative_dynamic(q + 0.5 * h * k2, f, n, sensed, current)
            k4 = self._derivative_dynamic(q + h * k3, f, n, sensed, current)
            q += (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        t, steps = state.t + self.scenario.dt, state.steps + 1
        if self.realised is not None:
            aux = self.realised.advance(aux, t, steps, q[SIGMA][:, 0])
        return FleetState(q, t, steps, aux)

    # ------------------------------------------------------------------ observation
    def frame(self, state: FleetState) -> Frame:
        """Errors (S2), coordination (S4) and reference speeds at the current state.

        A dynamic model's errors are those of its flow frame (S9: course psi_W = psi +
        beta and total speed v_t in place of psi and v), and its observation carries
        the model's fields (r; sway and beta for the AUV).

        ``Frame.obs`` holds the true quantities; ``Frame.measured`` what the agents
        observe: the same object in the ideal world, else computed from the measured
        pose (S8b) and the followers' predicted sigma_1 (S8d, with the age of
        information ``aoi``).
        """
        x, y, psi, v, sigma = state.q[:5]
        tgt = self.targets(sigma)
        if self.kinematic:
            cpsi, spsi = np.cos(psi), np.sin(psi)
        else:  # S9: the flow frame's course psi_W = psi + beta and total speed v_t
            _, _, cpsi, spsi, v = self.flow_frame(state.q)
        t = state.t[:, None]  # (W, 1): the leader's desired speed v_1^d(t) and its rate (S4)
        v1, v1_dot = self.leader_speed.value(t), self.leader_speed.rate(t)
        obs, slot = self._quantities(x, y, cpsi, spsi, v, tgt, sigma[:, :1], v1, v1_dot)
        measured = obs
        rc = self.realised
        if rc is not None and (rc.sensing is not None or rc.link is not None):
            m = rc.measurement_noise(state.aux, state.steps)
            if m is not None:
                x, y, v = x + m.x, y + m.y, v + m.v
                cpsi, spsi = m.heading(cpsi, spsi)
            if rc.link is not None:
                sigma1_hat, aoi = rc.received(state.aux, state.t)
                sigma1_hat[:, 0] = sigma[:, 0]  # the leader has its own datum
                aoi[:, 0] = 0.0
            else:
                sigma1_hat, aoi = sigma[:, :1], None
            measured, _ = self._quantities(x, y, cpsi, spsi, v, tgt, sigma1_hat, v1, v1_dot)
            if aoi is not None:
                measured = measured._replace(aoi=aoi)
        if not self.kinematic:  # S9 fields (measured as they are)
            fields = self._model_fields(state.q)
            obs = obs._replace(**fields)
            measured = measured._replace(**fields)
        return Frame(obs, tgt.x, tgt.y, tgt.theta, slot.x, slot.y, measured)

    def _quantities(self, x: FloatArray, y: FloatArray, cpsi: FloatArray, spsi: FloatArray,
                    v: FloatArray, tgt: OffsetSample, sigma1: FloatArray,
                    v1: FloatArray | float, v1_dot: FloatArray | float
                    ) -> tuple[Obs, OffsetSample]:
        """The observation quantities of a pose (x, y, heading (cos, sin), speed v) relative
        to the targets ``tgt``, with the leader's datum ``sigma1`` ((W, 1) or (W, N));
        and the formation slots at sigma1 + b_i."""
        s_e, y_e, cos_pe, sin_pe = frenet_errors(x, y, cpsi, spsi, tgt.x, tgt.y,
                                                 tgt.cos_theta, tgt.sin_theta)
        psi_e = np.arctan2(sin_pe, cos_pe)
        s_dot = target_speed(s_e, v, cos_pe, self.scenario.k1)
        slot_sigma = sigma1 + self.b  # leader's datum sigma_1 plus the slot offset
        slot_base = self.path.evaluate(slot_sigma)
        slot = offset_sample(slot_base, slot_sigma, self.d, self.theta0)
        delta_s = coordination_error(slot.arc_length, tgt.arc_length, self.lap)
        sc = self.scenario
        v_d = desired_speed(slot.stretch, v1, sc.k_v, delta_s, self.follower)
        v_d_dot = desired_speed_rate(self.d, slot_base.dkappa, slot.stretch, v1, v1_dot,
                                     sc.k_v, delta_s, s_dot, self.follower)
        obs = Obs(s_e, y_e, psi_e, delta_s, v.copy(), tgt.kappa, tgt.dkappa, s_dot, v_d, v_d_dot)
        return obs, slot

    def _model_fields(self, q: FloatArray) -> dict[str, FloatArray]:
        """The S9 observation fields of a dynamic model's state: r (and sway, beta)."""
        out = {name: q[_ROW[name]].copy() for name in self.vehicle.extra_rows}
        if isinstance(self.vehicle, AUV3DOF):
            out["beta"] = np.arctan2(q[SWAY], q[V])
        return out

    def formation_error(self, state: FleetState, frame: Frame) -> FloatArray:
        """S7 geometric formation error (W, N) [m], independent of the targets.

        Followers: distance to the formation slot defined by the leader's target.
        Leader: distance to its own path (local projection, Newton from its target).
        """
        x, y = state.q[X], state.q[Y]
        err = np.hypot(x - frame.slot_x, y - frame.slot_y)
        sig = state.q[SIGMA][:, :1].copy()
        qx, qy = x[:, :1], y[:, :1]
        for _ in range(3):
            p = self.path.pose(sig)
            ex, ey = qx - p.x, qy - p.y
            along = ex * p.cos_theta + ey * p.sin_theta
            normal = -ex * p.sin_theta + ey * p.cos_theta
            sig = sig + along / (1.0 - p.kappa * normal)
        p = self.path.pose(sig)
        err[:, :1] = np.hypot(qx - p.x, qy - p.y)
        return err

    # ------------------------------------------------------------------ episode
    def terminated(self, state: FleetState, frame: Frame) -> np.ndarray:
        """(W,) bool: a vehicle left the corridor, or the state is not finite."""
        c = self.scenario.corridor
        out = (np.abs(frame.obs.s_e) > c) | (np.abs(frame.obs.y_e) > c)
        bad = ~np.isfinite(state.q).all(axis=(0, 2))
        return np.asarray(out.any(axis=1) | bad)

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
        return np.clip(np.stack([np.asarray(accel) / a_max,
                                 np.asarray(yaw_rate) / r_max], axis=-1), -1.0, 1.0)
