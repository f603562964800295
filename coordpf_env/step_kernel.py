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
vehicles, conditions), written once as functions of numbers or arrays and compiled
here by :func:`~coordpf_env.jit.compiled`; this module holds only the loops, the
order of evaluation (the RK4 scheme of :class:`~coordpf_env.core.FleetCore`) and the
indexing. What stays in numpy, per step and per world, is the random draws and the
bookkeeping of the S8 conditions (:mod:`coordpf_env.realised`) and the leader's speed
profile v_1^d(t).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from coordpf_env import conditions as C
from coordpf_env import coordination as CO
from coordpf_env import frenet as FR
from coordpf_env import offset as OF
from coordpf_env import realised as RE
from coordpf_env import reward as RW
from coordpf_env import vehicles as VE
from coordpf_env.jit import compiled, njit
from coordpf_env.path_kernels import PathKernel, geometry

KINEMATIC, UNICYCLE, AUV = 0, 1, 2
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


class Fleet(NamedTuple):
    """The constants of a :class:`~coordpf_env.core.FleetCore` the kernels read."""

    model: int  # KINEMATIC, UNICYCLE or AUV
    mp: np.ndarray  # the model's kernel_params()
    h: float  # RK4 sub-step [s]
    substeps: int
    k1: float
    k_v: float
    v_max: float
    theta0: float
    corridor: float
    max_steps: int
    d: np.ndarray  # (N,) lateral offsets
    b: np.ndarray  # (N,) along-path slot offsets
    follower: np.ndarray  # (N,) bool
    lap: np.ndarray  # (N,) own lap lengths; unused on an open path
    closed: bool
    weights: np.ndarray  # (6,) reward weights: cross, heading, along, coordination, speed, effort
    scales: np.ndarray  # (5,) the penalty scales of the first five
    max_penalty: float  # sum of the weights
    current: int  # 0 (none) or a field kind of coordpf_env.conditions
    cp: np.ndarray  # the field's kernel_params()


# ---------------------------------------------------------------------------- dynamics
@njit
def _water(f: Fleet, drift: np.ndarray, w: int, x: float, y: float) -> tuple[float, float]:
    """S8a: the water velocity at (x, y) in world w."""
    if f.current == C.UNIFORM:
        return _uniform(drift[w, 0], drift[w, 1])
    cp = f.cp
    if f.current == C.SHEAR:
        return _shear(x, y, cp[0], cp[1], cp[2], cp[3], cp[4], cp[5], cp[6])
    return _vortex(x, y, cp[0], cp[1], cp[2], cp[3], cp[4], cp[5])


@njit
def _sigma_rate(f: Fleet, p: PathKernel, d: float, x: float, y: float, c: float, s: float,
                v: float, sigma: float) -> float:
    """S2 target law on the baseline parameter: sigma' = (k1 s_e + v cos psi_e) / (1 - d kappa),
    for a (measured) pose (x, y), heading (c, s) and speed v."""
    bx, by, _, ct, st, kap, _ = geometry(p.kind, p.fp, p.ta, p.tb, p.tc, p.td, p.ie, sigma,
                                         False)
    px, py = _offset_point(bx, by, ct, st, d)
    s_e, _, cos_pe, _ = _frenet(x, y, c, s, px, py, ct, st)
    return _target_speed(s_e, v, cos_pe, f.k1) / (1.0 - d * kap)


