"""The fused, compiled step of the fleet simulator: one pass per vehicle-step.

The kernels do all the per-vehicle work of a control step, for a batch of W worlds or
for one, in compiled code (numba, :mod:`coordpf_env.jit`):

- :func:`commands`: the task's action rule on the normalised action (clip to [-1, 1],
  count the clipped components), the S8c actuator (lag and rate limit), and the
  scaling to the physical commands (S1: acceleration, yaw rate; S9: force, torque).
- :func:`integrate`: the RK4 step of every vehicle under its held command (S1 or the
  S9 model's rates, :func:`coordpf_env.vehicles.model_rates`), the target law (S2) on
  the measured errors (S8b), the water current at every stage position (S8a,
  :func:`coordpf_env.conditions.field_velocity`); path look-ups by the compiled
  geometry (:mod:`coordpf_env.path_kernels`).
- :func:`evaluate`: the frame at a state: targets and formation slots (S3), errors
  (S2; S9's flow frame), coordination error and speed reference with its rate (S4),
  both for the truth and for what the agents measure (S8b, S8d), the S7 formation
  error, the reward's terms (the table of :mod:`coordpf_env.reward`), termination,
  and the clipped float32 observation: the one producer of frames and observations.
- :func:`step` (:func:`commands` then :func:`integrate`) and :func:`advance` (the
  ideal world's whole task step: :func:`step` then :func:`evaluate`).

The equations are those of their modules (frenet, offset, coordination, reward,
vehicles, conditions, realised), written once as functions of numbers or arrays
(:func:`~coordpf_env.jit.equation`) and compiled here; this module holds the loops,
the order of evaluation (the RK4 scheme of :class:`~coordpf_env.core.FleetCore`) and
the indexing. What stays in numpy, per step and per world, is the random draws and
the bookkeeping of the S8 conditions (:mod:`coordpf_env.realised`) and the leader's
speed profile v_1^d(t).

A fleet's constants travel as two arrays laid out by :class:`~coordpf_env.layout.Layout`:
``fleet`` (:data:`FLEET`: the scalars, the reward's weights and scales, the vehicle
model's and the current field's parameters, each part sized by its declarations) and
``vehicles`` (:data:`VEHICLE_ROWS`: one row per per-vehicle constant). A path travels
as its two kernel arrays ``path`` and ``path_index``
(:class:`~coordpf_env.path_kernels.PathKernel`). Inner functions take scalars and few
arrays, which keeps their calls cheap.
"""

from __future__ import annotations

import math

import numpy as np

from coordpf_env import conditions as C
from coordpf_env import coordination as CO
from coordpf_env import frenet as FR
from coordpf_env import offset as OF
from coordpf_env import realised as RE
from coordpf_env import reward as RW
from coordpf_env import vehicles as VE
from coordpf_env.jit import compiled, njit
from coordpf_env.layout import Field, Layout
from coordpf_env.observation import Obs
from coordpf_env.path_kernels import geometry

#: the kernel's scalar constants of a fleet, each part sized by its declarations
FLEET = Layout("fleet constants", (
    Field("model", 1, "vehicle model code (VehicleModel.code)"),
    Field("substep", 1, "RK4 sub-step h = dt / substeps [s]"),
    Field("substeps", 1, "RK4 sub-steps per control period"),
    Field("target_gain", 1, "k1 of the target law (S2)"),
    Field("coordination_gain", 1, "k_v of the speed reference (S4)"),
    Field("v_max", 1, "speed limit of the kinematic model (S1) [m/s]"),
    Field("theta0", 1, "path heading at sigma = 0 (S3a) [rad]"),
    Field("corridor", 1, "termination bound on the abs. of s_e and y_e [m]"),
    Field("max_steps", 1, "control steps of the horizon"),
    Field("closed", 1, "1 for a closed path (Delta s wraps to a lap, S4)"),
    Field("input_max", 2, "physical magnitude of the two normalised action components"),
    Field("lag_gain", 1, "S8c lag 1 - exp(-dt / tau) per period (0: no lag)"),
    Field("rate_step", 1, "S8c rate limit rate_max dt per period (0: none)"),
    Field("weights", len(RW.PENALTIES) + 1, "reward weights: the penalties, then effort"),
    Field("scales", len(RW.PENALTIES), "reward scales of the penalties"),
    Field("max_penalty", 1, "sum of the reward weights"),
    Field("current", 1, "S8a current field kind (conditions.UNIFORM, ...; 0: none)"),
    Field("vehicle_params", max(max(len(m.kernel_fields) for m in VE.MODELS.values()), 1),
          "the vehicle model's kernel_params (S9)"),
    Field("current_params", max(max(c.KERNEL_SIZE for c in C.CURRENTS.values()), 1),
          "the current field's kernel_params (S8a)"),
))
MODEL, SUBSTEP, SUBSTEPS = FLEET["model"], FLEET["substep"], FLEET["substeps"]
TARGET_GAIN, COORDINATION_GAIN = FLEET["target_gain"], FLEET["coordination_gain"]
V_MAX, THETA0, CORRIDOR = FLEET["v_max"], FLEET["theta0"], FLEET["corridor"]
MAX_STEPS, CLOSED, INPUT_MAX = FLEET["max_steps"], FLEET["closed"], FLEET["input_max"]
LAG_GAIN, RATE_STEP = FLEET["lag_gain"], FLEET["rate_step"]
WEIGHTS, SCALES, MAX_PENALTY = FLEET["weights"], FLEET["scales"], FLEET["max_penalty"]
CURRENT, VEHICLE_PARAMS = FLEET["current"], FLEET["vehicle_params"]
CURRENT_PARAMS = FLEET["current_params"]
#: the kernel's per-vehicle constants: one row each, one column per vehicle
VEHICLE_ROWS = Layout("per-vehicle constants", (
    Field("offset", 1, "lateral offset d_i of the own path (S3) [m]"),
    Field("slot", 1, "along-path slot offset b_i (S4) [m]"),
    Field("follower", 1, "1 for a follower, 0 for the leader"),
    Field("lap", 1, "own-path lap length on a closed path (S4) [m]"),
))
OFFSET_ROW, SLOT_ROW = VEHICLE_ROWS["offset"], VEHICLE_ROWS["slot"]
FOLLOWER_ROW, LAP_ROW = VEHICLE_ROWS["follower"], VEHICLE_ROWS["lap"]

