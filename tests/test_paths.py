"""Geometry of every path type (SPEC "Frames and signs", S3): finite-difference checks
of |dp/dsigma| = 1, dtheta/dsigma = kappa, dkappa/dsigma = g, wrapping and straight
continuation, arc-length table accuracy, and one test per ValueError."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from coordpf_env.paths import (
    ARC_LENGTH_TOL,
    Circle,
    Composite,
    Lemniscate,
    Line,
    Path,
    Sinusoid,
    WaypointSpline,
    racetrack,
    wrap_to_pi,
)

OPEN_SEGMENTS = (("line", 10.0), ("arc", 8.0, 1.2), ("arc", 15.0, -2.0), ("line", 5.0),
                 ("arc", 6.0, 0.7))
# clothoids from kappa = 0, through it (S-curve) and up to a tight 0.5 1/m, and a G1 jump
CLOTHOID_SEGMENTS = (("clothoid", 12.0, 0.15), ("arc", 1 / 0.15, 0.8), ("clothoid", 20.0, -0.1),
                     ("clothoid", 5.0, 0.3), ("line", 4.0), ("clothoid", 10.0, 0.5))
CLOSED_SPLINE = ((0.0, 0.0), (40.0, -10.0), (80.0, 5.0), (90.0, 45.0), (50.0, 70.0), (5.0, 50.0))
OPEN_SPLINE = ((0.0, 0.0), (20.0, 5.0), (35.0, -5.0), (50.0, 10.0), (55.0, 30.0))

PATHS: dict[str, Path] = {
    "line": Line(start=(1.0, -2.0), heading=0.7, length=50.0),
    "circle_ccw": Circle(center=(3.0, 4.0), radius=12.0, start_angle=0.3),
    "circle_cw": Circle(center=(-1.0, 2.0), radius=8.0, clockwise=True, start_angle=1.0),
    "racetrack": racetrack(straight=30.0, radius=10.0, start=(1.0, 1.0), heading=0.2),
    "racetrack_cw": racetrack(straight=20.0, radius=7.0, clockwise=True),
    "racetrack_g1": racetrack(straight=30.0, radius=10.0, heading=-0.4, transition=0.0),
    "composite_clothoid": Composite(segments=CLOTHOID_SEGMENTS, start=(1.0, 2.0), heading=-0.6),
    "composite_open": Composite(segments=OPEN_SEGMENTS, start=(0.0, 0.0), heading=0.3),
    "sinusoid": Sinusoid(amplitude=6.0, wavelength=50.0, origin=(2.0, -1.0), heading=0.4),
    "lemniscate": Lemniscate(a=40.0, b=30.0, center=(1.0, 2.0)),
    "spline_open": WaypointSpline(points=OPEN_SPLINE),
    "spline_closed": WaypointSpline(points=CLOSED_SPLINE, closed=True),
}
# one-lap heading change expected of each closed path
LAP_TURN = {"circle_ccw": 2 * math.pi, "circle_cw": -2 * math.pi, "racetrack": 2 * math.pi,
            "racetrack_cw": -2 * math.pi, "racetrack_g1": 2 * math.pi, "lemniscate": 0.0,
            "spline_closed": 2 * math.pi}
H = 1e-4  # finite-difference step for position and heading [m]
H_KAPPA = 1e-3  # step for curvature [m]


def _knots(name: str, path: Path) -> np.ndarray:
    """Arc lengths where kappa or g may jump (segment joins, spline knots, open ends)."""
    if isinstance(path, Composite):
        lengths = [seg[1] if seg[0] in ("line", "clothoid")
                   else seg[1] * abs(seg[2])  # type: ignore[operator]
                   for seg in path.segments]
        return np.concatenate([[0.0], np.cumsum(lengths)])
    if isinstance(path, WaypointSpline):
        # the spline interpolates its waypoints: locate them on a dense sample
        sig = np.linspace(0.0, path.length, 400_001)
        smp = path.evaluate(sig)
        pts = np.asarray(path.points)
        d2 = (smp.x[:, None] - pts[:, 0]) ** 2 + (smp.y[:, None] - pts[:, 1]) ** 2
        return np.concatenate([sig[np.argmin(d2, axis=0)], [0.0, path.length]])
    if not path.closed and not isinstance(path, Line | Sinusoid):
        return np.array([0.0, path.length])  # pragma: no cover - no such path today
    return np.array([])


def _samples(name: str, path: Path, n: int = 400) -> np.ndarray:
    """Arc lengths spread over (and for periodic paths beyond) one extent, away from knots."""
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    periodic = path.closed or isinstance(path, Line | Sinusoid)
    lo, hi = (-0.3 * path.length, 1.3 * path.length) if periodic else (0.0, path.length)
    sig = rng.uniform(lo, hi, size=4 * n)
    knots = _knots(name, path)
    if knots.size:
        u = np.mod(sig, path.length) if path.closed else sig
        dist = np.min(np.abs(u[:, None] - knots[None, :]), axis=1)
        if path.closed:  # distance across the lap join too
            dist = np.minimum(dist, np.min(np.abs(u[:, None] - knots[None, :] - path.length),
                                           axis=1))
        sig = sig[dist > 5 * H_KAPPA]
    return sig[:n]


@pytest.fixture(params=sorted(PATHS), scope="module")
def named_path(request: pytest.FixtureRequest) -> tuple[str, Path]:
    return request.param, PATHS[request.param]


def test_unit_speed_along_tangent(named_path: tuple[str, Path]) -> None:
    """dp/dsigma = (cos theta, sin theta): unit speed, so sigma is true arc length."""
    name, path = named_path
    sig = _samples(name, path)
    plus, minus, mid = path.evaluate(sig + H), path.evaluate(sig - H), path.evaluate(sig)
    dx = (plus.x - minus.x) / (2 * H)
    dy = (plus.y - minus.y) / (2 * H)
    np.testing.assert_allclose(np.hypot(dx, dy), 1.0, atol=1e-7)
    np.testing.assert_allclose(dx, mid.cos_theta, atol=1e-7)
    np.testing.assert_allclose(dy, mid.sin_theta, atol=1e-7)
    np.testing.assert_allclose(mid.cos_theta, np.cos(mid.theta), atol=1e-12)
    np.testing.assert_allclose(mid.sin_theta, np.sin(mid.theta), atol=1e-12)


def test_heading_rate_is_curvature(named_path: tuple[str, Path]) -> None:
    """dtheta/dsigma = kappa with theta unwrapped (no 2*pi jumps anywhere)."""
    name, path = named_path
    sig = _samples(name, path)
    plus, minus, mid = path.evaluate(sig + H), path.evaluate(sig - H), path.evaluate(sig)
    scale = max(float(np.max(np.abs(mid.kappa))), 1e-3)
    np.testing.assert_allclose((plus.theta - minus.theta) / (2 * H), mid.kappa,
                               atol=1e-6 * scale + 1e-9)


def test_curvature_rate_is_dkappa(named_path: tuple[str, Path]) -> None:
    """dkappa/dsigma = g (sampled away from joins where kappa or g jump)."""
    name, path = named_path
    sig = _samples(name, path)
    plus, minus = path.evaluate(sig + H_KAPPA), path.evaluate(sig - H_KAPPA)
    mid = path.evaluate(sig)
    scale = max(float(np.max(np.abs(mid.dkappa))), 1e-4)
    np.testing.assert_allclose((plus.kappa - minus.kappa) / (2 * H_KAPPA), mid.dkappa,
                               atol=1e-5 * scale + 1e-10)


def test_sampled_paths_really_curve() -> None:
    """Guard against a vacuous geometry test: curved paths have kappa and g != 0."""
    for name in ("sinusoid", "lemniscate", "spline_open", "spline_closed", "racetrack",
                 "racetrack_cw", "composite_clothoid"):
        smp = PATHS[name].evaluate(_samples(name, PATHS[name]))
        assert np.max(np.abs(smp.kappa)) > 1e-2, name
        assert np.max(np.abs(smp.dkappa)) > 1e-4, name


@pytest.mark.parametrize("name", sorted(LAP_TURN))
def test_closed_paths_wrap(name: str) -> None:
    """Closed: position and curvature periodic in sigma, theta grows by lap_turn per lap."""
    path = PATHS[name]
    assert path.closed
    assert path.lap_turn == pytest.approx(LAP_TURN[name], abs=1e-9)
    sig = np.linspace(0.0, path.length, 97)[:-1] + 0.123
    base = path.evaluate(sig)
    for laps in (-2, -1, 1, 3):
        other = path.evaluate(sig + laps * path.length)
        tol = 1e-9 * max(1.0, abs(laps) * path.length)
        np.testing.assert_allclose(other.x, base.x, atol=tol)
        np.testing.assert_allclose(other.y, base.y, atol=tol)
        np.testing.assert_allclose(other.kappa, base.kappa, atol=1e-9)
        np.testing.assert_allclose(other.theta, base.theta + laps * path.lap_turn, atol=1e-9)
    # one lap returns to the start with the same heading modulo 2 pi
    ends = path.evaluate(np.array([0.0, path.length]))
    assert math.hypot(ends.x[1] - ends.x[0], ends.y[1] - ends.y[0]) < 1e-9
    assert ends.theta[1] - ends.theta[0] == pytest.approx(path.lap_turn, abs=1e-9)
    assert path.theta0 == pytest.approx(float(ends.theta[0]))


def test_sinusoid_repeats_with_a_translation() -> None:
    path = PATHS["sinusoid"]
    assert not path.closed and path.lap_turn == 0.0
    sig = np.linspace(0.0, path.length, 50)
    base, nxt = path.evaluate(sig), path.evaluate(sig + 2 * path.length)
    shift = 2 * 50.0 * np.array([math.cos(0.4), math.sin(0.4)])
    np.testing.assert_allclose(nxt.x - base.x, shift[0], atol=1e-9)
    np.testing.assert_allclose(nxt.y - base.y, shift[1], atol=1e-9)
    np.testing.assert_allclose(nxt.theta, base.theta, atol=1e-9)


@pytest.mark.parametrize("name", ["line", "composite_open", "composite_clothoid", "spline_open"])
def test_open_paths_continue_straight(name: str) -> None:
    """Beyond either end an open path is the straight line along its end tangent."""
    path = PATHS[name]
    ends = path.evaluate(np.array([0.0, path.length]))
    for k, sign in ((0, -1.0), (1, 1.0)):
        extra = sign * np.array([0.5, 3.0, 40.0])
        out = path.evaluate(ends_sigma := (k * path.length + extra))
        assert ends_sigma.shape == out.x.shape
        np.testing.assert_allclose(out.x, ends.x[k] + extra * ends.cos_theta[k], atol=1e-9)
        np.testing.assert_allclose(out.y, ends.y[k] + extra * ends.sin_theta[k], atol=1e-9)
        np.testing.assert_allclose(out.theta, ends.theta[k], atol=1e-12)
        np.testing.assert_array_equal(out.kappa, 0.0)
        np.testing.assert_array_equal(out.dkappa, 0.0)


def test_composite_geometry() -> None:
    """The open chain's arcs have the curvature of their radius and sign."""
    path = PATHS["composite_open"]
    knots = _knots("composite_open", path)
    mids = 0.5 * (knots[:-1] + knots[1:])
    expected = [0.0, 1 / 8.0, -1 / 15.0, 0.0, 1 / 6.0]
    np.testing.assert_allclose(path.evaluate(mids).kappa, expected, atol=1e-12)
    end = path.evaluate(np.array([path.length]))
    assert end.theta[0] == pytest.approx(0.3 + 1.2 - 2.0 + 0.7)