@njit
def kinematic_rates(f: Fleet, p: PathKernel, i: int, w: int, x: float, y: float, v: float,
                    sigma: float, cpsi: float, spsi: float, a: float, r: float,
                    sensed: bool, meas: np.ndarray, drift: np.ndarray
                    ) -> tuple[float, float, float, float, float]:
    """S1 (+ S8a) and the S2 target law: (x', y', psi', v', sigma') of vehicle i."""
    dx, dy = v * cpsi, v * spsi
    if f.current != 0:
        wx, wy = _water(f, drift, w, x, y)
        dx, dy = dx + wx, dy + wy
    dv = a
    if (v <= 0.0 and a < 0.0) or (v >= f.v_max and a > 0.0):  # cut at a bound it pushes
        dv = 0.0
    d = f.d[i]
    if sensed:  # S8b: the on-board rabbit integrates the measured errors
        c, s = _measured_heading(cpsi, spsi, meas[2, w, i], meas[3, w, i])
        ds = _sigma_rate(f, p, d, x + meas[0, w, i], y + meas[1, w, i], c, s,
                         v + meas[4, w, i], sigma)
    else:
        ds = _sigma_rate(f, p, d, x, y, cpsi, spsi, v, sigma)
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
def dynamic_rates(f: Fleet, p: PathKernel, i: int, w: int, qs: np.ndarray, force: float,
                  torque: float, sensed: bool, meas: np.ndarray, drift: np.ndarray,
                  out: np.ndarray) -> None:
    """dq/dt of an S9 model's stage state ``qs`` (rows) into ``out``: eq. 3 kinematics
    (+ S8a on the water-relative velocity), the model's rates, the S2 target law on the
    flow-frame errors (measured under S8b)."""
    x, y, psi, u, sigma, r = qs[0], qs[1], qs[2], qs[3], qs[4], qs[5]
    sway = qs[6] if f.model == AUV else 0.0
    vx, vy, cw, sw, v_t = flow(f.model, math.cos(psi), math.sin(psi), u, sway)
    if f.current != 0:
        wx, wy = _water(f, drift, w, x, y)
        vx, vy = vx + wx, vy + wy
    out[0], out[1], out[2] = vx, vy, r
    mp = f.mp
    if f.model == AUV:
        out[3], out[6], out[5] = _auv(u, sway, r, force, torque, mp[0], mp[1], mp[2], mp[3],
                                      mp[4], mp[5], mp[6], mp[7], mp[8])
    else:
        out[3], out[5] = _unicycle(u, r, force, torque, mp[0], mp[1], mp[2], mp[3])
    d = f.d[i]
    if sensed:
        c, s = _measured_heading(cw, sw, meas[2, w, i], meas[3, w, i])
        out[4] = _sigma_rate(f, p, d, x + meas[0, w, i], y + meas[1, w, i], c, s,
                             v_t + meas[4, w, i], sigma)
    else:
        out[4] = _sigma_rate(f, p, d, x, y, cw, sw, v_t, sigma)


@njit
def _step_kinematic(f: Fleet, p: PathKernel, q: np.ndarray, a: np.ndarray, r: np.ndarray,
                    sensed: bool, meas: np.ndarray, drift: np.ndarray, out: np.ndarray,
                    w: int, i: int) -> None:
    h = f.h
    x, y, psi, v, sg = q[0, w, i], q[1, w, i], q[2, w, i], q[3, w, i], q[4, w, i]
    aa, rr = a[w, i], r[w, i]
    # psi' = r is constant over the step, so the RK4 stage headings are psi, psi + r h/2
    # (twice) and psi + r h: their cosines and sines follow by angle addition.
    ch, sh = math.cos(0.5 * h * rr), math.sin(0.5 * h * rr)
    cf, sf = 1.0 - 2.0 * sh * sh, 2.0 * sh * ch  # cos, sin of r h
    hh, h6 = 0.5 * h, h / 6.0
    for _ in range(f.substeps):
        c0, s0 = math.cos(psi), math.sin(psi)
        c1, s1 = c0 * ch - s0 * sh, s0 * ch + c0 * sh
        c3, s3 = c0 * cf - s0 * sf, s0 * cf + c0 * sf
        k1 = kinematic_rates(f, p, i, w, x, y, v, sg, c0, s0, aa, rr, sensed, meas, drift)
        k2 = kinematic_rates(f, p, i, w, x + k1[0] * hh, y + k1[1] * hh, v + k1[3] * hh,
                             sg + k1[4] * hh, c1, s1, aa, rr, sensed, meas, drift)
        k3 = kinematic_rates(f, p, i, w, x + k2[0] * hh, y + k2[1] * hh, v + k2[3] * hh,
                             sg + k2[4] * hh, c1, s1, aa, rr, sensed, meas, drift)
        k4 = kinematic_rates(f, p, i, w, x + k3[0] * h, y + k3[1] * h, v + k3[3] * h,
                             sg + k3[4] * h, c3, s3, aa, rr, sensed, meas, drift)
        # q += h/6 (k1 + 2 k2 + 2 k3 + k4), in the numpy core's order of operations
        x = x + ((((k2[0] + k3[0]) * 2.0) + k1[0]) + k4[0]) * h6
        y = y + ((((k2[1] + k3[1]) * 2.0) + k1[1]) + k4[1]) * h6
        psi = psi + ((((k2[2] + k3[2]) * 2.0) + k1[2]) + k4[2]) * h6
        v = v + ((((k2[3] + k3[3]) * 2.0) + k1[3]) + k4[3]) * h6
        sg = sg + ((((k2[4] + k3[4]) * 2.0) + k1[4]) + k4[4]) * h6
        if v < 0.0:  # S1: v in [0, v_max]
            v = 0.0
        elif v > f.v_max:
            v = f.v_max
    out[0, w, i], out[1, w, i], out[2, w, i], out[3, w, i], out[4, w, i] = x, y, psi, v, sg