# state rows (FleetState.q): the kinematic five, then the S9 models' extra rows
X, Y, PSI, V, SIGMA, R, SWAY = range(7)
#: the observation quantities' rows (the fields of coordpf_env.observation.Obs)
ROW = {name: k for k, name in enumerate(Obs._fields)}
QUANTITIES = len(ROW)
BASE_QUANTITIES = 10  # s_e .. v_d_dot, what quantities() computes
AOI, R_OBS, SWAY_OBS, BETA_OBS = ROW["aoi"], ROW["r"], ROW["sway"], ROW["beta"]
DELTA_S, V_D, V_D_DOT = ROW["delta_s"], ROW["v_d"], ROW["v_d_dot"]
#: the reward's penalties (coordpf_env.reward.PENALTIES): the row of the quantity each
#: charges and of the reference subtracted from it (-1: none)
N_PENALTIES = len(RW.PENALTIES)
PENALTY_ROWS = tuple(ROW[p.error] for p in RW.PENALTIES)
PENALTY_REFS = tuple(ROW[p.reference] if p.reference else -1 for p in RW.PENALTIES)
assert max(PENALTY_ROWS + PENALTY_REFS) < BASE_QUANTITIES, "penalties charge s_e .. v_d_dot"
#: rows of the extra outputs: target x, y, theta; slot x, y; formation error
EXTRA_ROWS = 6

_frenet = compiled(FR.frenet_errors)
_target_speed = compiled(FR.target_speed)
_offset_point = compiled(OF.offset_point)
_own_curvature = compiled(OF.own_curvature)
_own_arc = compiled(OF.own_arc_length)
_wrap_lap = compiled(CO.wrap_lap)
_desired = compiled(CO.desired_speed)
_desired_rate = compiled(CO.desired_speed_rate)
_penalty = compiled(RW.penalty)
_measured_heading = compiled(RE.measured_heading)
_water = compiled(C.field_velocity)
_model_rates = compiled(VE.model_rates)


# ---------------------------------------------------------------------------- dynamics
@njit
def water(fleet: np.ndarray, speed: float, direction: float, x: float, y: float
          ) -> tuple[float, float]:
    """S8a: the water velocity at (x, y) (``conditions.field_velocity`` of the fleet's field);
    (speed, direction) the world's uniform drift. Called where a current is on, so the
    stage functions stay small."""
    return _water(int(fleet[CURRENT]), x, y, speed, direction, fleet, CURRENT_PARAMS)


@njit
def sigma_rate(path: np.ndarray, path_index: np.ndarray, k1: float, d: float, x: float,
               y: float, c: float, s: float, v: float, sigma: float) -> float:
    """S2 target law on the baseline parameter: sigma' = (k1 s_e + v cos psi_e) / (1 - d kappa),
    for a (measured) pose (x, y), heading (c, s) and speed v."""
    bx, by, _, ct, st, kap, _ = geometry(path, path_index, sigma, False)
    px, py = _offset_point(bx, by, ct, st, d)
    s_e, _, cos_pe, _ = _frenet(x, y, c, s, px, py, ct, st)
    return _target_speed(s_e, v, cos_pe, k1) / (1.0 - d * kap)


