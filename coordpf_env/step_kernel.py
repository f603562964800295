"""The fused, compiled step of the fleet simulator: one pass per vehicle-step.

Two kernels do all the per-vehicle work of a control step, for a batch of W worlds or
for one, in compiled code (numba, :mod:`coordpf_env.jit`):

- :func:`integrate`: the RK4 step of every vehicle under its held command (S1 or the
  S9 model's rates), the target law (S2) on the measured errors (S8b), the water
  current at every stage position (S8a); path look-ups by the compiled geometry
  (:mod:`coordpf_env.path_kernels`).
- :func:`evaluate`: the frame at the new state: targets and formation slots (S3),
  errors (S2; S9's flow frame), coordination error and speed reference with its rate
  (S4), both for the truth and for what the agents measure (S8b, S8d), the S7
  formation error, the reward's terms (``coordpf_env.reward``), termination, and the
  clipped float32 observation.

The equations are those of their modules (frenet, offset, coordination, reward,
vehicles, conditions, realised), written once as functions of numbers or arrays
(:func:`~coordpf_env.jit.equation`) and compiled here; this module holds the loops,
the order of evaluation (the RK4 scheme of :class:`~coordpf_env.core.FleetCore`) and
the indexing. What stays in numpy, per step and per world, is the random draws and
the bookkeeping of the S8 conditions (:mod:`coordpf_env.realised`) and the leader's
speed profile v_1^d(t).

The constants of a fleet travel as two arrays, ``fs`` (the scalars, at the indices
below) and ``veh`` (per-vehicle rows), and a path as its two kernel arrays: inner
functions take scalars and few arrays, which keeps their calls cheap.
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
from coordpf_env.path_kernels import geometry

KINEMATIC, UNICYCLE, AUV = 0, 1, 2
# fs: the fleet's scalars
MODEL, H, SUBSTEPS, K1, K_V, V_MAX, THETA0, CORRIDOR, MAX_STEPS, CLOSED, MAX_PENALTY, \
    CURRENT, IN0, IN1 = range(14)  # IN0, IN1: physical magnitude of the action components
WEIGHTS = 14  # 6 reward weights: cross_track, heading, along_track, coordination, speed, effort
SCALES = 20  # the 5 penalty scales of the first five
MP = 25  # 9 vehicle-model parameters (VehicleModel.kernel_params)
CP = 34  # 7 current-field parameters (Current.kernel_params)
FS_SIZE = 41
# veh: the per-vehicle rows
D_ROW, B_ROW, FOLLOWER, LAP = range(4)
#: rows of the observation-quantity arrays: the fields of coordpf_env.observation.Obs
QUANTITIES = 14
AOI, R_ROW, SWAY_ROW, BETA = 10, 11, 12, 13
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
_uniform = compiled(C.uniform_velocity)
_shear = compiled(C.shear_velocity)
_vortex = compiled(C.vortex_velocity)
_unicycle = compiled(VE.unicycle_rates)
_auv = compiled(VE.auv_rates)


def fleet_arrays(model: int, mp: list[float], h: float, substeps: int, k1: float, k_v: float,
                 v_max: float, theta0: float, corridor: float, max_steps: int,
                 closed: bool, weights: list[float], scales: list[float], max_penalty: float,
                 current: int, cp: list[float], d: np.ndarray, b: np.ndarray,
                 follower: np.ndarray, lap: np.ndarray, input_max: tuple[float, float]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(fs, veh): a fleet's constants as the kernels read them (module docstring)."""
    fs = np.zeros(FS_SIZE)
    fs[:14] = [model, h, substeps, k1, k_v, v_max, theta0, corridor, max_steps, float(closed),
               max_penalty, current, *input_max]
    fs[WEIGHTS:WEIGHTS + 6] = weights
    fs[SCALES:SCALES + 5] = scales
    fs[MP:MP + len(mp)] = mp
    fs[CP:CP + len(cp)] = cp
    veh = np.ascontiguousarray(np.stack([d, b, follower, lap]).astype(np.float64))
    return fs, veh