def test_circle_geometry() -> None:
    for name, sign in (("circle_ccw", 1.0), ("circle_cw", -1.0)):
        c: Circle = PATHS[name]  # type: ignore[assignment]
        sig = np.linspace(-10.0, 100.0, 111)
        smp = c.evaluate(sig)
        np.testing.assert_allclose(np.hypot(smp.x - c.center[0], smp.y - c.center[1]), c.radius)
        np.testing.assert_allclose(smp.kappa, sign / c.radius)
        assert c.length == pytest.approx(2 * math.pi * c.radius)
        # the left normal points at the centre of a CCW circle and away from a CW one
        nx, ny = -smp.sin_theta, smp.cos_theta
        to_c = np.array([c.center[0] - smp.x, c.center[1] - smp.y]) / c.radius
        np.testing.assert_allclose(nx * to_c[0] + ny * to_c[1], sign, atol=1e-12)


# ----------------------------------------------------------------- arc-length tables
def _gauss_arc(speed, t0: float, t1: float, panels: int = 4000, order: int = 20) -> float:
    """Brute-force arc length, composite Gauss-Legendre independent of the path's own."""
    xg, wg = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(t0, t1, panels + 1)
    half = 0.5 * np.diff(edges)[:, None]
    pts = 0.5 * (edges[:-1] + edges[1:])[:, None] + half * xg
    return float(np.sum(half * speed(pts) * wg))