@njit
def kinematic_rates(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray, d: float,
                    x: float, y: float, v: float, sigma: float, cpsi: float, spsi: float,
                    a: float, r: float, sensed: bool, mx: float, my: float, mc: float,
                    ms: float, mv: float, ws: float, wd: float
                    ) -> tuple[float, float, float, float, float]:
    """S1 (+ S8a) and the S2 target law: (x', y', psi', v', sigma'); (mx, my, mc, ms, mv)
    the held measurement errors (S8b), (ws, wd) the world's drift (S8a)."""
    dx, dy = v * cpsi, v * spsi
    if fleet[CURRENT] != 0.0:
        wx, wy = water(fleet, ws, wd, x, y)
        dx, dy = dx + wx, dy + wy
    dv = a
    if (v <= 0.0 and a < 0.0) or (v >= fleet[V_MAX] and a > 0.0):  # cut at a bound it pushes
        dv = 0.0
    if sensed:  # S8b: the on-board rabbit integrates the measured errors
        c, s = _measured_heading(cpsi, spsi, mc, ms)
        ds = sigma_rate(path, path_index, fleet[TARGET_GAIN], d, x + mx, y + my, c, s, v + mv,
                        sigma)
    else:
        ds = sigma_rate(path, path_index, fleet[TARGET_GAIN], d, x, y, cpsi, spsi, v, sigma)
    return dx, dy, r, dv, ds


@njit
def flow(swaying: bool, cpsi: float, spsi: float, u: float, sway: float
         ) -> tuple[float, float, float, float, float]:
    """S9 / eq. 5: (water-relative velocity x', y'; course cos psi_W, sin psi_W; speed v_t).
    A model without a sway row moves along its heading: its course is its heading and
    v_t its signed u; with one (``swaying``), v_t = |(u, v)| and at v_t = 0 the course
    is the heading."""
    if not swaying:
        return u * cpsi, u * spsi, cpsi, spsi, u
    vx, vy = u * cpsi - sway * spsi, u * spsi + sway * cpsi  # R(psi) [u, v] (eq. 3)
    v_t = math.hypot(u, sway)
    if v_t > 0.0:
        return vx, vy, vx / v_t, vy / v_t, v_t
    return vx, vy, cpsi, spsi, v_t


@njit
def dynamic_rates(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray, swaying: bool,
                  d: float, x: float, y: float, psi: float, u: float, sigma: float, r: float,
                  sway: float, force: float, torque: float, sensed: bool, mx: float,
                  my: float, mc: float, ms: float, mv: float, ws: float, wd: float
                  ) -> tuple[float, float, float, float, float, float, float]:
    """dq/dt of an S9 model (rows x, y, psi, u, sigma, r, sway): eq. 3 kinematics (+ S8a
    on the water-relative velocity), the model's rates, the S2 target law on the
    flow-frame errors (measured under S8b)."""
    vx, vy, cw, sw, v_t = flow(swaying, math.cos(psi), math.sin(psi), u, sway)
    if fleet[CURRENT] != 0.0:
        wx, wy = water(fleet, ws, wd, x, y)
        vx, vy = vx + wx, vy + wy
    du, dsway, dr = _model_rates(int(fleet[MODEL]), u, sway, r, force, torque, fleet,
                                 VEHICLE_PARAMS)
    if sensed:
        c, s = _measured_heading(cw, sw, mc, ms)
        ds = sigma_rate(path, path_index, fleet[TARGET_GAIN], d, x + mx, y + my, c, s, v_t + mv,
                        sigma)
    else:
        ds = sigma_rate(path, path_index, fleet[TARGET_GAIN], d, x, y, cw, sw, v_t, sigma)
    return vx, vy, r, du, ds, dr, dsway


@njit
def held(sensed: bool, meas: np.ndarray, w: int, i: int
         ) -> tuple[float, float, float, float, float]:
    """Vehicle i's held measurement errors (x, y, cos e_psi, sin e_psi, v) (S8b), or none."""
    if sensed:
        return meas[0, w, i], meas[1, w, i], meas[2, w, i], meas[3, w, i], meas[4, w, i]
    return 0.0, 0.0, 1.0, 0.0, 0.0