@njit
def _step_dynamic(f: Fleet, p: PathKernel, q: np.ndarray, a: np.ndarray, r: np.ndarray,
                  sensed: bool, meas: np.ndarray, drift: np.ndarray, out: np.ndarray,
                  w: int, i: int) -> None:
    rows = q.shape[0]
    h = f.h
    qs = np.empty(rows)
    tmp = np.empty(rows)
    k1, k2, k3, k4 = np.empty(rows), np.empty(rows), np.empty(rows), np.empty(rows)
    for k in range(rows):
        qs[k] = q[k, w, i]
    hh, h6 = 0.5 * h, h / 6.0
    for _ in range(f.substeps):
        dynamic_rates(f, p, i, w, qs, a[w, i], r[w, i], sensed, meas, drift, k1)
        for k in range(rows):
            tmp[k] = qs[k] + hh * k1[k]
        dynamic_rates(f, p, i, w, tmp, a[w, i], r[w, i], sensed, meas, drift, k2)
        for k in range(rows):
            tmp[k] = qs[k] + hh * k2[k]
        dynamic_rates(f, p, i, w, tmp, a[w, i], r[w, i], sensed, meas, drift, k3)
        for k in range(rows):
            tmp[k] = qs[k] + h * k3[k]
        dynamic_rates(f, p, i, w, tmp, a[w, i], r[w, i], sensed, meas, drift, k4)
        for k in range(rows):
            qs[k] = qs[k] + h6 * (k1[k] + 2.0 * (k2[k] + k3[k]) + k4[k])
    for k in range(rows):
        out[k, w, i] = qs[k]


@njit
def integrate(f: Fleet, p: PathKernel, q: np.ndarray, a: np.ndarray, r: np.ndarray,
              sensed: bool, meas: np.ndarray, drift: np.ndarray, out: np.ndarray) -> None:
    """One control period of every vehicle (RK4, ``substeps`` sub-steps, command held).

    ``q`` (rows, W, N) the state, ``a``/``r`` (W, N) the applied physical commands
    (clipped; S9: force, torque), ``meas`` (5, W, N) the held measurement errors (x, y,
    cos e_psi, sin e_psi, v) when ``sensed``, ``drift`` (W, 2) each world's uniform
    current (speed, direction); writes the new state into ``out``.
    """
    nw, n = q.shape[1], q.shape[2]
    for w in range(nw):
        for i in range(n):
            if f.model == KINEMATIC:
                _step_kinematic(f, p, q, a, r, sensed, meas, drift, out, w, i)
            else:
                _step_dynamic(f, p, q, a, r, sensed, meas, drift, out, w, i)


@njit
def derivative(f: Fleet, p: PathKernel, q: np.ndarray, a: np.ndarray, r: np.ndarray,
               sensed: bool, meas: np.ndarray, drift: np.ndarray, out: np.ndarray) -> None:
    """The vector field dq/dt at ``q`` (rows, W, N) under held commands, into ``out``
    (what each RK4 stage of :func:`integrate` evaluates)."""
    nw, n, rows = q.shape[1], q.shape[2], q.shape[0]
    qs, k = np.empty(rows), np.empty(rows)
    for w in range(nw):
        for i in range(n):
            if f.model == KINEMATIC:
                psi = q[2, w, i]
                g = kinematic_rates(f, p, i, w, q[0, w, i], q[1, w, i], q[3, w, i], q[4, w, i],
                                    math.cos(psi), math.sin(psi), a[w, i], r[w, i], sensed,
                                    meas, drift)
                for j in range(5):
                    out[j, w, i] = g[j]
            else:
                for j in range(rows):
                    qs[j] = q[j, w, i]
                dynamic_rates(f, p, i, w, qs, a[w, i], r[w, i], sensed, meas, drift, k)
                for j in range(rows):
                    out[j, w, i] = k[j]