# ---------------------------------------------------------------------------- dynamics
@njit
def water(fs: np.ndarray, speed: float, direction: float, x: float, y: float
          ) -> tuple[float, float]:
    """S8a: the water velocity at (x, y); (speed, direction) the world's uniform drift."""
    kind = int(fs[CURRENT])
    if kind == C.UNIFORM:
        return _uniform(speed, direction)
    p = CP
    if kind == C.SHEAR:
        return _shear(x, y, fs[p], fs[p + 1], fs[p + 2], fs[p + 3], fs[p + 4], fs[p + 5],
                      fs[p + 6])
    return _vortex(x, y, fs[p], fs[p + 1], fs[p + 2], fs[p + 3], fs[p + 4], fs[p + 5])


@njit
def sigma_rate(pf: np.ndarray, pi: np.ndarray, k1: float, d: float, x: float, y: float,
               c: float, s: float, v: float, sigma: float) -> float:
    """S2 target law on the baseline parameter: sigma' = (k1 s_e + v cos psi_e) / (1 - d kappa),
    for a (measured) pose (x, y), heading (c, s) and speed v."""
    bx, by, _, ct, st, kap, _ = geometry(pf, pi, sigma, False)
    px, py = _offset_point(bx, by, ct, st, d)
    s_e, _, cos_pe, _ = _frenet(x, y, c, s, px, py, ct, st)
    return _target_speed(s_e, v, cos_pe, k1) / (1.0 - d * kap)


@njit
def kinematic_rates(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, d: float, x: float,
                    y: float, v: float, sigma: float, cpsi: float, spsi: float, a: float,
                    r: float, sensed: bool, mx: float, my: float, mc: float, ms: float,
                    mv: float, ws: float, wd: float) -> tuple[float, float, float, float, float]:
    """S1 (+ S8a) and the S2 target law: (x', y', psi', v', sigma'); (mx, my, mc, ms, mv)
    the held measurement errors (S8b), (ws, wd) the world's drift (S8a)."""
    dx, dy = v * cpsi, v * spsi
    if fs[CURRENT] != 0.0:
        wx, wy = water(fs, ws, wd, x, y)
        dx, dy = dx + wx, dy + wy
    dv = a
    if (v <= 0.0 and a < 0.0) or (v >= fs[V_MAX] and a > 0.0):  # cut at a bound it pushes
        dv = 0.0
    if sensed:  # S8b: the on-board rabbit integrates the measured errors
        c, s = _measured_heading(cpsi, spsi, mc, ms)
        ds = sigma_rate(pf, pi, fs[K1], d, x + mx, y + my, c, s, v + mv, sigma)
    else:
        ds = sigma_rate(pf, pi, fs[K1], d, x, y, cpsi, spsi, v, sigma)
    return dx, dy, r, dv, ds


@njit
def flow(model: int, cpsi: float, spsi: float, u: float, sway: float
         ) -> tuple[float, float, float, float, float]:
    """S9 / eq. 5: (water-relative velocity x', y'; course cos psi_W, sin psi_W; speed v_t);
    the unicycle's course is its heading and v_t its signed v; at v_t = 0 the AUV's
    course is its heading."""
    if model != AUV:
        return u * cpsi, u * spsi, cpsi, spsi, u
    vx, vy = u * cpsi - sway * spsi, u * spsi + sway * cpsi  # R(psi) [u, v] (eq. 3)
    v_t = math.hypot(u, sway)
    if v_t > 0.0:
        return vx, vy, vx / v_t, vy / v_t, v_t
    return vx, vy, cpsi, spsi, v_t


@njit
def dynamic_rates(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, d: float, x: float,
                  y: float, psi: float, u: float, sigma: float, r: float, sway: float,
                  force: float, torque: float, sensed: bool, mx: float, my: float, mc: float,
                  ms: float, mv: float, ws: float, wd: float
                  ) -> tuple[float, float, float, float, float, float, float]:
    """dq/dt of an S9 model (rows x, y, psi, u, sigma, r, sway): eq. 3 kinematics (+ S8a
    on the water-relative velocity), the model's rates, the S2 target law on the
    flow-frame errors (measured under S8b)."""
    model = int(fs[MODEL])
    vx, vy, cw, sw, v_t = flow(model, math.cos(psi), math.sin(psi), u, sway)
    if fs[CURRENT] != 0.0:
        wx, wy = water(fs, ws, wd, x, y)
        vx, vy = vx + wx, vy + wy
    p = MP
    if model == AUV:
        du, dsway, dr = _auv(u, sway, r, force, torque, fs[p], fs[p + 1], fs[p + 2],
                             fs[p + 3], fs[p + 4], fs[p + 5], fs[p + 6], fs[p + 7], fs[p + 8])
    else:
        du, dr = _unicycle(u, r, force, torque, fs[p], fs[p + 1], fs[p + 2], fs[p + 3])
        dsway = 0.0
    if sensed:
        c, s = _measured_heading(cw, sw, mc, ms)
        ds = sigma_rate(pf, pi, fs[K1], d, x + mx, y + my, c, s, v_t + mv, sigma)
    else:
        ds = sigma_rate(pf, pi, fs[K1], d, x, y, cw, sw, v_t, sigma)
    return vx, vy, r, du, ds, dr, dsway