@njit
def integrate(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray,
              vehicles: np.ndarray, q: np.ndarray, a: np.ndarray, r: np.ndarray,
              sensed: bool, meas: np.ndarray, drift: np.ndarray, out: np.ndarray) -> None:
    """One control period of every vehicle (RK4, ``substeps`` sub-steps, command held).

    ``q`` (rows, W, N) the state, ``a``/``r`` (W, N) the applied physical commands
    (S1: acceleration, yaw rate; S9: force, torque), ``meas`` (5, W, N) the held
    measurement errors (x, y, cos e_psi, sin e_psi, v) when ``sensed``, ``drift`` (W, 2)
    each world's uniform current (speed, direction); writes the new state into ``out``.
    """
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    model = int(fleet[MODEL])
    swaying = rows > SWAY
    h, substeps = fleet[SUBSTEP], int(fleet[SUBSTEPS])
    hh, h6 = 0.5 * h, h / 6.0
    for w in range(nw):
        ws, wd = (drift[w, 0], drift[w, 1]) if fleet[CURRENT] != 0.0 else (0.0, 0.0)
        for i in range(n):
            d = vehicles[OFFSET_ROW, i]
            mx, my, mc, ms, mv = held(sensed, meas, w, i)
            x, y, psi, v, sg = q[X, w, i], q[Y, w, i], q[PSI, w, i], q[V, w, i], q[SIGMA, w, i]
            aa, rr = a[w, i], r[w, i]
            if model == VE.KINEMATIC_MODEL:
                # psi' = r is constant over the step, so the RK4 stage headings are psi,
                # psi + r h/2 (twice) and psi + r h: cos/sin follow by angle addition.
                ch, sh = math.cos(0.5 * h * rr), math.sin(0.5 * h * rr)
                cf, sf = 1.0 - 2.0 * sh * sh, 2.0 * sh * ch  # cos, sin of r h
                for _ in range(substeps):
                    c0, s0 = math.cos(psi), math.sin(psi)
                    c1, s1 = c0 * ch - s0 * sh, s0 * ch + c0 * sh
                    c3, s3 = c0 * cf - s0 * sf, s0 * cf + c0 * sf
                    k1 = kinematic_rates(path, path_index, fleet, d, x, y, v, sg, c0, s0, aa,
                                         rr, sensed, mx, my, mc, ms, mv, ws, wd)
                    k2 = kinematic_rates(path, path_index, fleet, d, x + k1[0] * hh,
                                         y + k1[1] * hh, v + k1[3] * hh, sg + k1[4] * hh, c1,
                                         s1, aa, rr, sensed, mx, my, mc, ms, mv, ws, wd)
                    k3 = kinematic_rates(path, path_index, fleet, d, x + k2[0] * hh,
                                         y + k2[1] * hh, v + k2[3] * hh, sg + k2[4] * hh, c1,
                                         s1, aa, rr, sensed, mx, my, mc, ms, mv, ws, wd)
                    k4 = kinematic_rates(path, path_index, fleet, d, x + k3[0] * h,
                                         y + k3[1] * h, v + k3[3] * h, sg + k3[4] * h, c3, s3,
                                         aa, rr, sensed, mx, my, mc, ms, mv, ws, wd)
                    # q += h/6 (k1 + 2 k2 + 2 k3 + k4), in the numpy core's order
                    x = x + ((((k2[0] + k3[0]) * 2.0) + k1[0]) + k4[0]) * h6
                    y = y + ((((k2[1] + k3[1]) * 2.0) + k1[1]) + k4[1]) * h6
                    psi = psi + ((((k2[2] + k3[2]) * 2.0) + k1[2]) + k4[2]) * h6
                    v = v + ((((k2[3] + k3[3]) * 2.0) + k1[3]) + k4[3]) * h6
                    sg = sg + ((((k2[4] + k3[4]) * 2.0) + k1[4]) + k4[4]) * h6
                    if v < 0.0:  # S1: v in [0, v_max] (NaN stays NaN)
                        v = 0.0
                    elif v > fleet[V_MAX]:
                        v = fleet[V_MAX]
                out[X, w, i], out[Y, w, i], out[PSI, w, i] = x, y, psi
                out[V, w, i], out[SIGMA, w, i] = v, sg
                continue
            yr = q[R, w, i]
            sw = q[SWAY, w, i] if swaying else 0.0
            for _ in range(substeps):  # classic RK4 on the seven rows
                g1 = dynamic_rates(path, path_index, fleet, swaying, d, x, y, psi, v, sg, yr,
                                   sw, aa, rr, sensed, mx, my, mc, ms, mv, ws, wd)
                g2 = dynamic_rates(path, path_index, fleet, swaying, d, x + hh * g1[0],
                                   y + hh * g1[1], psi + hh * g1[2], v + hh * g1[3],
                                   sg + hh * g1[4], yr + hh * g1[5], sw + hh * g1[6], aa, rr,
                                   sensed, mx, my, mc, ms, mv, ws, wd)
                g3 = dynamic_rates(path, path_index, fleet, swaying, d, x + hh * g2[0],
                                   y + hh * g2[1], psi + hh * g2[2], v + hh * g2[3],
                                   sg + hh * g2[4], yr + hh * g2[5], sw + hh * g2[6], aa, rr,
                                   sensed, mx, my, mc, ms, mv, ws, wd)
                g4 = dynamic_rates(path, path_index, fleet, swaying, d, x + h * g3[0],
                                   y + h * g3[1], psi + h * g3[2], v + h * g3[3],
                                   sg + h * g3[4], yr + h * g3[5], sw + h * g3[6], aa, rr,
                                   sensed, mx, my, mc, ms, mv, ws, wd)
                x = x + h6 * (g1[0] + 2.0 * (g2[0] + g3[0]) + g4[0])
                y = y + h6 * (g1[1] + 2.0 * (g2[1] + g3[1]) + g4[1])
                psi = psi + h6 * (g1[2] + 2.0 * (g2[2] + g3[2]) + g4[2])
                v = v + h6 * (g1[3] + 2.0 * (g2[3] + g3[3]) + g4[3])
                sg = sg + h6 * (g1[4] + 2.0 * (g2[4] + g3[4]) + g4[4])
                yr = yr + h6 * (g1[5] + 2.0 * (g2[5] + g3[5]) + g4[5])
                sw = sw + h6 * (g1[6] + 2.0 * (g2[6] + g3[6]) + g4[6])
            out[X, w, i], out[Y, w, i], out[PSI, w, i] = x, y, psi
            out[V, w, i], out[SIGMA, w, i], out[R, w, i] = v, sg, yr
            if swaying:
                out[SWAY, w, i] = sw