# ---------------------------------------------------------------------------- frame
@njit
def _quantities(f: Fleet, p: PathKernel, i: int, x: float, y: float, c: float, s: float,
                v: float, tgt: tuple[float, float, float, float, float, float, float, float,
                                     float], sigma1: float, v1: float, v1_dot: float,
                out: np.ndarray, w: int) -> tuple[float, float, float]:
    """The observation quantities (rows 0-9 of ``out[:, w, i]``) of a pose relative to
    the own target ``tgt`` (offset sample: x, y, theta, cos, sin, kappa_i, dkappa_i,
    stretch, s_i), with the leader's datum ``sigma1``; returns the slot (x, y, s_i^d)."""
    tx, ty, _, tct, tst, tk, tdk, _, ts = tgt
    s_e, y_e, cos_pe, sin_pe = _frenet(x, y, c, s, tx, ty, tct, tst)
    s_dot = _target_speed(s_e, v, cos_pe, f.k1)
    d = f.d[i]
    slot_sigma = sigma1 + f.b[i]  # the leader's datum plus the slot offset
    bx, by, bth, bct, bst, bk, bdk = geometry(p.kind, p.fp, p.ta, p.tb, p.tc, p.td, p.ie,
                                              slot_sigma, True)
    stretch = 1.0 - d * bk
    sx, sy = _offset_point(bx, by, bct, bst, d)
    s_d = _own_arc(slot_sigma, d, bth, f.theta0)
    delta_s = s_d - ts
    if f.closed:
        delta_s = _wrap_lap(delta_s, f.lap[i])
    fol = f.follower[i]
    out[0, w, i], out[1, w, i] = s_e, y_e
    out[2, w, i] = math.atan2(sin_pe, cos_pe)
    out[3, w, i], out[4, w, i], out[5, w, i], out[6, w, i] = delta_s, v, tk, tdk
    out[7, w, i] = s_dot
    out[8, w, i] = _desired(stretch, v1, f.k_v, delta_s, fol)
    out[9, w, i] = _desired_rate(d, bdk, stretch, v1, v1_dot, f.k_v, delta_s, s_dot, fol)
    return sx, sy, s_d


@njit
def _target(f: Fleet, p: PathKernel, i: int, sigma: float
            ) -> tuple[float, float, float, float, float, float, float, float, float]:
    """S3: vehicle i's own-path sample at baseline arc length sigma (OffsetSample's fields)."""
    bx, by, th, ct, st, bk, bdk = geometry(p.kind, p.fp, p.ta, p.tb, p.tc, p.td, p.ie, sigma,
                                           True)
    d = f.d[i]
    stretch = 1.0 - d * bk
    tx, ty = _offset_point(bx, by, ct, st, d)
    tk, tdk = _own_curvature(bk, bdk, stretch)
    return tx, ty, th, ct, st, tk, tdk, stretch, _own_arc(sigma, d, th, f.theta0)


@njit
def _leader_error(p: PathKernel, sigma: float, qx: float, qy: float) -> float:
    """S7: the leader's distance to its path (local projection, Newton from its target)."""
    sig = sigma
    for _ in range(3):
        px, py, _, c, s, k, _ = geometry(p.kind, p.fp, p.ta, p.tb, p.tc, p.td, p.ie, sig, False)
        ex, ey = qx - px, qy - py
        along = ex * c + ey * s
        normal = -ex * s + ey * c
        sig = sig + along / (1.0 - k * normal)
    px, py, _, _, _, _, _ = geometry(p.kind, p.fp, p.ta, p.tb, p.tc, p.td, p.ie, sig, False)
    return math.hypot(qx - px, qy - py)