@njit
def held(sensed: bool, meas: np.ndarray, w: int, i: int
         ) -> tuple[float, float, float, float, float]:
    """Vehicle i's held measurement errors (x, y, cos e_psi, sin e_psi, v) (S8b), or none."""
    if sensed:
        return meas[0, w, i], meas[1, w, i], meas[2, w, i], meas[3, w, i], meas[4, w, i]
    return 0.0, 0.0, 1.0, 0.0, 0.0


@njit
def integrate(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, veh: np.ndarray,
              q: np.ndarray, a: np.ndarray, r: np.ndarray, sensed: bool, meas: np.ndarray,
              drift: np.ndarray, out: np.ndarray) -> None:
    """One control period of every vehicle (RK4, ``substeps`` sub-steps, command held).

    ``q`` (rows, W, N) the state, ``a``/``r`` (W, N) the applied physical commands
    (clipped; S9: force, torque), ``meas`` (5, W, N) the held measurement errors (x, y,
    cos e_psi, sin e_psi, v) when ``sensed``, ``drift`` (W, 2) each world's uniform
    current (speed, direction); writes the new state into ``out``.
    """
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    model = int(fs[MODEL])
    h, substeps = fs[H], int(fs[SUBSTEPS])
    hh, h6 = 0.5 * h, h / 6.0
    for w in range(nw):
        ws, wd = (drift[w, 0], drift[w, 1]) if fs[CURRENT] != 0.0 else (0.0, 0.0)
        for i in range(n):
            d = veh[D_ROW, i]
            mx, my, mc, ms, mv = held(sensed, meas, w, i)
            x, y, psi, v, sg = q[0, w, i], q[1, w, i], q[2, w, i], q[3, w, i], q[4, w, i]
            aa, rr = a[w, i], r[w, i]
            if model == KINEMATIC:
                # psi' = r is constant over the step, so the RK4 stage headings are psi,
                # psi + r h/2 (twice) and psi + r h: cos/sin follow by angle addition.
                ch, sh = math.cos(0.5 * h * rr), math.sin(0.5 * h * rr)
                cf, sf = 1.0 - 2.0 * sh * sh, 2.0 * sh * ch  # cos, sin of r h
                for _ in range(substeps):
                    c0, s0 = math.cos(psi), math.sin(psi)
                    c1, s1 = c0 * ch - s0 * sh, s0 * ch + c0 * sh
                    c3, s3 = c0 * cf - s0 * sf, s0 * cf + c0 * sf
                    k1 = kinematic_rates(pf, pi, fs, d, x, y, v, sg, c0, s0, aa, rr, sensed,
                                         mx, my, mc, ms, mv, ws, wd)
                    k2 = kinematic_rates(pf, pi, fs, d, x + k1[0] * hh, y + k1[1] * hh,
                                         v + k1[3] * hh, sg + k1[4] * hh, c1, s1, aa, rr,
                                         sensed, mx, my, mc, ms, mv, ws, wd)
                    k3 = kinematic_rates(pf, pi, fs, d, x + k2[0] * hh, y + k2[1] * hh,
                                         v + k2[3] * hh, sg + k2[4] * hh, c1, s1, aa, rr,
                                         sensed, mx, my, mc, ms, mv, ws, wd)
                    k4 = kinematic_rates(pf, pi, fs, d, x + k3[0] * h, y + k3[1] * h,
                                         v + k3[3] * h, sg + k3[4] * h, c3, s3, aa, rr,
                                         sensed, mx, my, mc, ms, mv, ws, wd)
                    # q += h/6 (k1 + 2 k2 + 2 k3 + k4), in the numpy core's order
                    x = x + ((((k2[0] + k3[0]) * 2.0) + k1[0]) + k4[0]) * h6
                    y = y + ((((k2[1] + k3[1]) * 2.0) + k1[1]) + k4[1]) * h6
                    psi = psi + ((((k2[2] + k3[2]) * 2.0) + k1[2]) + k4[2]) * h6
                    v = v + ((((k2[3] + k3[3]) * 2.0) + k1[3]) + k4[3]) * h6
                    sg = sg + ((((k2[4] + k3[4]) * 2.0) + k1[4]) + k4[4]) * h6
                    if v < 0.0:  # S1: v in [0, v_max] (NaN stays NaN)
                        v = 0.0
                    elif v > fs[V_MAX]:
                        v = fs[V_MAX]
                out[0, w, i], out[1, w, i], out[2, w, i] = x, y, psi
                out[3, w, i], out[4, w, i] = v, sg
                continue
            yr = q[5, w, i]
            sw = q[6, w, i] if rows > 6 else 0.0
            for _ in range(substeps):  # classic RK4 on the seven rows
                g1 = dynamic_rates(pf, pi, fs, d, x, y, psi, v, sg, yr, sw, aa, rr, sensed,
                                   mx, my, mc, ms, mv, ws, wd)
                g2 = dynamic_rates(pf, pi, fs, d, x + hh * g1[0], y + hh * g1[1],
                                   psi + hh * g1[2], v + hh * g1[3], sg + hh * g1[4],
                                   yr + hh * g1[5], sw + hh * g1[6], aa, rr, sensed,
                                   mx, my, mc, ms, mv, ws, wd)
                g3 = dynamic_rates(pf, pi, fs, d, x + hh * g2[0], y + hh * g2[1],
                                   psi + hh * g2[2], v + hh * g2[3], sg + hh * g2[4],
                                   yr + hh * g2[5], sw + hh * g2[6], aa, rr, sensed,
                                   mx, my, mc, ms, mv, ws, wd)
                g4 = dynamic_rates(pf, pi, fs, d, x + h * g3[0], y + h * g3[1],
                                   psi + h * g3[2], v + h * g3[3], sg + h * g3[4],
                                   yr + h * g3[5], sw + h * g3[6], aa, rr, sensed,
                                   mx, my, mc, ms, mv, ws, wd)
                x = x + h6 * (g1[0] + 2.0 * (g2[0] + g3[0]) + g4[0])
                y = y + h6 * (g1[1] + 2.0 * (g2[1] + g3[1]) + g4[1])
                psi = psi + h6 * (g1[2] + 2.0 * (g2[2] + g3[2]) + g4[2])
                v = v + h6 * (g1[3] + 2.0 * (g2[3] + g3[3]) + g4[3])
                sg = sg + h6 * (g1[4] + 2.0 * (g2[4] + g3[4]) + g4[4])
                yr = yr + h6 * (g1[5] + 2.0 * (g2[5] + g3[5]) + g4[5])
                sw = sw + h6 * (g1[6] + 2.0 * (g2[6] + g3[6]) + g4[6])
            out[0, w, i], out[1, w, i], out[2, w, i] = x, y, psi
            out[3, w, i], out[4, w, i], out[5, w, i] = v, sg, yr
            if rows > 6:
                out[6, w, i] = sw