@njit
def derivative(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray,
               vehicles: np.ndarray, q: np.ndarray, a: np.ndarray, r: np.ndarray,
               sensed: bool, meas: np.ndarray, drift: np.ndarray, out: np.ndarray) -> None:
    """The vector field dq/dt at ``q`` (rows, W, N) under held physical commands, into
    ``out`` (what each RK4 stage of :func:`integrate` evaluates)."""
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    swaying = rows > SWAY
    for w in range(nw):
        ws, wd = (drift[w, 0], drift[w, 1]) if fleet[CURRENT] != 0.0 else (0.0, 0.0)
        for i in range(n):
            mx, my, mc, ms, mv = held(sensed, meas, w, i)
            x, y, psi, v, sg = q[X, w, i], q[Y, w, i], q[PSI, w, i], q[V, w, i], q[SIGMA, w, i]
            d = vehicles[OFFSET_ROW, i]
            if int(fleet[MODEL]) == VE.KINEMATIC_MODEL:
                g5 = kinematic_rates(path, path_index, fleet, d, x, y, v, sg, math.cos(psi),
                                     math.sin(psi), a[w, i], r[w, i], sensed, mx, my, mc, ms,
                                     mv, ws, wd)
                for j in range(5):
                    out[j, w, i] = g5[j]
            else:
                g7 = dynamic_rates(path, path_index, fleet, swaying, d, x, y, psi, v, sg,
                                   q[R, w, i], q[SWAY, w, i] if swaying else 0.0, a[w, i],
                                   r[w, i], sensed, mx, my, mc, ms, mv, ws, wd)
                for j in range(rows):
                    out[j, w, i] = g7[j]


# ---------------------------------------------------------------------------- frame
@njit
def target(path: np.ndarray, path_index: np.ndarray, theta0: float, d: float, sigma: float
           ) -> tuple[float, float, float, float, float, float, float, float, float]:
    """S3: a vehicle's own-path sample at baseline arc length sigma: (x, y, theta, cos,
    sin, kappa_i, dkappa_i, stretch, s_i), the fields of ``offset.OffsetSample``."""
    bx, by, th, ct, st, bk, bdk = geometry(path, path_index, sigma, True)
    stretch = 1.0 - d * bk
    tx, ty = _offset_point(bx, by, ct, st, d)
    tk, tdk = _own_curvature(bk, bdk, stretch)
    return tx, ty, th, ct, st, tk, tdk, stretch, _own_arc(sigma, d, th, theta0)


@njit
def quantities(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray, d: float,
               b: float, follower: bool, lap: float, x: float, y: float, c: float, s: float,
               v: float, tx: float, ty: float, tct: float, tst: float, tk: float, tdk: float,
               ts: float, sigma1: float, v1: float, v1_dot: float
               ) -> tuple[float, float, float, float, float, float, float, float, float,
                          float, float, float]:
    """The ten observation quantities (s_e, y_e, psi_e, delta_s, v, kappa, dkappa, s_dot,
    v_d, v_d_dot) of a pose (x, y), heading (c, s), speed v relative to its own target
    (tx, ty, cos, sin, kappa_i, dkappa_i, s_i), with the leader's datum ``sigma1``; then
    the formation slot (x, y) at sigma1 + b (S2, S3, S4)."""
    s_e, y_e, cos_pe, sin_pe = _frenet(x, y, c, s, tx, ty, tct, tst)
    s_dot = _target_speed(s_e, v, cos_pe, fleet[TARGET_GAIN])
    slot_sigma = sigma1 + b  # the leader's datum plus the slot offset
    bx, by, bth, bct, bst, bk, bdk = geometry(path, path_index, slot_sigma, True)
    stretch = 1.0 - d * bk
    sx, sy = _offset_point(bx, by, bct, bst, d)
    delta_s = _own_arc(slot_sigma, d, bth, fleet[THETA0]) - ts
    if fleet[CLOSED] != 0.0:
        delta_s = _wrap_lap(delta_s, lap)
    k_v = fleet[COORDINATION_GAIN]
    return (s_e, y_e, math.atan2(sin_pe, cos_pe), delta_s, v, tk, tdk, s_dot,
            _desired(stretch, v1, k_v, delta_s, follower),
            _desired_rate(d, bdk, stretch, v1, v1_dot, k_v, delta_s, s_dot, follower), sx, sy)


