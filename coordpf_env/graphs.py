"""Coordination over communication graphs (SPEC S10; S4 is its star).

``Scenario.coordination`` is a :class:`Coordination`: who hears whom (a directed,
weighted adjacency a_ij >= 0, a_ij > 0: vehicle i hears vehicle j), whether vehicle 0
leads (leader-following) or every vehicle runs the follower law on the reference
speed v_0^d (leaderless), one S8d link per edge, and an optional integral term of the
speed law (PI coordination). The default is the paper's star: every follower hears
the leader over the scenario's link, which is S4 (and S8d) exactly.

Vehicle i's coordination variable is eta_i = sigma_i - b_i. It holds j's last packet
(eta_j, t_sent) and predicts eta_hat_j = eta_j + integral of v_0^d over [t_sent, t];
its datum is the weighted mean c_i = sum_j a_ij eta_hat_j / sum_j a_ij, its desired
target s_i^d = s_i(c_i + b_i) and the S4 speed law runs at that slot
(:func:`coordpf_env.step_kernel.evaluate`). A vehicle that hears nobody (the leader)
has c_i = eta_i.

:class:`RealisedGraph` holds the per-world, per-edge packet state (in
``FleetState.aux``, keys ``graph_*``) and the integral states zeta_i, and steps them at
the control-step boundaries as :class:`~coordpf_env.realised.RealisedConditions`
steps the S8d link: a packet is sent at the first boundary at or after each period,
delivered at the first boundary at or after t_sent + latency unless lost (Bernoulli,
or Gilbert-Elliott bursts); the integral is advanced once per control period,
zeta_{k+1} = clip(zeta_k + dt Delta s_i(t_k), -zeta_max / k_I, zeta_max / k_I), from
the Delta s the vehicle computes from what it received.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coordpf_env import validate as V
from coordpf_env.arraytypes import FloatArray
from coordpf_env.conditions import Link, uniforms
from coordpf_env.realised import STREAM_GRAPH
from coordpf_env.speed import SpeedProfile
from coordpf_env.validate import AnyOf, Choice, Flag, Instance, Number, Optional, spec

#: the named topologies (see :meth:`Coordination.adjacency`)
TOPOLOGIES = ("star", "chain", "ring")
_EPS = 1e-9  # schedule tolerance [s], as the S8d link's


def _matrix(value: Any) -> tuple[tuple[float, ...], ...]:
    """An adjacency given as nested sequences or a 2-d array, as a tuple of float tuples
    (the shape and the entries are checked against the fleet by :meth:`Coordination.check`)."""
    arr = np.asarray(value, dtype=object)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] < 1:
        raise V.fail("Coordination.topology", value,
                     f"must be one of {list(TOPOLOGIES)} or an N x N adjacency "
                     f"(nested sequences of numbers), got shape {arr.shape}")
    rows = []
    for i, row in enumerate(arr):
        out = []
        for j, a in enumerate(row):
            if not V.is_number(a) or not math.isfinite(float(a)):
                raise V.fail(f"Coordination.topology[{i}][{j}]", a, "must be a finite number")
            out.append(float(a))
        rows.append(tuple(out))
    return tuple(rows)


@dataclass(frozen=True)
class Coordination:
    """Who hears whom and the coordination law (S10).

    Args:
        topology: ``"star"`` (every follower hears vehicle 0; leaderless: also 0 hears
            every vehicle), ``"chain"`` (i hears i - 1 and i + 1), ``"ring"`` (a chain
            closed from N - 1 to 0), or an explicit N x N adjacency (row i, column j:
            a_ij >= 0, the weight with which i hears j; zero diagonal). A named topology
            has unit weights; with a leader, the leader's row is cleared (it hears
            nobody).
        leader: True: vehicle 0 leads at v_1^d and hears nobody; False (leaderless):
            every vehicle has in-neighbours and runs the follower law on v_0^d (the
            scenario's ``v1_d``).
        link: the S8d link of every edge (period, latency, loss); None: the scenario's
            ``conditions.link``, or a perfect one.
        edge_links: per-edge links ``((i, j, Link), ...)`` for edges a_ij > 0, replacing
            ``link`` on those edges.
        k_i: integral gain k_I [1/s^2] of the PI speed law (0: the proportional law of
            S4): v_i^d gains k_I zeta_i with zeta_i' = Delta s_i.
        zeta_max: bound on |k_I zeta_i| [m/s] (the clamped integrator's anti-windup).
    """

    topology: str | tuple[tuple[float, ...], ...] = field(default="star", metadata=spec(
        AnyOf((Choice(TOPOLOGIES), Instance((tuple, list, np.ndarray))))))
    leader: bool = field(default=True, metadata=spec(Flag()))
    link: Link | None = field(default=None, metadata=spec(Optional(Instance((Link,)))))
    edge_links: tuple[tuple[int, int, Link], ...] = field(default=(), metadata=spec(
        Instance((tuple, list))))
    k_i: float = field(default=0.0, metadata=spec(Number(0.0, V.GAIN_MAX, unit="1/s^2")))
    zeta_max: float = field(default=0.5, metadata=spec(
        Number(0.0, V.SPEED_MAX, lo_open=True, unit="m/s")))

    def __post_init__(self) -> None:
        V.validate_fields(self)
        if not isinstance(self.topology, str):
            object.__setattr__(self, "topology", _matrix(self.topology))
        edges = []
        for k, item in enumerate(self.edge_links):
            if (not isinstance(item, tuple | list) or len(item) != 3
                    or not all(V.is_integer(x) for x in item[:2])
                    or not isinstance(item[2], Link)):
                raise V.fail(f"Coordination.edge_links[{k}]", item,
                             "must be a triple (i, j, Link): i hears j over that link")
            edges.append((int(item[0]), int(item[1]), item[2]))
        object.__setattr__(self, "edge_links", tuple(edges))

    @property
    def is_star(self) -> bool:
        """Whether this is S4's scheme itself: the named star with a leader, the
        scenario's link on every edge and the proportional law."""
        return (self.topology == "star" and self.leader and self.link is None
                and not self.edge_links and self.k_i == 0.0)

    @property
    def integral(self) -> bool:
        """Whether the speed law has its integral term (PI coordination)."""
        return self.k_i > 0.0

    def adjacency(self, n: int) -> FloatArray:
        """The (N, N) adjacency a_ij for a fleet of ``n`` (checked by :meth:`check`)."""
        if isinstance(self.topology, tuple):
            return np.array(self.topology, dtype=np.float64)
        a = np.zeros((n, n))
        idx = np.arange(n)
        if self.topology == "star":
            a[1:, 0] = 1.0
            if not self.leader:
                a[0, 1:] = 1.0
        else:
            a[idx[1:], idx[:-1]] = 1.0  # i hears i - 1
            a[idx[:-1], idx[1:]] = 1.0  # i hears i + 1
            if self.topology == "ring" and n > 2:
                a[0, n - 1] = a[n - 1, 0] = 1.0
        if self.leader:
            a[0] = 0.0
        return a

    def check(self, n: int) -> None:
        """Raise ValueError unless the graph fits a fleet of ``n`` vehicles: shape N x N,
        a_ij >= 0, zero diagonal; with a leader, it hears nobody and every follower is
        reached from it; leaderless, every vehicle has an in-neighbour and some vehicle
        reaches all the others; edge links name edges of the graph."""
        a = self.adjacency(n)
        where = "Coordination.topology"
        if a.shape != (n, n):
            raise V.fail(where, self.topology,
                         f"must be an N x N adjacency for N = {n} vehicles, got {a.shape}")
        if n == 1:
            return
        if (a < 0.0).any():
            i, j = np.argwhere(a < 0.0)[0]
            raise V.fail(f"{where}[{i}][{j}]", a[i, j], "must be >= 0 (a_ij: how much i hears j)")
        if np.diagonal(a).any():
            i = int(np.flatnonzero(np.diagonal(a))[0])
            raise V.fail(f"{where}[{i}][{i}]", a[i, i], "must be 0 (no vehicle hears itself)")
        deg = a.sum(axis=1)
        if self.leader and deg[0] > 0.0:
            raise V.fail(f"{where}[0]", tuple(a[0]),
                         "must be all 0 with Coordination.leader = True (the leader hears "
                         "nobody); set leader=False for a leaderless graph")
        first = 1 if self.leader else 0
        deaf = [i for i in range(first, n) if deg[i] <= 0.0]
        if deaf:
            who = "follower" if self.leader else "vehicle"
            raise V.fail(f"{where}[{deaf[0]}]", tuple(a[deaf[0]]),
                         f"{who} {deaf[0]} hears nobody: every {who} needs an in-neighbour "
                         "(a_ij > 0 for some j)")
        roots = [0] if self.leader else range(n)
        if not any(_reaches_all(a, r) for r in roots):
            raise V.fail(where, self.topology,
                         "must let the leader's (leaderless: some vehicle's) position reach "
                         "every vehicle along the edges, or parts of the fleet never "
                         "coordinate")
        for k, (i, j, _) in enumerate(self.edge_links):
            if not (0 <= i < n and 0 <= j < n) or a[i, j] <= 0.0:
                raise V.fail(f"Coordination.edge_links[{k}]", (i, j),
                             "must name an edge (i, j) of the graph (a_ij > 0, 0 <= i, j < N)")

    def edges(self, n: int, default: Link | None) -> list[tuple[int, int, float, Link]]:
        """The edges (i, j, a_ij, link) of a fleet of ``n``, row by row; ``default`` the
        scenario's link (None: a perfect one)."""
        a = self.adjacency(n)
        own = {(i, j): link for i, j, link in self.edge_links}
        base = self.link or default or Link()
        return [(int(i), int(j), float(a[i, j]), own.get((int(i), int(j)), base))
                for i, j in np.argwhere(a > 0.0)]


def coordination_from_dict(doc: Mapping[str, Any]) -> Coordination:
    """A :class:`Coordination` from its JSON description, the inverse of what
    :func:`coordpf_env.scenario.scenario_dict` writes: ``{"topology": "chain" or [[...]],
    "leader": true, "link": {Link fields} or null, "edge_links": [[i, j, {Link fields}],
    ...], "k_i": 0.02, "zeta_max": 0.4}``, each key optional. Bad input raises
    ``ValueError`` naming the field."""
    if not isinstance(doc, Mapping):
        raise ValueError(f"coordination must be an object, got {doc!r}")
    names = {f.name for f in dataclasses.fields(Coordination)}
    unknown = sorted(set(doc) - names - {"type"})
    if unknown:
        raise ValueError(f"coordination: unknown field(s) {unknown}; allowed: {sorted(names)}")
    out = {k: v for k, v in doc.items() if k != "type"}

    def link(where: str, value: Any) -> Link:
        if not isinstance(value, Mapping):
            raise ValueError(f"{where} must be an object of Link fields, got {value!r}")
        try:
            return Link(**{k: v for k, v in value.items() if k != "type"})
        except TypeError as err:
            raise ValueError(f"bad {where} fields {sorted(value)}: {err}") from err

    if out.get("link") is not None:
        out["link"] = link("coordination.link", out["link"])
    if "edge_links" in out:
        edges = out["edge_links"]
        if not isinstance(edges, list | tuple):
            raise ValueError(f"coordination.edge_links must be a list of [i, j, link], "
                             f"got {edges!r}")
        out["edge_links"] = tuple(
            (e[0], e[1], link(f"coordination.edge_links[{k}]", e[2]))
            if isinstance(e, list | tuple) and len(e) == 3 else e
            for k, e in enumerate(edges))
    if isinstance(out.get("topology"), list):
        out["topology"] = _matrix(out["topology"])
    return Coordination(**out)


def _reaches_all(a: FloatArray, root: int) -> bool:
    """Whether every vehicle hears ``root`` through a path of edges (a_ij > 0: j -> i)."""
    seen = {root}
    frontier = [root]
    while frontier:
        j = frontier.pop()
        for i in np.flatnonzero(a[:, j] > 0.0):
            if int(i) not in seen:
                seen.add(int(i))
                frontier.append(int(i))
    return len(seen) == a.shape[0]


def weighted_mean(weights: FloatArray, eta: FloatArray) -> FloatArray:
    """S10: c_i = sum_j a_ij eta_j / sum_j a_ij for (N, N) ``weights`` and (W, N) eta."""
    return (eta @ weights.T) / weights.sum(axis=1)


Aux = dict[str, np.ndarray]


class RealisedGraph:
    """Per-world packets of every edge and the integral states (S10), in ``aux``.

    Args:
        coordination: the scenario's graph and law.
        n_vehicles: N.
        dt: the control period [s].
        reference_speed: v_0^d(t), for the prediction eta_hat (S10).
        default_link: the scenario's ``conditions.link`` (None: perfect).
    """

    def __init__(self, coordination: Coordination, n_vehicles: int, dt: float,
                 reference_speed: SpeedProfile, default_link: Link | None) -> None:
        self.coordination = coordination
        self.n = n_vehicles
        self.dt = dt
        self.reference_speed = reference_speed
        edges = coordination.edges(n_vehicles, default_link)
        self.receiver = np.array([e[0] for e in edges], dtype=np.int64)  # i: hears
        self.sender = np.array([e[1] for e in edges], dtype=np.int64)  # j: is heard
        links = [e[3] for e in edges]
        e = len(edges)
        #: (N, E) the normalised weights a_ij / sum_j a_ij of each vehicle's in-edges
        self.mixing = np.zeros((n_vehicles, e))
        deg = np.zeros(n_vehicles)
        for k, (i, _, w, _) in enumerate(edges):
            self.mixing[i, k] = w
            deg[i] += w
        self.heard = deg > 0.0  # (N,) vehicles with in-neighbours
        self.mixing[self.heard] /= deg[self.heard, None]
        #: (E,) each edge's normalised weight a_ij / sum_j a_ij
        self.weight = self.mixing[self.receiver, np.arange(e)] if e else np.zeros(0)
        #: (E,) each edge's neighbour slot: its rank among its receiver's in-edges (ascending j)
        self.slot = np.array([int(np.count_nonzero(self.receiver[:k] == i))
                              for k, i in enumerate(self.receiver.tolist())], dtype=np.int64)
        #: K, the number of neighbour slots of the observation: the largest in-degree
        self.slots_observed = int(self.slot.max()) + 1 if e else 0
        self.period = np.array([lk.period for lk in links])
        self.latency = np.array([lk.latency for lk in links])
        loss = np.array([lk.loss for lk in links])
        burst = [lk.transitions if lk.burst is not None and lk.loss > 0 else (p, 1.0 - p)
                 for lk, p in zip(links, loss, strict=True)]
        #: Gilbert-Elliott (P(good -> bad), P(bad -> good)) per edge (Bernoulli p: (p, 1 - p))
        self.enter = np.array([b[0] for b in burst])
        self.leave = np.array([b[1] for b in burst])
        self.lossy = bool((loss > 0.0).any())
        self.slots = max((lk.in_flight(dt) for lk in links), default=2)
        #: whether any edge is not perfect (the observation then carries the ages, ``aoi``)
        self.delayed = any(lk.period > 0 or lk.latency > 0 or lk.loss > 0 for lk in links)
        self.max_age = max((lk.latency + lk.period for lk in links), default=0.0)
        #: the integral's clamp on zeta (zeta_max / k_I), inf without the integral
        self.zeta_bound = (coordination.zeta_max / coordination.k_i if coordination.integral
                           else math.inf)
        #: vehicles that run the follower law (all, leaderless)
        self.follower = np.arange(n_vehicles) > 0 if coordination.leader else np.ones(
            n_vehicles, dtype=bool)

    @property
    def num_edges(self) -> int:
        return int(self.receiver.shape[0])

    def initial(self, rng: np.random.Generator, w: int, eta: FloatArray) -> Aux:
        """The graph state of ``w`` fresh worlds with coordination variables ``eta`` (W, N):
        every edge holds its sender's eta at t = 0; draws one key per world from ``rng``
        when an edge loses packets."""
        e, k = self.num_edges, self.slots
        aux: Aux = {}
        if self.lossy:
            aux["graph_key"] = rng.integers(0, 2**63, size=w, dtype=np.int64).astype(np.uint64)
        aux["graph_eta"] = eta[:, self.sender].astype(np.float64)
        aux["graph_t"] = np.zeros((w, e))
        aux["graph_bad"] = np.zeros((w, e), dtype=bool)
        aux["graph_buf_eta"] = np.zeros((w, e, k))
        aux["graph_buf_t"] = np.full((w, e, k), -np.inf)
        aux["graph_buf_lost"] = np.ones((w, e, k), dtype=bool)
        aux["graph_next"] = np.tile(np.where(self.period > 0, self.period, self.dt), (w, 1))
        aux["graph_sent"] = np.zeros((w, e), dtype=np.int64)
        aux["graph_lost"] = np.zeros((w, e), dtype=np.int64)
        aux["zeta"] = np.zeros((w, self.n))
        return aux

    def advance(self, aux: Aux, t: FloatArray, steps: np.ndarray, eta: FloatArray) -> None:
        """At the new boundary (time ``t`` (W,), step ``steps``, eta (W, N) of the new
        state), in place on ``aux`` (a fresh dict; arrays that change are replaced):
        each due edge sends its sender's eta, draws its loss, and every edge takes
        the newest packet that has arrived."""
        e, k = self.num_edges, self.slots
        nxt = aux["graph_next"]
        due = t[:, None] >= nxt - _EPS  # (W, E)
        periods = np.floor((t[:, None] - nxt + _EPS) / np.where(self.period > 0, self.period, 1.0))
        aux["graph_next"] = np.where(due, np.where(self.period > 0, nxt + (periods + 1.0)
                                                   * self.period, t[:, None] + self.dt), nxt)
        if due.any():
            slot = aux["graph_sent"] % k
            wi, ei = np.nonzero(due)
            buf_eta, buf_t, buf_lost = (aux["graph_buf_eta"].copy(), aux["graph_buf_t"].copy(),
                                        aux["graph_buf_lost"].copy())
            buf_eta[wi, ei, slot[wi, ei]] = eta[wi, self.sender[ei]]
            buf_t[wi, ei, slot[wi, ei]] = t[wi]
            bad = aux["graph_bad"]
            if self.lossy:
                u = uniforms(aux["graph_key"], STREAM_GRAPH, steps, e)
                new_bad = np.where(bad, u >= self.leave, u < self.enter)
                bad = np.where(due, new_bad, bad)
            buf_lost[wi, ei, slot[wi, ei]] = bad[wi, ei]
            aux["graph_bad"] = bad
            aux["graph_lost"] = aux["graph_lost"] + (bad & due)
            aux["graph_sent"] = aux["graph_sent"] + due
            aux["graph_buf_eta"], aux["graph_buf_t"], aux["graph_buf_lost"] = (
                buf_eta, buf_t, buf_lost)
        buf_t = aux["graph_buf_t"]
        arrived = (buf_t + self.latency[None, :, None] <= t[:, None, None] + _EPS)
        fresh = arrived & ~aux["graph_buf_lost"] & (buf_t > aux["graph_t"][:, :, None])
        stamp = np.where(fresh, buf_t, -np.inf)
        best = np.argmax(stamp, axis=-1)[..., None]  # (W, E, 1)
        got = np.isfinite(np.take_along_axis(stamp, best, axis=-1)[..., 0])
        aux["graph_eta"] = np.where(got, np.take_along_axis(aux["graph_buf_eta"], best,
                                                            axis=-1)[..., 0], aux["graph_eta"])
        aux["graph_t"] = np.where(got, np.take_along_axis(buf_t, best, axis=-1)[..., 0],
                                  aux["graph_t"])

    def received(self, aux: Aux, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(eta_hat (W, E), age t - t_sent (W, E) [s]) of every edge's held packet at ``t``:
        eta_hat_j = eta_j + integral of v_0^d over [t_sent, t] (S10)."""
        held_t = aux["graph_t"]
        tt = np.broadcast_to(t[:, None], held_t.shape)
        return aux["graph_eta"] + self.reference_speed.distance(held_t, tt), tt - held_t

    def datum(self, eta_edges: FloatArray, eta_own: FloatArray) -> FloatArray:
        """c_i (W, N): the weighted mean of the in-edges' eta (W, E), a vehicle's own eta
        (W, N) where it hears nobody (S10)."""
        mixed = eta_edges @ self.mixing.T
        return np.where(self.heard, mixed, eta_own)

    def neighbour_slots(self, error: FloatArray, age: FloatArray) -> FloatArray:
        """The observation's neighbour slots (W, N, 3 K) from every edge's coordination
        error and packet age (W, E): slot k of vehicle i holds (error, age, normalised
        weight) of its k-th in-edge (ascending sender), zeros where i has fewer edges."""
        w = error.shape[0]
        out = np.zeros((w, self.n, self.slots_observed, 3))
        out[:, self.receiver, self.slot, 0] = error
        out[:, self.receiver, self.slot, 1] = age
        out[:, self.receiver, self.slot, 2] = self.weight
        return out.reshape(w, self.n, 3 * self.slots_observed)

    def ages(self, age: FloatArray) -> FloatArray:
        """Each vehicle's oldest held in-neighbour packet (W, N) [s] (0: hears nobody)."""
        out = np.zeros((age.shape[0], self.n))
        for e, i in enumerate(self.receiver.tolist()):
            out[:, i] = np.maximum(out[:, i], age[:, e])
        return out

    def integrate(self, zeta: FloatArray, delta_s: FloatArray) -> FloatArray:
        """One control period of the clamped integrator: clip(zeta + dt Delta s, +-bound)."""
        new = np.where(self.follower, zeta + self.dt * delta_s, 0.0)
        return np.clip(new, -self.zeta_bound, self.zeta_bound)

    def integral_terms(self, zeta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(k_I zeta (W, N), the gain of Delta s in its rate (W, N)): k_I, or 0 where the
        integrator sits at its bound (anti-windup: the clamped zeta does not move)."""
        k_i = self.coordination.k_i
        free = self.follower & (np.abs(zeta) < self.zeta_bound)
        return k_i * zeta, np.where(free, k_i, 0.0)