@njit
def derivative(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, veh: np.ndarray,
               q: np.ndarray, a: np.ndarray, r: np.ndarray, sensed: bool, meas: np.ndarray,
               drift: np.ndarray, out: np.ndarray) -> None:
    """The vector field dq/dt at ``q`` (rows, W, N) under held commands, into ``out``
    (what each RK4 stage of :func:`integrate` evaluates)."""
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    for w in range(nw):
        ws, wd = (drift[w, 0], drift[w, 1]) if fs[CURRENT] != 0.0 else (0.0, 0.0)
        for i in range(n):
            mx, my, mc, ms, mv = held(sensed, meas, w, i)
            x, y, psi, v, sg = q[0, w, i], q[1, w, i], q[2, w, i], q[3, w, i], q[4, w, i]
            d = veh[D_ROW, i]
            if int(fs[MODEL]) == KINEMATIC:
                g5 = kinematic_rates(pf, pi, fs, d, x, y, v, sg, math.cos(psi), math.sin(psi),
                                     a[w, i], r[w, i], sensed, mx, my, mc, ms, mv, ws, wd)
                for j in range(5):
                    out[j, w, i] = g5[j]
            else:
                g7 = dynamic_rates(pf, pi, fs, d, x, y, psi, v, sg, q[5, w, i],
                                   q[6, w, i] if rows > 6 else 0.0, a[w, i], r[w, i], sensed,
                                   mx, my, mc, ms, mv, ws, wd)
                for j in range(rows):
                    out[j, w, i] = g7[j]