@njit
def slot(path: np.ndarray, path_index: np.ndarray, d: float, sigma: float
         ) -> tuple[float, float]:
    """S3 / S7: the formation slot p(sigma) + d n(sigma) at baseline arc length sigma."""
    bx, by, _, ct, st, _, _ = geometry(path, path_index, sigma, True)
    return _offset_point(bx, by, ct, st, d)


@njit
def integral_term(out: np.ndarray, w: int, i: int, integral: bool, pi: np.ndarray) -> None:
    """S10 PI coordination: v_i^d gains k_I zeta_i, its rate k_I Delta s_i (0 while the
    integrator is clamped), from ``pi`` (2, W, N): (k_I zeta, the rate's gain)."""
    if integral:
        out[V_D, w, i] = out[V_D, w, i] + pi[0, w, i]
        out[V_D_DOT, w, i] = out[V_D_DOT, w, i] + pi[1, w, i] * out[DELTA_S, w, i]


@njit
def leader_error(path: np.ndarray, path_index: np.ndarray, sigma: float, qx: float,
                 qy: float) -> float:
    """S7: the leader's distance to its path (local projection, Newton from its target)."""
    sig = sigma
    for _ in range(3):
        px, py, _, c, s, k, _ = geometry(path, path_index, sig, False)
        ex, ey = qx - px, qy - py
        along = ex * c + ey * s
        normal = -ex * s + ey * c
        sig = sig + along / (1.0 - k * normal)
    px, py, _, _, _, _, _ = geometry(path, path_index, sig, False)
    return math.hypot(qx - px, qy - py)


@njit
def reward(fleet: np.ndarray, truth: np.ndarray, w: int, i: int, a0: float, a1: float,
           out: bool, left: int, terms: np.ndarray) -> float:
    """Vehicle i's reward terms in ``reward.TERMS`` order into ``terms[:, w, i]``, from the
    true quantities ``truth`` after the step and the clipped normalised action (a0, a1);
    returns their sum (a terminated world's non-finite sum becomes the worst reward,
    -sum(w) (1 + steps left)).

    Each penalty k charges its quantity (minus its reference) by ``reward.penalty`` at
    its scale (:data:`PENALTY_ROWS`, :data:`PENALTY_REFS`); then effort and termination.
    """
    total = 0.0
    for k in range(N_PENALTIES):
        x = truth[PENALTY_ROWS[k], w, i]
        ref = PENALTY_REFS[k]
        if ref >= 0:
            x = x - truth[ref, w, i]
        t = -fleet[WEIGHTS + k] * _penalty(x, fleet[SCALES + k])
        terms[k, w, i] = t
        total = t if k == 0 else total + t
    effort = -fleet[WEIGHTS + N_PENALTIES] * 0.5 * (a0 * a0 + a1 * a1)
    termination = -fleet[MAX_PENALTY] * left if out else 0.0
    terms[N_PENALTIES, w, i] = effort
    terms[N_PENALTIES + 1, w, i] = termination
    total = total + effort + termination
    if out and not math.isfinite(total):  # keep outputs finite even from a blown-up state
        total = -fleet[MAX_PENALTY] * (1.0 + left)
    return total