@njit
def evaluate(f: Fleet, p: PathKernel, q: np.ndarray, steps: np.ndarray, v1: np.ndarray,
             v1_dot: np.ndarray, sensed: bool, meas: np.ndarray, linked: bool,
             sigma_hat: np.ndarray, aoi: np.ndarray, action: np.ndarray, rewarded: bool,
             layout: np.ndarray, low: np.ndarray, high: np.ndarray, truth: np.ndarray,
             measured: np.ndarray, extra: np.ndarray, terms: np.ndarray, reward: np.ndarray,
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
    model = f.model
    noisy = sensed or linked
    src = measured if noisy else truth
    for w in range(nw):
        sigma1 = q[4, w, 0]
        finite = True
        for i in range(n):
            x, y, psi, v, sigma = q[0, w, i], q[1, w, i], q[2, w, i], q[3, w, i], q[4, w, i]
            for k in range(rows):
                if not math.isfinite(q[k, w, i]):
                    finite = False
            tgt = _target(f, p, i, sigma)
            cpsi, spsi = math.cos(psi), math.sin(psi)
            if model != KINEMATIC:  # S9: the flow frame's course and total speed
                sway = q[6, w, i] if model == AUV else 0.0
                _, _, cpsi, spsi, v = flow(model, cpsi, spsi, v, sway)
            sx, sy, _ = _quantities(f, p, i, x, y, cpsi, spsi, v, tgt, sigma1, v1[w],
                                    v1_dot[w], truth, w)
            extra[0, w, i], extra[1, w, i], extra[2, w, i] = tgt[0], tgt[1], tgt[2]
            extra[3, w, i], extra[4, w, i] = sx, sy
            if i == 0:
                extra[5, w, i] = _leader_error(p, sigma, x, y)
            else:
                extra[5, w, i] = math.hypot(x - sx, y - sy)
            if noisy:
                mx, my, mc, ms, mv = x, y, cpsi, spsi, v
                if sensed:
                    mx, my, mv = x + meas[0, w, i], y + meas[1, w, i], v + meas[4, w, i]
                    mc, ms = _measured_heading(cpsi, spsi, meas[2, w, i], meas[3, w, i])
                s1 = sigma_hat[w, i] if (linked and i > 0) else sigma1
                _quantities(f, p, i, mx, my, mc, ms, mv, tgt, s1, v1[w], v1_dot[w],
                            measured, w)
                measured[AOI, w, i] = aoi[w, i] if (linked and i > 0) else 0.0
            if model != KINEMATIC:  # the S9 fields, measured as they are
                truth[R_ROW, w, i] = q[5, w, i]
                if model == AUV:
                    truth[SWAY_ROW, w, i] = q[6, w, i]
                    truth[BETA, w, i] = math.atan2(q[6, w, i], q[3, w, i])
                if noisy:
                    for k in (R_ROW, SWAY_ROW, BETA):
                        measured[k, w, i] = truth[k, w, i]
        # termination (truth): a vehicle left the corridor, or the state is not finite
        out = not finite
        for i in range(n):
            if abs(truth[0, w, i]) > f.corridor or abs(truth[1, w, i]) > f.corridor:
                out = True
        terminated[w] = out
        left = max(f.max_steps - steps[w], 0)
        for i in range(n):
            if rewarded:
                _reward(f, truth, action, w, i, out, left, terms, reward)
            for j in range(layout.shape[0]):
                val = src[layout[j], w, i]
                if val < low[j]:
                    val = low[j]
                elif val > high[j]:
                    val = high[j]
                if out and not math.isfinite(val):
                    val = 0.0
                obs[w, i, j] = val


@njit
def _reward(f: Fleet, truth: np.ndarray, action: np.ndarray, w: int, i: int, out: bool,
            left: int, terms: np.ndarray, reward: np.ndarray) -> None:
    """The reward's terms (``coordpf_env.reward``) of vehicle i, from the true quantities."""
    wt, sc = f.weights, f.scales
    terms[0, w, i] = -wt[0] * _penalty(truth[1, w, i], sc[0])  # cross_track: y_e
    terms[1, w, i] = -wt[1] * _penalty(truth[2, w, i], sc[1])  # heading: psi_e
    terms[2, w, i] = -wt[2] * _penalty(truth[0, w, i], sc[2])  # along_track: s_e
    terms[3, w, i] = -wt[3] * _penalty(truth[3, w, i], sc[3])  # coordination: delta_s
    terms[4, w, i] = -wt[4] * _penalty(truth[4, w, i] - truth[8, w, i], sc[4])  # speed
    a0, a1 = action[w, i, 0], action[w, i, 1]
    terms[5, w, i] = -wt[5] * 0.5 * (a0 * a0 + a1 * a1)  # effort
    terms[6, w, i] = -f.max_penalty * left if out else 0.0  # termination
    total = 0.0
    for k in range(7):
        total = total + terms[k, w, i]
    if out and not math.isfinite(total):  # keep outputs finite even from a blown-up state
        total = -f.max_penalty * (1.0 + left)
    reward[w, i] = total