# ---------------------------------------------------------------------------- frame
@njit
def target(pf: np.ndarray, pi: np.ndarray, theta0: float, d: float, sigma: float
           ) -> tuple[float, float, float, float, float, float, float, float, float]:
    """S3: a vehicle's own-path sample at baseline arc length sigma: (x, y, theta, cos,
    sin, kappa_i, dkappa_i, stretch, s_i), the fields of ``offset.OffsetSample``."""
    bx, by, th, ct, st, bk, bdk = geometry(pf, pi, sigma, True)
    stretch = 1.0 - d * bk
    tx, ty = _offset_point(bx, by, ct, st, d)
    tk, tdk = _own_curvature(bk, bdk, stretch)
    return tx, ty, th, ct, st, tk, tdk, stretch, _own_arc(sigma, d, th, theta0)


@njit
def quantities(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, d: float, b: float,
               follower: bool, lap: float, x: float, y: float, c: float, s: float, v: float,
               tx: float, ty: float, tct: float, tst: float, tk: float, tdk: float,
               ts: float, sigma1: float, v1: float, v1_dot: float
               ) -> tuple[float, float, float, float, float, float, float, float, float,
                          float, float, float]:
    """The ten observation quantities (s_e, y_e, psi_e, delta_s, v, kappa, dkappa, s_dot,
    v_d, v_d_dot) of a pose (x, y), heading (c, s), speed v relative to its own target
    (tx, ty, cos, sin, kappa_i, dkappa_i, s_i), with the leader's datum ``sigma1``; then
    the formation slot (x, y) at sigma1 + b (S2, S3, S4)."""
    s_e, y_e, cos_pe, sin_pe = _frenet(x, y, c, s, tx, ty, tct, tst)
    s_dot = _target_speed(s_e, v, cos_pe, fs[K1])
    slot_sigma = sigma1 + b  # the leader's datum plus the slot offset
    bx, by, bth, bct, bst, bk, bdk = geometry(pf, pi, slot_sigma, True)
    stretch = 1.0 - d * bk
    sx, sy = _offset_point(bx, by, bct, bst, d)
    delta_s = _own_arc(slot_sigma, d, bth, fs[THETA0]) - ts
    if fs[CLOSED] != 0.0:
        delta_s = _wrap_lap(delta_s, lap)
    k_v = fs[K_V]
    return (s_e, y_e, math.atan2(sin_pe, cos_pe), delta_s, v, tk, tdk, s_dot,
            _desired(stretch, v1, k_v, delta_s, follower),
            _desired_rate(d, bdk, stretch, v1, v1_dot, k_v, delta_s, s_dot, follower), sx, sy)


@njit
def leader_error(pf: np.ndarray, pi: np.ndarray, sigma: float, qx: float, qy: float) -> float:
    """S7: the leader's distance to its path (local projection, Newton from its target)."""
    sig = sigma
    for _ in range(3):
        px, py, _, c, s, k, _ = geometry(pf, pi, sig, False)
        ex, ey = qx - px, qy - py
        along = ex * c + ey * s
        normal = -ex * s + ey * c
        sig = sig + along / (1.0 - k * normal)
    px, py, _, _, _, _, _ = geometry(pf, pi, sig, False)
    return math.hypot(qx - px, qy - py)


