"""The realised operating conditions of W worlds (SPEC S8): their state and their steps.

:class:`RealisedConditions` turns a :class:`~coordpf_env.conditions.Conditions` into
per-world arrays kept in ``FleetState.aux`` (each with the world axis first, so that
copying, re-drawing and concatenating worlds is generic) and the operations the core
and the task call at fixed points of a control step k -> k + 1:

1. :meth:`actuator` (the core's constants): the lag and rate limit that the compiled
   step applies to the commanded normalised action (S8c).
2. :meth:`measurement_noise` (held over the step) and :meth:`drift` (each world's
   uniform drift; the compiled step evaluates the field at every RK4 stage position):
   what the integration sees (S8b, S8a).
3. :meth:`advance` (after the integration): the Gauss-Markov current's exact
   transition, the leader's broadcast, losses and deliveries at t_{k+1} (S8a, S8d).
4. :meth:`received` (the evaluation of a state): the followers' predicted sigma_1 and
   the age of information (S8d).

See :mod:`coordpf_env.conditions` for the models and the time discretisation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from coordpf_env.arraytypes import FloatArray
from coordpf_env.conditions import Conditions, GaussMarkovCurrent, normals, uniforms
from coordpf_env.jit import equation
from coordpf_env.speed import SpeedProfile

Aux = dict[str, np.ndarray]
#: schedule tolerance [s]: a boundary within it of a broadcast/delivery time counts as at it
_EPS = 1e-9
#: the random streams (:func:`~coordpf_env.conditions.normals`): one per use, so that no
#: two uses share draws
STREAM_SENSE, STREAM_CURRENT, STREAM_CURRENT0, STREAM_LINK = 1, 2, 3, 4
#: the S10 graph's per-edge losses (:mod:`coordpf_env.graphs`)
STREAM_GRAPH = 5


class Measurement(NamedTuple):
    """Additive measurement errors (W, N) of one step: position, heading (as cos/sin), speed."""

    x: FloatArray
    y: FloatArray
    cos_psi: FloatArray
    sin_psi: FloatArray
    psi: FloatArray
    v: FloatArray


@equation
def measured_heading(cpsi: FloatArray, spsi: FloatArray, cos_e: FloatArray, sin_e: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """S8b: (cos, sin) of psi + e_psi by angle addition (numbers or arrays)."""
    return cpsi * cos_e - spsi * sin_e, spsi * cos_e + cpsi * sin_e


class RealisedConditions:
    """Per-world state and stepping of a scenario's conditions.

    Args:
        conditions: the scenario's conditions.
        n_vehicles: N.
        dt: the control period [s].
        leader_speed: v_1^d(t), for the followers' prediction of sigma_1 (S8d).
    """

    def __init__(self, conditions: Conditions, n_vehicles: int, dt: float,
                 leader_speed: SpeedProfile) -> None:
        self.conditions = conditions
        self.n = n_vehicles
        self.dt = dt
        self.leader_speed = leader_speed
        self.sensing = (conditions.sensing if conditions.sensing is not None
                        and conditions.sensing.active else None)
        self.actuation = (conditions.actuation if conditions.actuation is not None
                          and conditions.actuation.active else None)
        self.current_field = conditions.current
        self.link = conditions.link if n_vehicles > 1 else None
        self.random = conditions.random
        if self.link is not None:
            #: the packet queue's slots per link (Link.in_flight)
            self.slots = self.link.in_flight(dt)

    # ------------------------------------------------------------------ start
    def initial(self, rng: np.random.Generator, w: int, sigma1: FloatArray) -> Aux:
        """The conditions' state of ``w`` fresh worlds whose leaders start at ``sigma1`` (W,).

        Draws one 64-bit key per world from ``rng`` when any condition is random (and
        nothing otherwise, so the ideal case draws exactly what it did before S8).
        """
        aux: Aux = {}
        n = self.n
        if self.random:
            aux["key"] = rng.integers(0, 2**63, size=w, dtype=np.int64).astype(np.uint64)
        zero = np.zeros(w, dtype=np.int64)
        if isinstance(self.current_field, GaussMarkovCurrent):
            c = self.current_field
            z = (normals(aux["key"], STREAM_CURRENT0, zero, 2) if "key" in aux
                 else np.zeros((w, 2)))
            aux["current"] = np.stack([c.speed + c.speed_std * z[:, 0],
                                       c.direction + c.direction_std * z[:, 1]], axis=-1)
        if self.actuation is not None:
            aux["applied"] = np.zeros((w, n, 2))
        if self.link is not None:
            k = self.slots
            aux["held_sigma"] = np.repeat(sigma1[:, None], n, axis=1).astype(np.float64)
            aux["held_t"] = np.zeros((w, n))
            aux["bad"] = np.zeros((w, n), dtype=bool)
            aux["buf_sigma"] = np.zeros((w, k))
            aux["buf_t"] = np.full((w, k), -np.inf)
            aux["buf_lost"] = np.ones((w, n, k), dtype=bool)
            aux["next_send"] = np.full(w, self.link.period if self.link.period > 0 else self.dt)
            aux["sent"] = np.zeros(w, dtype=np.int64)
            aux["lost"] = np.zeros((w, n), dtype=np.int64)
            aux["received"] = np.zeros((w, n), dtype=bool)
        return aux

    # ------------------------------------------------------------------ S8c
    def actuator(self) -> tuple[float, float]:
        """The actuator over one control period, as the compiled step applies it to the
        commanded normalised action c (S8c): (lag gain g = 1 - exp(-dt / tau), rate step
        rate_max dt), each 0 where off. The applied u = u_prev + g (c - u_prev) (u = c
        without a lag), then u = u_prev + clip(u - u_prev, -step, step)."""
        act = self.actuation
        if act is None:
            return 0.0, 0.0
        gain = -math.expm1(-self.dt / act.time_constant) if act.time_constant > 0.0 else 0.0
        return gain, act.rate_max * self.dt if act.rate_max is not None else 0.0

    # ------------------------------------------------------------------ S8b
    def measurement_noise(self, aux: Aux, steps: np.ndarray) -> Measurement | None:
        """The measurement errors of control step ``steps`` (W,) (bias included), or None."""
        s = self.sensing
        if s is None:
            return None
        n = self.n
        z = normals(aux["key"], STREAM_SENSE, steps, 4 * n).reshape(-1, 4, n)
        psi = s.heading_bias + s.heading_std * z[:, 2]
        return Measurement(s.position_bias[0] + s.position_std * z[:, 0],
                           s.position_bias[1] + s.position_std * z[:, 1],
                           np.cos(psi), np.sin(psi), psi,
                           s.speed_bias + s.speed_std * z[:, 3])

    # ------------------------------------------------------------------ S8a
    def current(self, aux: Aux, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The water velocity (w_x, w_y) [m/s] at positions (W, N)."""
        c = self.current_field
        assert c is not None
        drift = self.drift(aux, x.shape[0])
        return c.velocity(x, y, drift[:, :1], drift[:, 1:])

    def drift(self, aux: Aux, w: int) -> FloatArray:
        """Each world's uniform (speed, direction) (W, 2) of this step (the Gauss-Markov
        state, a negative speed draw flowing the other way; else the field's own)."""
        c = self.current_field
        if "current" in aux:
            c0 = aux["current"][:, :1]
            return np.concatenate([np.abs(c0), aux["current"][:, 1:]
                                   + np.where(c0 < 0, math.pi, 0.0)], axis=1)
        return np.tile([getattr(c, "speed", 0.0), getattr(c, "direction", 0.0)], (w, 1))

    # ------------------------------------------------------------------ after a step
    def advance(self, aux: Aux, t: FloatArray, steps: np.ndarray, sigma1: FloatArray) -> Aux:
        """The conditions' state at the new boundary (time ``t`` (W,), step ``steps``,
        leader datum ``sigma1`` (W,)): a new dict (arrays that change are copied)."""
        new = dict(aux)
        c = self.current_field
        if isinstance(c, GaussMarkovCurrent) and "key" in aux:
            phi = math.exp(-self.dt / c.time_constant)
            gain = math.sqrt(-math.expm1(-2.0 * self.dt / c.time_constant))
            z = normals(aux["key"], STREAM_CURRENT, steps, 2)
            mean = np.array([c.speed, c.direction])
            std = np.array([c.speed_std, c.direction_std])
            new["current"] = mean + (aux["current"] - mean) * phi + std * gain * z
        if self.link is not None:
            self._link_step(new, t, sigma1)
        return new

    def _link_step(self, aux: Aux, t: FloatArray, sigma1: FloatArray) -> None:
        """Broadcast (where due), draw each follower link's loss, deliver what has arrived."""
        link = self.link
        assert link is not None
        w, k = t.shape[0], self.slots
        due = t >= aux["next_send"] - _EPS
        if link.period > 0.0:
            periods = np.floor((t - aux["next_send"] + _EPS) / link.period) + 1.0
            next_send = np.where(due, aux["next_send"] + periods * link.period, aux["next_send"])
        else:
            next_send = np.where(due, t + self.dt, aux["next_send"])
        aux["next_send"] = next_send
        if due.any():
            slot = aux["sent"] % k
            rows = np.nonzero(due)[0]
            buf_sigma, buf_t, buf_lost = (aux["buf_sigma"].copy(), aux["buf_t"].copy(),
                                          aux["buf_lost"].copy())
            buf_sigma[rows, slot[rows]] = sigma1[rows]
            buf_t[rows, slot[rows]] = t[rows]
            lost, bad = self._losses(aux, due)
            buf_lost[rows, :, slot[rows]] = lost[rows]
            aux["buf_sigma"], aux["buf_t"], aux["buf_lost"] = buf_sigma, buf_t, buf_lost
            aux["bad"] = bad
            aux["lost"] = aux["lost"] + (lost & due[:, None])
            aux["sent"] = aux["sent"] + due
        # deliver: the newest packet that has arrived, is not lost, and is newer than held
        arrived = (aux["buf_t"] + link.latency <= t[:, None] + _EPS)[:, None, :] & ~aux["buf_lost"]
        fresher = aux["buf_t"][:, None, :] > aux["held_t"][:, :, None]
        stamp = np.where(arrived & fresher, aux["buf_t"][:, None, :], -np.inf)
        best = np.argmax(stamp, axis=-1)  # (W, N)
        got = np.isfinite(np.take_along_axis(stamp, best[..., None], axis=-1)[..., 0])
        got[:, 0] = False  # the leader has its own sigma_1
        wi = np.arange(w)[:, None]
        aux["held_sigma"] = np.where(got, aux["buf_sigma"][wi, best], aux["held_sigma"])
        aux["held_t"] = np.where(got, aux["buf_t"][wi, best], aux["held_t"])
        aux["received"] = got

    def _losses(self, aux: Aux, due: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lost (W, N), channel state bad (W, N)) for the packet each world sends now."""
        link = self.link
        assert link is not None
        w, n = due.shape[0], self.n
        if link.loss == 0.0:
            return np.zeros((w, n), dtype=bool), aux["bad"]
        u = uniforms(aux["key"], STREAM_LINK, aux["sent"], n)
        if link.burst is None:
            lost = u < link.loss
            bad = aux["bad"]
        else:
            enter, leave = link.transitions
            bad = np.where(aux["bad"], u >= leave, u < enter)
            bad = np.where(due[:, None], bad, aux["bad"])
            lost = bad.copy()
        lost[:, 0] = False
        return lost, bad

    # ------------------------------------------------------------------ S8d, observed
    def received(self, aux: Aux, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(predicted sigma_1 (W, N), age of information (W, N) [s]) at times ``t`` (W,).

        sigma_hat = sigma_1(t_sent) + integral of v_1^d over [t_sent, t] (S8d).
        """
        held_t = aux["held_t"]
        tt = np.broadcast_to(t[:, None], held_t.shape)
        ahead = self.leader_speed.distance(held_t, tt)
        return aux["held_sigma"] + ahead, tt - held_t