@njit
def evaluate(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray,
             vehicles: np.ndarray, q: np.ndarray, steps: np.ndarray, v1: np.ndarray,
             v1_dot: np.ndarray, sensed: bool, meas: np.ndarray, linked: bool,
             sigma_hat: np.ndarray, aoi: np.ndarray, graphed: bool, datum: np.ndarray,
             integral: bool, pi: np.ndarray, action: np.ndarray, rewarded: bool,
             layout: np.ndarray, low: np.ndarray, high: np.ndarray, truth: np.ndarray,
             measured: np.ndarray, extra: np.ndarray, terms: np.ndarray, rewards: np.ndarray,
             terminated: np.ndarray, obs: np.ndarray) -> None:
    """The frame, reward and observation of every world at state ``q`` (rows, W, N).

    Inputs: ``steps`` (W,) control steps taken, ``v1``/``v1_dot`` (W,) the leader's
    desired speed and its rate now; ``meas`` (5, W, N) this step's measurement errors
    when ``sensed`` (S8b); ``sigma_hat``/``aoi`` (W, N) each follower's predicted sigma_1
    and its age when ``linked`` (S8d); when ``graphed`` (S10), ``datum`` (W, N) each
    vehicle's true c_i (its in-neighbours' mean eta), ``sigma_hat``/``aoi`` the c_i it
    computes from its packets and their oldest age (for every vehicle), ``pi`` (2, W, N)
    the integral terms when ``integral``, and the S7 slot stays at vehicle 0's sigma plus
    b_i; ``action`` (W, N, 2) the clipped normalised
    action that led here (``rewarded``: else no reward is computed); ``layout`` (D,)
    the observation's quantity rows, ``low``/``high`` (D,) its bounds.

    Outputs: ``truth``/``measured`` (QUANTITIES, W, N) the quantities (``measured`` is
    only written when sensed or linked), ``extra`` (EXTRA_ROWS, W, N), ``terms``
    (len(reward.TERMS), W, N) the reward's terms, ``rewards`` (W, N), ``terminated``
    (W,), ``obs`` (W, N, D) float32: the measured quantities clipped to the bounds (0
    where not finite in a terminated world).
    """
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    dynamic = int(fleet[MODEL]) != VE.KINEMATIC_MODEL
    swaying = rows > SWAY
    noisy = sensed or linked
    src = measured if noisy else truth
    corridor, theta0 = fleet[CORRIDOR], fleet[THETA0]
    for w in range(nw):
        sigma1 = q[SIGMA, w, 0]
        out = False  # termination (truth): a vehicle left the corridor, or not finite
        for i in range(n):
            d, b, lap = vehicles[OFFSET_ROW, i], vehicles[SLOT_ROW, i], vehicles[LAP_ROW, i]
            fol = vehicles[FOLLOWER_ROW, i] != 0.0
            x, y, psi, v = q[X, w, i], q[Y, w, i], q[PSI, w, i], q[V, w, i]
            sigma = q[SIGMA, w, i]
            for k in range(rows):
                if not math.isfinite(q[k, w, i]):
                    out = True
            tx, ty, tth, tct, tst, tk, tdk, _, ts = target(path, path_index, theta0, d, sigma)
            cpsi, spsi = math.cos(psi), math.sin(psi)
            if dynamic:  # S9: the flow frame's course and total speed
                sway = q[SWAY, w, i] if swaying else 0.0
                _, _, cpsi, spsi, v = flow(swaying, cpsi, spsi, v, sway)
            g = quantities(path, path_index, fleet, d, b, fol, lap, x, y, cpsi, spsi, v, tx,
                           ty, tct, tst, tk, tdk, ts, datum[w, i] if graphed else sigma1,
                           v1[w], v1_dot[w])
            for k in range(BASE_QUANTITIES):
                truth[k, w, i] = g[k]
            if graphed:  # S7: the slot of the leader's (vehicle 0's) datum
                integral_term(truth, w, i, integral, pi)
                sx, sy = slot(path, path_index, d, sigma1 + b)
            else:
                sx, sy = g[10], g[11]
            if abs(g[0]) > corridor or abs(g[1]) > corridor:
                out = True
            extra[0, w, i], extra[1, w, i], extra[2, w, i] = tx, ty, tth
            extra[3, w, i], extra[4, w, i] = sx, sy
            extra[5, w, i] = (leader_error(path, path_index, sigma, x, y) if i == 0
                              else math.hypot(x - sx, y - sy))
            if noisy:
                mx, my, mc, ms, mv = x, y, cpsi, spsi, v
                if sensed:
                    mx, my, mv = x + meas[0, w, i], y + meas[1, w, i], v + meas[4, w, i]
                    mc, ms = _measured_heading(cpsi, spsi, meas[2, w, i], meas[3, w, i])
                heard = linked and (i > 0 or graphed)
                s1 = sigma_hat[w, i] if heard else sigma1
                g = quantities(path, path_index, fleet, d, b, fol, lap, mx, my, mc, ms, mv,
                               tx, ty, tct, tst, tk, tdk, ts, s1, v1[w], v1_dot[w])
                for k in range(BASE_QUANTITIES):
                    measured[k, w, i] = g[k]
                if graphed:
                    integral_term(measured, w, i, integral, pi)
                measured[AOI, w, i] = aoi[w, i] if heard else 0.0
            if dynamic:  # the S9 fields, measured as they are
                truth[R_OBS, w, i] = q[R, w, i]
                if swaying:
                    truth[SWAY_OBS, w, i] = q[SWAY, w, i]
                    truth[BETA_OBS, w, i] = math.atan2(q[SWAY, w, i], q[V, w, i])
                if noisy:
                    for k in (R_OBS, SWAY_OBS, BETA_OBS):
                        measured[k, w, i] = truth[k, w, i]
        terminated[w] = out
        left = max(int(fleet[MAX_STEPS]) - steps[w], 0)
        for i in range(n):
            if rewarded:
                rewards[w, i] = reward(fleet, truth, w, i, action[w, i, 0], action[w, i, 1],
                                       out, left, terms)
            for j in range(layout.shape[0]):
                val = src[layout[j], w, i]
                if val < low[j]:
                    val = low[j]
                elif val > high[j]:
                    val = high[j]
                if out and not math.isfinite(val):
                    val = 0.0
                obs[w, i, j] = val