@njit
def reward_terms(fs: np.ndarray, s_e: float, y_e: float, psi_e: float, delta_s: float,
                 speed_error: float, a0: float, a1: float, out: bool, left: int
                 ) -> tuple[float, float, float, float, float, float, float, float]:
    """The reward's terms in ``reward.TERMS`` order, from the true quantities after the
    step and the clipped normalised action (a0, a1), then their sum (a terminated
    world's non-finite sum becomes the worst reward, -sum(w) (1 + steps left))."""
    w, sc = WEIGHTS, SCALES
    t0 = -fs[w] * _penalty(y_e, fs[sc])
    t1 = -fs[w + 1] * _penalty(psi_e, fs[sc + 1])
    t2 = -fs[w + 2] * _penalty(s_e, fs[sc + 2])
    t3 = -fs[w + 3] * _penalty(delta_s, fs[sc + 3])
    t4 = -fs[w + 4] * _penalty(speed_error, fs[sc + 4])
    t5 = -fs[w + 5] * 0.5 * (a0 * a0 + a1 * a1)
    t6 = -fs[MAX_PENALTY] * left if out else 0.0
    total = t0 + t1 + t2 + t3 + t4 + t5 + t6
    if out and not math.isfinite(total):  # keep outputs finite even from a blown-up state
        total = -fs[MAX_PENALTY] * (1.0 + left)
    return t0, t1, t2, t3, t4, t5, t6, total


@njit
def evaluate(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, veh: np.ndarray,
             q: np.ndarray, steps: np.ndarray, v1: np.ndarray, v1_dot: np.ndarray,
             sensed: bool, meas: np.ndarray, linked: bool, sigma_hat: np.ndarray,
             aoi: np.ndarray, action: np.ndarray, rewarded: bool, layout: np.ndarray,
             low: np.ndarray, high: np.ndarray, truth: np.ndarray, measured: np.ndarray,
             extra: np.ndarray, terms: np.ndarray, reward: np.ndarray,
             terminated: np.ndarray, obs: np.ndarray) -> None:
    """The frame, reward and observation of every world at state ``q`` (rows, W, N).

    Inputs: ``steps`` (W,) control steps taken, ``v1``/``v1_dot`` (W,) the leader's
    desired speed and its rate now; ``meas`` (5, W, N) this step's measurement errors
    when ``sensed`` (S8b); ``sigma_hat``/``aoi`` (W, N) each follower's predicted sigma_1
    and its age when ``linked`` (S8d); ``action`` (W, N, 2) the clipped normalised
    action that led here (``rewarded``: else no reward is computed); ``layout`` (D,)
    the observation's quantity rows, ``low``/``high`` (D,) its bounds.

    Outputs: ``truth``/``measured`` (QUANTITIES, W, N) the quantities (``measured`` is
    only written when sensed or linked), ``extra`` (EXTRA_ROWS, W, N), ``terms`` (7, W,
    N) the reward's terms in ``reward.TERMS`` order, ``reward`` (W, N), ``terminated``
    (W,), ``obs`` (W, N, D) float32: the measured quantities clipped to the bounds (0
    where not finite in a terminated world).
    """
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    model = int(fs[MODEL])
    noisy = sensed or linked
    src = measured if noisy else truth
    corridor, theta0 = fs[CORRIDOR], fs[THETA0]
    for w in range(nw):
        sigma1 = q[4, w, 0]
        out = False  # termination (truth): a vehicle left the corridor, or not finite
        for i in range(n):
            d, b, lap = veh[D_ROW, i], veh[B_ROW, i], veh[LAP, i]
            fol = veh[FOLLOWER, i] != 0.0
            x, y, psi, v, sigma = q[0, w, i], q[1, w, i], q[2, w, i], q[3, w, i], q[4, w, i]
            for k in range(rows):
                if not math.isfinite(q[k, w, i]):
                    out = True
            tx, ty, tth, tct, tst, tk, tdk, _, ts = target(pf, pi, theta0, d, sigma)
            cpsi, spsi = math.cos(psi), math.sin(psi)
            if model != KINEMATIC:  # S9: the flow frame's course and total speed
                sway = q[6, w, i] if model == AUV else 0.0
                _, _, cpsi, spsi, v = flow(model, cpsi, spsi, v, sway)
            g = quantities(pf, pi, fs, d, b, fol, lap, x, y, cpsi, spsi, v, tx, ty, tct, tst,
                           tk, tdk, ts, sigma1, v1[w], v1_dot[w])
            for k in range(10):
                truth[k, w, i] = g[k]
            sx, sy = g[10], g[11]
            if abs(g[0]) > corridor or abs(g[1]) > corridor:
                out = True
            extra[0, w, i], extra[1, w, i], extra[2, w, i] = tx, ty, tth
            extra[3, w, i], extra[4, w, i] = sx, sy
            extra[5, w, i] = (leader_error(pf, pi, sigma, x, y) if i == 0
                              else math.hypot(x - sx, y - sy))
            if noisy:
                mx, my, mc, ms, mv = x, y, cpsi, spsi, v
                if sensed:
                    mx, my, mv = x + meas[0, w, i], y + meas[1, w, i], v + meas[4, w, i]
                    mc, ms = _measured_heading(cpsi, spsi, meas[2, w, i], meas[3, w, i])
                s1 = sigma_hat[w, i] if (linked and i > 0) else sigma1
                g = quantities(pf, pi, fs, d, b, fol, lap, mx, my, mc, ms, mv, tx, ty, tct,
                               tst, tk, tdk, ts, s1, v1[w], v1_dot[w])
                for k in range(10):
                    measured[k, w, i] = g[k]
                measured[AOI, w, i] = aoi[w, i] if (linked and i > 0) else 0.0
            if model != KINEMATIC:  # the S9 fields, measured as they are
                truth[R_ROW, w, i] = q[5, w, i]
                if model == AUV:
                    truth[SWAY_ROW, w, i] = q[6, w, i]
                    truth[BETA, w, i] = math.atan2(q[6, w, i], q[3, w, i])
                if noisy:
                    for k in (R_ROW, SWAY_ROW, BETA):
                        measured[k, w, i] = truth[k, w, i]
        terminated[w] = out
        left = max(int(fs[MAX_STEPS]) - steps[w], 0)
        for i in range(n):
            if rewarded:
                t = reward_terms(fs, truth[0, w, i], truth[1, w, i], truth[2, w, i],
                                 truth[3, w, i], truth[4, w, i] - truth[8, w, i],
                                 action[w, i, 0], action[w, i, 1], out, left)
                for k in range(7):
                    terms[k, w, i] = t[k]
                reward[w, i] = t[7]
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
def commands(fs: np.ndarray, action: np.ndarray, act: np.ndarray, a: np.ndarray,
             r: np.ndarray, clipped: np.ndarray) -> None:
    """The task's action rule: the normalised ``action`` (W, N, 2) clipped to [-1, 1]
    into ``act``, the components outside counted into ``clipped`` (W, N), and scaled to
    the physical commands ``a``, ``r`` (W, N) (S1: acceleration, yaw rate; S9: force,
    torque)."""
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
            clipped[w, i] = count
            a[w, i] = act[w, i, 0] * fs[IN0]
            r[w, i] = act[w, i, 1] * fs[IN1]