@pytest.mark.parametrize("name", ["sinusoid", "lemniscate", "spline_open", "spline_closed"])
def test_table_error_within_tolerance(name: str) -> None:
    assert PATHS[name]._table_error <= ARC_LENGTH_TOL  # type: ignore[attr-defined]


def test_sinusoid_arc_length_accurate() -> None:
    """Total length and sigma(x) against independent quadrature of sqrt(1 + y'^2)."""
    a, lam = 6.0, 50.0
    path = PATHS["sinusoid"]
    w = 2 * math.pi / lam

    def speed(x: np.ndarray) -> np.ndarray:
        return np.sqrt(1.0 + (a * w * np.cos(w * x)) ** 2)

    assert path.length == pytest.approx(_gauss_arc(speed, 0.0, lam), abs=1e-9)
    # a point at arc length sigma sits at local abscissa X with arc(0, X) = sigma
    sig = np.array([0.7, 5.0, 13.3, 27.9, 41.0, 55.5])
    smp = path.evaluate(sig)
    c, s = math.cos(0.4), math.sin(0.4)
    lx = c * (smp.x - 2.0) + s * (smp.y + 1.0)
    ly = -s * (smp.x - 2.0) + c * (smp.y + 1.0)
    np.testing.assert_allclose(ly, a * np.sin(w * lx), atol=1e-9)  # on the curve
    arcs = [_gauss_arc(speed, 0.0, float(x), panels=400) for x in lx]
    np.testing.assert_allclose(arcs, sig, atol=1e-8)