# ---------------------------------------------------------------------------- one step
@njit
def commands(fleet: np.ndarray, action: np.ndarray, actuated: bool, applied_before: np.ndarray,
             act: np.ndarray, applied: np.ndarray, a: np.ndarray, r: np.ndarray,
             clipped: np.ndarray) -> None:
    """The task's action rule: the normalised ``action`` (W, N, 2) clipped to [-1, 1]
    into ``act``, the components outside counted into ``clipped`` (W, N); when
    ``actuated`` (S8c), the actuator's output after one period from ``applied_before``
    into ``applied`` (lag u = u_prev + g (c - u_prev), then the rate limit u = u_prev +
    clip(u - u_prev, -step, step)); the applied normalised command scaled to the
    physical commands ``a``, ``r`` (W, N) (S1: acceleration, yaw rate; S9: force,
    torque)."""
    gain, step = fleet[LAG_GAIN], fleet[RATE_STEP]
    out = applied if actuated else act  # the normalised command that acts
    for w in range(action.shape[0]):
        for i in range(action.shape[1]):
            count = 0
            for k in range(2):
                u = action[w, i, k]
                if abs(u) > 1.0:
                    count += 1
                if u < -1.0:
                    u = -1.0
                elif u > 1.0:
                    u = 1.0
                act[w, i, k] = u
                if actuated:
                    prev = applied_before[w, i, k]
                    if gain != 0.0:
                        u = prev + gain * (u - prev)
                    if step != 0.0:
                        change = u - prev
                        if change < -step:
                            change = -step
                        elif change > step:
                            change = step
                        u = prev + change
                    applied[w, i, k] = u
            clipped[w, i] = count
            a[w, i] = out[w, i, 0] * fleet[INPUT_MAX]
            r[w, i] = out[w, i, 1] * fleet[INPUT_MAX + 1]


@njit
def step(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray, vehicles: np.ndarray,
         q: np.ndarray, action: np.ndarray, actuated: bool, applied_before: np.ndarray,
         sensed: bool, meas: np.ndarray, drift: np.ndarray, act: np.ndarray,
         applied: np.ndarray, a: np.ndarray, r: np.ndarray, clipped: np.ndarray,
         out: np.ndarray) -> None:
    """One control period of the dynamics: :func:`commands` (normalised ``action`` in),
    then :func:`integrate` of ``q`` into ``out`` under the physical commands."""
    commands(fleet, action, actuated, applied_before, act, applied, a, r, clipped)
    integrate(path, path_index, fleet, vehicles, q, a, r, sensed, meas, drift, out)


@njit
def advance(path: np.ndarray, path_index: np.ndarray, fleet: np.ndarray, vehicles: np.ndarray,
            q: np.ndarray, steps: np.ndarray, action: np.ndarray, v1: np.ndarray,
            v1_dot: np.ndarray, layout: np.ndarray, low: np.ndarray, high: np.ndarray,
            act: np.ndarray, a: np.ndarray, r: np.ndarray, clipped: np.ndarray,
            out: np.ndarray, truth: np.ndarray, extra: np.ndarray, terms: np.ndarray,
            rewards: np.ndarray, terminated: np.ndarray, obs: np.ndarray) -> None:
    """One whole task step of the ideal world (no S8 conditions) in one call:
    :func:`step` into ``out``, then :func:`evaluate` at the new state (``steps`` its
    step counts, ``v1``/``v1_dot`` the leader's speed then)."""
    step(path, path_index, fleet, vehicles, q, action, False, act, False, NO_MEASUREMENT,
         NO_DRIFT, act, act, a, r, clipped, out)
    evaluate(path, path_index, fleet, vehicles, out, steps, v1, v1_dot, False, NO_MEASUREMENT,
             False, NO_LINK, NO_LINK, False, NO_LINK, False, NO_INTEGRAL, act, True, layout, low,
             high, truth, truth, extra, terms, rewards, terminated, obs)


#: placeholders of absent inputs (constants): measurement errors (5, W, N), drift (W, 2),
#: link (W, N), the integral terms (2, W, N), the action of an unrewarded evaluation (W, N, 2)
NO_MEASUREMENT = np.zeros((5, 1, 1))
NO_DRIFT = np.zeros((1, 2))
NO_LINK = np.zeros((1, 1))
NO_INTEGRAL = np.zeros((2, 1, 1))
NO_ACTION = np.zeros((1, 1, 2))
