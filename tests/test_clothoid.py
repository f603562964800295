"""Clothoid segments of :class:`Composite` and the G2 racetrack (SPEC S3).

Positions are checked against an independent integration of a piecewise-linear curvature
profile written here from the segment definitions (not from the path's node table);
joins against the tangent (one-sided values agree); the closed stadium against its
start; the G1 chain against the closed-form stadium it always was. The last test is
the acceptance measurement: the reference controller on the G2 racetrack holds the
formation to < 1e-3 m, while the G1 chain spikes above S7's 0.1 m threshold.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from coordpf_env.path_kernels import node_indices
from coordpf_env.paths import (
    RACETRACK_TRANSITION,
    Composite,
    clothoid_transitions,
    racetrack,
)

# (length, kappa at start, kappa at end) of each piece: curvature linear in between
Pieces = list[tuple[float, float, float]]

# an open chain through every kind of join: from 0, S-curve through kappa = 0, a tight
# clothoid (several nodes), a G1 jump (clothoid to line) and an arc between clothoids
OPEN_SEGMENTS = (("clothoid", 12.0, 0.15), ("arc", 1 / 0.15, 0.8), ("clothoid", 20.0, -0.1),
                 ("clothoid", 5.0, 0.3), ("line", 4.0), ("clothoid", 10.0, 0.5),
                 ("clothoid", 3.0, -0.2))
OPEN_PIECES: Pieces = [(12.0, 0.0, 0.15), (0.8 / 0.15, 0.15, 0.15), (20.0, 0.15, -0.1),
                       (5.0, -0.1, 0.3), (4.0, 0.0, 0.0), (10.0, 0.0, 0.5), (3.0, 0.5, -0.2)]
OPEN_START, OPEN_HEADING = (2.0, -3.0), 0.4
# tight and fast: curvature up to 2 1/m, rates up to 0.75 1/m^2 (dense node tables)
TIGHT_SEGMENTS = (("clothoid", 3.0, 2.0), ("clothoid", 4.0, -1.0), ("arc", 1.0, -2.0),
                  ("clothoid", 2.0, 0.0))
TIGHT_PIECES: Pieces = [(3.0, 0.0, 2.0), (4.0, 2.0, -1.0), (2.0, -1.0, -1.0), (2.0, -1.0, 0.0)]


def _stadium_pieces(straight: float, radius: float, transition: float,
                    clockwise: bool = False) -> Pieces:
    """The G2 stadium from its docstring: pure straight, clothoid, arc, clothoid, twice."""
    k = (-1.0 if clockwise else 1.0) / radius
    t = transition
    half = [(straight - t, 0.0, 0.0), (t, 0.0, k), (math.pi * radius - t, k, k), (t, k, 0.0)]
    return [p for p in half + half if p[0] > 0.0]


def _reference(pieces: Pieces, start: tuple[float, float], heading: float,
               sigma: np.ndarray) -> dict[str, np.ndarray]:
    """Independent geometry at sigma in [0, total]: heading by exact integration of the
    curvature, position by 20-point Gauss-Legendre on <= 0.25 m panels from the start."""
    xg, wg = np.polynomial.legendre.leggauss(20)
    xg, wg = 0.5 * (xg + 1.0), 0.5 * wg
    out = {k: np.empty_like(sigma) for k in ("x", "y", "theta", "kappa", "dkappa")}
    s0, x0, y0, th0 = 0.0, start[0], start[1], heading
    for n, (ln, ka, kb) in enumerate(pieces):
        g = (kb - ka) / ln

        def theta(u: np.ndarray, th0: float = th0, ka: float = ka, g: float = g) -> np.ndarray:
            return th0 + ka * u + 0.5 * g * u * u

        edges = np.linspace(0.0, ln, max(2, math.ceil(ln / 0.25) + 1))
        pts = edges[:-1, None] + np.diff(edges)[:, None] * xg
        dx = np.diff(edges) * (np.cos(theta(pts)) @ wg)
        dy = np.diff(edges) * (np.sin(theta(pts)) @ wg)
        ex = x0 + np.concatenate([[0.0], np.cumsum(dx)])
        ey = y0 + np.concatenate([[0.0], np.cumsum(dy)])
        last = n == len(pieces) - 1
        inside = (sigma >= s0) & ((sigma < s0 + ln) | (last & (sigma <= s0 + ln)))
        u = sigma[inside] - s0
        j = np.clip(np.searchsorted(edges, u, side="right") - 1, 0, len(edges) - 2)
        tau = u - edges[j]
        p = edges[j][:, None] + tau[:, None] * xg
        out["x"][inside] = ex[j] + tau * (np.cos(theta(p)) @ wg)
        out["y"][inside] = ey[j] + tau * (np.sin(theta(p)) @ wg)
        out["theta"][inside] = theta(u)
        out["kappa"][inside] = ka + g * u
        out["dkappa"][inside] = g
        s0, x0, y0, th0 = s0 + ln, float(ex[-1]), float(ey[-1]), float(theta(np.array(ln)))
    return out


CASES = {
    "open_chain": (Composite(segments=OPEN_SEGMENTS, start=OPEN_START, heading=OPEN_HEADING),
                   OPEN_PIECES, OPEN_START, OPEN_HEADING),
    "tight": (Composite(segments=TIGHT_SEGMENTS, heading=2.5), TIGHT_PIECES, (0.0, 0.0), 2.5),
    "racetrack_preset": (racetrack(60.0, 25.0), _stadium_pieces(60.0, 25.0, 15.0),
                         (0.0, 0.0), 0.0),
    "racetrack_cw": (racetrack(30.0, 8.0, start=(5.0, -1.0), heading=-0.7, clockwise=True,
                               transition=12.0),
                     _stadium_pieces(30.0, 8.0, 12.0, clockwise=True), (5.0, -1.0), -0.7),
    "racetrack_g1": (racetrack(60.0, 25.0, transition=0.0), _stadium_pieces(60.0, 25.0, 0.0),
                     (0.0, 0.0), 0.0),
}


def _joins(pieces: Pieces) -> np.ndarray:
    return np.cumsum([0.0] + [p[0] for p in pieces])


@pytest.mark.parametrize("name", sorted(CASES))
def test_geometry_matches_independent_integration(name: str) -> None:
    """Position to 1e-12 m, heading, curvature and g = dkappa/dsigma against _reference."""
    path, pieces, start, heading = CASES[name]
    total = float(sum(p[0] for p in pieces))
    rng = np.random.default_rng(7)
    sig = np.concatenate([rng.uniform(0.0, total, 600), _joins(pieces)[:-1] + 1e-6])
    ref = _reference(pieces, start, heading, sig)
    got = path.evaluate(sig)
    np.testing.assert_allclose(got.x, ref["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.y, ref["y"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.theta, ref["theta"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.kappa, ref["kappa"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.dkappa, ref["dkappa"], rtol=0, atol=1e-15)
    pose = path.pose(sig)  # the cheap hot-loop view gives the same numbers
    for field in ("x", "y", "cos_theta", "sin_theta", "kappa"):
        np.testing.assert_array_equal(getattr(pose, field), getattr(got, field))


@pytest.mark.parametrize("name", sorted(CASES))
def test_length_is_sum_of_pieces(name: str) -> None:
    path, pieces, _, _ = CASES[name]
    assert path.length == pytest.approx(sum(p[0] for p in pieces), abs=1e-12)
    np.testing.assert_allclose(path.joins, _joins(pieces), rtol=0, atol=1e-12)


def test_racetrack_lap_length_unchanged_by_transitions() -> None:
    """Centred transitions keep the lap at 2 straight + 2 pi radius (the preset's 277.08 m)."""
    for tr in (0.0, 5.0, RACETRACK_TRANSITION, 40.0):
        assert racetrack(60.0, 25.0, transition=tr).length == pytest.approx(
            120.0 + 50.0 * math.pi, abs=1e-12)


@pytest.mark.parametrize("name", ["open_chain", "tight", "racetrack_preset", "racetrack_cw"])
def test_joins_are_continuous(name: str) -> None:
    """Both sides of every internal join agree: position (to the tangent step), heading,
    and curvature wherever the chain is G2 (all joins but the open chain's clothoid-line)."""
    path, pieces, _, _ = CASES[name]
    eps = 1e-7
    joins = _joins(pieces)[1:-1]
    lo, hi, mid = path.evaluate(joins - eps), path.evaluate(joins + eps), path.evaluate(joins)
    np.testing.assert_allclose(hi.x - lo.x, 2 * eps * mid.cos_theta, rtol=0, atol=1e-10)
    np.testing.assert_allclose(hi.y - lo.y, 2 * eps * mid.sin_theta, rtol=0, atol=1e-10)
    # one-sided slopes: theta' = kappa and kappa' = g on either side
    np.testing.assert_allclose(hi.theta - lo.theta, eps * (lo.kappa + hi.kappa), rtol=0,
                               atol=1e-14)
    g1 = [n for n in range(len(pieces) - 1) if pieces[n][2] != pieces[n + 1][1]]
    assert g1 == ([3] if name == "open_chain" else [])  # the one deliberate jump
    g2 = np.array([n not in g1 for n in range(len(joins))])
    np.testing.assert_allclose((hi.kappa - lo.kappa)[g2], eps * (lo.dkappa + hi.dkappa)[g2],
                               rtol=0, atol=1e-14)
    assert np.any(lo.dkappa != hi.dkappa)  # g itself jumps at the joins (G2, not G3)


# decimal lengths whose bin arithmetic rounds across a node (needs the lookup's backward step)
ROUNDING_LINES = Composite(segments=(("line", 0.4), ("line", 2.2), ("line", 0.6000000000000001),
                                     ("line", 0.6), ("line", 0.6000000000000001)))


@pytest.mark.parametrize("name", [*sorted(CASES), "rounding_lines"])
def test_node_lookup_is_the_binary_search(name: str) -> None:
    """The uniform-bin node lookup picks the node np.searchsorted picks, at and beside
    every node, and NaN arc lengths give NaN geometry (no exception, no warning)."""
    path = ROUNDING_LINES if name == "rounding_lines" else CASES[name][0]
    nodes = path.kernel.td
    u = np.concatenate([nodes, np.nextafter(nodes, -np.inf)[1:], np.nextafter(nodes, np.inf),
                        np.random.default_rng(3).uniform(0.0, path.length, 5000), [path.length]])
    expected = np.clip(np.searchsorted(nodes, u, side="right") - 1, 0, len(nodes) - 1)
    np.testing.assert_array_equal(node_indices(path.kernel, u), expected)
    smp = path.pose(np.array([0.5, np.nan]))
    assert np.isfinite(smp.x[0]) and np.isnan(smp.x[1]) and np.isnan(smp.cos_theta[1])


def test_g1_racetrack_jumps_where_g2_does_not() -> None:
    """Guard against a vacuous continuity test: the G1 chain's kappa jumps by 1/R."""
    path, pieces, _, _ = CASES["racetrack_g1"]
    joins = _joins(pieces)[1:-1]
    jump = path.evaluate(joins + 1e-7).kappa - path.evaluate(joins - 1e-7).kappa
    np.testing.assert_allclose(np.abs(jump), 1 / 25.0, atol=1e-12)


@pytest.mark.parametrize("name", ["racetrack_preset", "racetrack_cw"])
def test_g2_racetrack_closes(name: str) -> None:
    """The same segments as an open chain end at the start with one full turn."""
    path = CASES[name][0]
    assert isinstance(path, Composite)
    chain = Composite(segments=path.segments, start=path.start, heading=path.heading)
    end = chain.evaluate(np.array([chain.length]))
    assert math.hypot(end.x[0] - path.start[0], end.y[0] - path.start[1]) < 1e-10
    assert end.theta[0] - path.heading == pytest.approx(path.lap_turn, abs=1e-12)
    assert abs(path.lap_turn) == pytest.approx(2 * math.pi)


def test_g1_racetrack_is_the_old_stadium() -> None:
    """transition = 0 is the line/arc chain of before, pose for pose (closed form here)."""
    straight, radius, heading, start = 40.0, 15.0, 0.3, (1.0, 2.0)
    path = racetrack(straight, radius, start=start, heading=heading, transition=0.0)
    assert path.segments == (("line", straight), ("arc", radius, math.pi), ("line", straight),
                             ("arc", radius, math.pi))
    assert path.length == 2 * straight + 2 * math.pi * radius
    sig = np.linspace(-50.0, 3 * path.length, 4001) + 0.0123  # no sample exactly on a join
    u = np.mod(sig, path.length)
    c, s = math.cos(heading), math.sin(heading)
    # local frame: first straight along +x from the origin, centres at (straight, R), (0, R)
    arc = np.pi * radius
    lx, ly = np.empty_like(u), np.empty_like(u)
    a1 = (u >= straight) & (u < straight + arc)
    l2 = (u >= straight + arc) & (u < 2 * straight + arc)
    a2 = u >= 2 * straight + arc
    l1 = ~(a1 | l2 | a2)
    lx[l1], ly[l1] = u[l1], 0.0
    phi = (u[a1] - straight) / radius - np.pi / 2
    lx[a1], ly[a1] = straight + radius * np.cos(phi), radius + radius * np.sin(phi)
    lx[l2], ly[l2] = straight - (u[l2] - straight - arc), 2 * radius
    phi = (u[a2] - 2 * straight - arc) / radius + np.pi / 2
    lx[a2], ly[a2] = radius * np.cos(phi), radius + radius * np.sin(phi)
    got = path.evaluate(sig)
    np.testing.assert_allclose(got.x, start[0] + c * lx - s * ly, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.y, start[1] + s * lx + c * ly, rtol=0, atol=1e-9)
    kappa = np.where(a1 | a2, 1.0 / radius, 0.0)
    np.testing.assert_allclose(got.kappa, kappa, rtol=0, atol=0)
    np.testing.assert_array_equal(got.dkappa, 0.0)


def test_racetrack_clothoids_ramp_curvature() -> None:
    """g = +-1/(R T) on the clothoids, 0 elsewhere; arcs at 1/R, pure straights at 0."""
    path = racetrack(60.0, 25.0, transition=15.0)
    joins = np.asarray(path.joins)
    mids = 0.5 * (joins[:-1] + joins[1:])
    smp = path.evaluate(mids)
    g = 1 / (25.0 * 15.0)
    np.testing.assert_allclose(smp.dkappa, [0, g, 0, -g] * 2, rtol=0, atol=1e-15)
    np.testing.assert_allclose(smp.kappa, [0, 0.02, 0.04, 0.02] * 2, rtol=0, atol=1e-15)


def test_clothoid_transitions_keep_length_and_turn() -> None:
    """Each clothoid turns what the two halves it replaces turned."""
    chain = (("line", 10.0), ("arc", 8.0, 1.2), ("arc", 15.0, -2.0), ("line", 5.0),
             ("arc", 6.0, 0.7))
    out = clothoid_transitions(chain, 4.0)
    assert [s[0] for s in out] == ["line", "clothoid", "arc", "clothoid", "arc", "clothoid",
                                   "line", "clothoid", "arc"]
    np.testing.assert_allclose([out[0][1], out[6][1]], [10.0 - 2.0, 5.0 - 4.0])
    np.testing.assert_allclose([out[2][2], out[4][2], out[8][2]],
                               [1.2 - 4.0 / 8.0, -2.0 + 4.0 / 15.0, 0.7 - 2.0 / 6.0])
    np.testing.assert_allclose([out[k][2] for k in (1, 3, 5, 7)],
                               [1 / 8.0, -1 / 15.0, 0.0, 1 / 6.0])
    a, b = Composite(segments=chain, heading=0.2), Composite(segments=out, heading=0.2)
    assert b.length == pytest.approx(a.length, abs=1e-12)
    ends = a.evaluate(np.array([a.length])), b.evaluate(np.array([b.length]))
    assert ends[1].theta[0] == pytest.approx(ends[0].theta[0], abs=1e-12)
    assert clothoid_transitions(chain, 0.0) == chain


BAD = {
    "clothoid_length_zero": (lambda: Composite(segments=(("clothoid", 0.0, 0.1),)),
                             r"segments\[0\] length = 0\.0: must be a finite number in \(0"),
    "clothoid_length_nan": (lambda: Composite(segments=(("line", 1.0),
                                                        ("clothoid", math.nan, 0.1))),
                            r"segments\[1\] length = .*: must be a finite number"),
    "clothoid_kappa_inf": (lambda: Composite(segments=(("clothoid", 5.0, math.inf),)),
                           r"segments\[0\] kappa_end = inf: must be a finite number"),
    "clothoid_arity": (lambda: Composite(segments=(("line", 1.0), ("clothoid", 5.0))),
                       r"segments\[1\] must be .*\('clothoid', length, kappa_end\)"),
    "segment_not_a_tuple": (lambda: Composite(segments=(("line", 1.0), 5.0)),  # type: ignore[arg-type]
                            r"segments\[1\] must be"),
    "clothoid_too_extreme": (lambda: Composite(segments=(("clothoid", 1e4, 1e3),)),
                             r"segments\[0\] clothoid of 10000 m .* needs \d+ table nodes"),
    "closed_clothoid_chain_open": (
        lambda: Composite(segments=(("line", 10.0), ("clothoid", 5.0, 0.2), ("arc", 5.0, 2.0),
                                    ("clothoid", 5.0, 0.0)), closed=True),
        "closed=True but the chain ends"),
    "transitions_negative": (lambda: clothoid_transitions((("line", 5.0),), -1.0),
                             r"transition must be >= 0 m, got -1.0"),
    "transitions_clothoid_input": (
        lambda: clothoid_transitions((("line", 5.0), ("clothoid", 3.0, 0.1)), 1.0),
        r"segments\[1\] must be \('line', length\) or \('arc', radius, turn\)"),
    "transitions_too_long": (
        lambda: clothoid_transitions((("line", 5.0), ("arc", 3.0, 1.0), ("line", 5.0)), 4.0),
        r"segments\[1\] is 3 m long but its transitions take 4 m .* below 3 m"),
    "transitions_bad_segment": (lambda: clothoid_transitions((("arc", -3.0, 1.0),), 1.0),
                                r"segments\[0\] radius = .*: must be a finite number in \(0"),
    "racetrack_transition_negative": (lambda: racetrack(transition=-1.0),
                                      r"racetrack.transition must be in \[0, .*got -1.0"),
    "racetrack_transition_too_long_straight": (
        lambda: racetrack(straight=10.0, radius=25.0, transition=10.0),
        r"racetrack.transition must be in \[0, min\(straight, pi radius\)\) = \[0, 10\) m"),
    "racetrack_transition_too_long_arc": (
        lambda: racetrack(straight=50.0, radius=5.0, transition=16.0),
        r"\[0, 15.708\) m, got 16.0"),
    "racetrack_transition_nan": (lambda: racetrack(transition=math.nan),
                                 "racetrack.transition = .*: must be a finite number"),
    "racetrack_straight": (lambda: racetrack(straight=0.0),
                           "racetrack.straight = 0.0: must be a finite number in \\(0"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_segments_raise(case: str) -> None:
    make, pattern = BAD[case]
    with pytest.raises(ValueError, match=pattern):
        make()


# ----------------------------------------------------------------- acceptance (SPEC S3/S4)
@pytest.mark.slow
def test_reference_controller_holds_formation_on_g2_racetrack() -> None:
    """300 s after convergence (t > 100 s of 400 s), formation error and |Delta s| stay
    below 1e-3 m on the G2 racetrack; on the G1 chain both spike above S7's 0.1 m."""
    from baselines.lyapunov import LyapunovController
    from coordpf_env import simulate
    from coordpf_env.scenario import SCENARIOS

    worst = {}
    for tr in (RACETRACK_TRANSITION, 0.0):
        sc = dataclasses.replace(SCENARIOS["racetrack"], horizon=400.0,
                                 path=racetrack(60.0, 25.0, transition=tr))
        traj = simulate(sc, LyapunovController(limits=sc.limits), seed=0)
        assert not traj.terminated and traj.t[-1] == pytest.approx(400.0)
        late = traj.t > 100.0
        worst[tr] = (float(np.max(traj.formation_error[late])),
                     float(np.max(np.abs(traj.delta_s[late]))))
    assert SCENARIOS["racetrack"].path == racetrack(60.0, 25.0, transition=RACETRACK_TRANSITION)
    assert max(worst[RACETRACK_TRANSITION]) < 1e-3, worst
    assert min(worst[0.0]) > 0.1, worst