def test_sinusoid_length_matches_fine_polyline() -> None:
    """Richardson-extrapolated polyline length of one wavelength (second check)."""
    a, lam = 6.0, 50.0
    path = PATHS["sinusoid"]

    def poly(n: int) -> float:
        x = np.linspace(0.0, lam, n + 1)
        return float(np.sum(np.hypot(np.diff(x), np.diff(a * np.sin(2 * np.pi * x / lam)))))

    est = (4 * poly(200_000) - poly(100_000)) / 3
    assert path.length == pytest.approx(est, abs=1e-7)


def test_lemniscate_length_accurate() -> None:
    a, b = 40.0, 30.0

    def speed(t: np.ndarray) -> np.ndarray:
        return np.hypot(a * np.sin(t), b * np.cos(2 * t))

    assert PATHS["lemniscate"].length == pytest.approx(_gauss_arc(speed, 0.0, 2 * math.pi),
                                                        abs=1e-8)


def test_spline_passes_through_waypoints() -> None:
    for name, pts in (("spline_open", OPEN_SPLINE), ("spline_closed", CLOSED_SPLINE)):
        path = PATHS[name]
        smp = path.evaluate(np.linspace(0.0, path.length, 400_001))
        for px, py in pts:
            assert np.min(np.hypot(smp.x - px, smp.y - py)) < 1e-3, (name, px, py)


def test_evaluate_broadcasts_shapes(named_path: tuple[str, Path]) -> None:
    _, path = named_path
    sig = np.linspace(0.0, path.length, 12).reshape(3, 4)
    smp = path.evaluate(sig)
    assert all(np.shape(f) == (3, 4) for f in smp)
    flat = path.evaluate(sig.ravel())
    np.testing.assert_array_equal(smp.x.ravel(), flat.x)


def test_pose_is_evaluate(named_path: tuple[str, Path]) -> None:
    """The hot-loop ``pose`` returns the very numbers of ``evaluate``."""
    name, path = named_path
    sig = np.concatenate([_samples(name, path, 200), np.linspace(-5.0, path.length + 5.0, 64)])
    pose, full = path.pose(sig), path.evaluate(sig)
    for f in pose._fields:
        np.testing.assert_allclose(getattr(pose, f), getattr(full, f), rtol=0, atol=1e-12)


def test_wrap_to_pi() -> None:
    a = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 3 * math.pi + 0.1, 7.0])
    w = wrap_to_pi(a)
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    assert w[1] == pytest.approx(math.pi)