@njit
def advance(pf: np.ndarray, pi: np.ndarray, fs: np.ndarray, veh: np.ndarray,
            q: np.ndarray, steps: np.ndarray, action: np.ndarray, v1: np.ndarray,
            v1_dot: np.ndarray, layout: np.ndarray, low: np.ndarray, high: np.ndarray,
            act: np.ndarray, a: np.ndarray, r: np.ndarray, clipped: np.ndarray,
            out: np.ndarray, truth: np.ndarray, extra: np.ndarray, terms: np.ndarray,
            reward: np.ndarray, terminated: np.ndarray, obs: np.ndarray) -> None:
    """One whole task step of the ideal world (no S8 conditions) in one call:
    :func:`commands`, :func:`integrate` into ``out``, then :func:`evaluate` at the new
    state (``steps`` its step counts, ``v1``/``v1_dot`` the leader's speed then)."""
    commands(fs, action, act, a, r, clipped)
    integrate(pf, pi, fs, veh, q, a, r, False, meas_none, drift_none, out)
    evaluate(pf, pi, fs, veh, out, steps, v1, v1_dot, False, meas_none, False, link_none,
             link_none, act, True, layout, low, high, truth, truth, extra, terms, reward,
             terminated, obs)


meas_none = np.zeros((5, 1, 1))  # placeholders of the absent conditions (constants)
drift_none = np.zeros((1, 2))
link_none = np.zeros((1, 1))