# ----------------------------------------------------------------- bad input
BAD_INPUT = {
    "line_start_nonfinite": (lambda: Line(start=(math.nan, 0.0)), "Line.start"),
    "line_start_shape": (lambda: Line(start=(0.0, 0.0, 1.0)), "Line.start"),
    "line_heading_nonfinite": (lambda: Line(heading=math.inf), "Line.heading"),
    "line_length_zero": (lambda: Line(length=0.0), "Line.length"),
    "circle_radius_zero": (lambda: Circle(radius=0.0), "Circle.radius"),
    "circle_radius_negative": (lambda: Circle(radius=-3.0), "Circle.radius"),
    "circle_radius_nan": (lambda: Circle(radius=math.nan), "Circle.radius"),
    "circle_center_nonfinite": (lambda: Circle(center=(0.0, math.inf)), "Circle.center"),
    "circle_start_angle_nan": (lambda: Circle(start_angle=math.nan), "Circle.start_angle"),
    "composite_empty": (lambda: Composite(segments=()), "Composite.segments"),
    "composite_bad_kind": (lambda: Composite(segments=(("spiral", 3.0),)), "segments[0]"),
    "composite_bad_arity": (lambda: Composite(segments=(("line", 3.0), ("arc", 3.0))),
                            "segments[1]"),
    "composite_line_length": (lambda: Composite(segments=(("line", -1.0),)), "segments[0]"),
    "composite_arc_radius": (lambda: Composite(segments=(("arc", 0.0, 1.0),)), "radius"),
    "composite_arc_zero_turn": (lambda: Composite(segments=(("arc", 5.0, 0.0),)), "turn"),
    "composite_arc_nan_turn": (lambda: Composite(segments=(("arc", 5.0, math.nan),)), "turn"),
    "composite_clothoid_length": (lambda: Composite(segments=(("clothoid", -2.0, 0.1),)),
                                  r"segments[0] length = -2.0: must be a finite number in"),
    "composite_clothoid_kappa": (lambda: Composite(segments=(("clothoid", 2.0, math.nan),)),
                                 r"segments[0] kappa_end"),
    "racetrack_transition": (lambda: racetrack(straight=10.0, transition=12.0),
                             "racetrack.transition"),
    # type checks of the shared validator reach the segments too (no silent coercion)
    "racetrack_straight_str": (lambda: racetrack(straight="60"), "(got a str)"),
    "composite_length_bool": (lambda: Composite(segments=(("line", True),)), "(got a bool)"),
    "composite_start_nonfinite": (lambda: Composite(start=(math.inf, 0.0)), "Composite.start"),
    "composite_heading_nan": (lambda: Composite(heading=math.nan), "Composite.heading"),
    "composite_not_closing": (
        lambda: Composite(segments=(("line", 10.0), ("arc", 5.0, math.pi), ("line", 9.0),
                                    ("arc", 5.0, math.pi)), closed=True), "closed"),
    "racetrack_radius": (lambda: racetrack(radius=-1.0), "radius"),
    "sinusoid_amplitude": (lambda: Sinusoid(amplitude=0.0), "Sinusoid.amplitude"),
    "sinusoid_wavelength": (lambda: Sinusoid(wavelength=-5.0), "Sinusoid.wavelength"),
    "sinusoid_origin": (lambda: Sinusoid(origin=(math.nan, 0.0)), "Sinusoid.origin"),
    "lemniscate_a": (lambda: Lemniscate(a=0.0), "Lemniscate.a"),
    "lemniscate_b": (lambda: Lemniscate(b=math.inf), "Lemniscate.b"),
    "spline_open_one_point": (lambda: WaypointSpline(points=((0.0, 0.0),)),
                              "must be a sequence of 2 to 1000"),
    "spline_closed_two_points": (
        lambda: WaypointSpline(points=((0.0, 0.0), (5.0, 0.0)), closed=True), "at least 3"),
    "spline_bad_shape": (lambda: WaypointSpline(points=((0.0, 0.0, 1.0), (5.0, 0.0, 2.0))),
                         "WaypointSpline.points"),
    "spline_nonfinite": (lambda: WaypointSpline(points=((0.0, 0.0), (math.nan, 1.0))),
                         "finite"),
    "spline_duplicate": (
        lambda: WaypointSpline(points=((0.0, 0.0), (5.0, 1.0), (5.0, 1.0), (9.0, 3.0))),
        "coincide"),
    "spline_closed_duplicate": (
        lambda: WaypointSpline(points=((0.0, 0.0), (0.0, 0.0), (5.0, 1.0), (9.0, 3.0)),
                               closed=True), "coincide"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_input_raises(case: str) -> None:
    make, fragment = BAD_INPUT[case]
    with pytest.raises(ValueError, match=fragment.replace("[", r"\[").replace("]", r"\]")):
        make()


def test_closed_spline_tolerates_repeated_first_point() -> None:
    a = WaypointSpline(points=CLOSED_SPLINE, closed=True)
    b = WaypointSpline(points=(*CLOSED_SPLINE, CLOSED_SPLINE[0]), closed=True)
    assert a.length == pytest.approx(b.length, abs=1e-12)
