"""A small mutation runner: does the maths test selection catch deliberate bugs?

Each mutant is one exact snippet of today's code and its replacement (a flipped sign,
a dropped term, a wrong evaluation point, ...). For each mutant the runner copies the
repository (git-tracked files plus untracked, non-ignored ones) to a temporary
directory, applies the replacement (refusing unless the snippet occurs exactly once),
runs ``python -m pytest -q -x -p no:cacheprovider <tests>`` there and reports the
mutant *killed* (a test failed) or *survived* (the selection passed).

Usage (from the repository root)::

    python tools/mutants.py                 # every mutant, default test selection
    python tools/mutants.py --list          # the mutants, no run
    python tools/mutants.py --only b_speed_factor --only c_no_delta_dot
    python tools/mutants.py -j 2 --tests tests/test_coordination.py

The unmutated copy is run first (it must pass, and must import the copy's packages);
a mutant whose tests run past ``--timeout`` counts as killed (a hang is a failure).
When code moves, update the snippet here: an unmatched snippet is reported as an
error, never silently skipped.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The maths test files run against every mutant unless ``--tests`` says otherwise
#: (the quick, sharp ones first: with ``-x`` a mutant dies at its first failing test).
DEFAULT_TESTS = (
    "tests/test_closed_loop_math.py",
    "tests/test_formation_geometry.py",
    "tests/test_kinematics.py",
    "tests/test_coordination.py",
    "tests/test_offset.py",
    "tests/test_paths.py",
    "tests/test_bench_metrics.py",
    "tests/test_speed_profile.py",
    "tests/test_clothoid.py",
    "tests/test_controller.py",
    "tests/test_compiled_step.py",
    "tests/test_vehicles.py",
    "tests/test_backstepping.py",
    "tests/test_layout.py",
    "tests/test_action_path.py",
    "tests/test_evaluation.py",
    "tests/test_reward_table.py",
)


@dataclass(frozen=True)
class Mutant:
    """One deliberate bug: replace ``original`` (exactly once in ``file``) by ``replacement``."""

    name: str
    file: str
    original: str
    replacement: str
    description: str


MUTANTS: tuple[Mutant, ...] = (
    # ------------------------------------------------------------ the three (a, b, c)
    Mutant("a_ff_at_own_rabbit", "coordpf_env/step_kernel.py",
           "_desired(stretch, v1, k_v, delta_s, follower)",
           "_desired(1.0 - d * tk / (1.0 + d * tk), v1, k_v, delta_s, follower)",
           "S4 v_i^d feed-forward 1 - d kappa at the follower's own rabbit, not at sigma_1 + b_i"),
    Mutant("b_speed_factor", "coordpf_env/coordination.py",
           "-np.multiply(d, dkappa_at_leader) * np.square(v1_d)",
           "-np.multiply(d, dkappa_at_leader) * np.asarray(v1_d)",
           "S4 eq. 17: d g v_1^d instead of d g (v_1^d)^2 (the paper's slip)"),
    Mutant("leader_rate_dropped", "coordpf_env/step_kernel.py",
           "_desired_rate(d, bdk, stretch, v1, v1_dot, k_v,",
           "_desired_rate(d, bdk, stretch, v1, 0.0, k_v,",
           "S4 eq. 17: the leader's dv_1^d/dt dropped (the 0.1 code's literal 0)"),
    Mutant("coord_followers_diluted", "coordpf_env/metrics.py",
           "followers = traj.delta_s[:, 1:]", "followers = traj.delta_s",
           "S7 fleet Delta s metrics over the leader too (its 0 dilutes them)"),
    Mutant("c_no_delta_dot", "baselines/lyapunov.py",
           "return (o.kappa * o.s_dot + delta_dot - g.k2",
           "return (o.kappa * o.s_dot - g.k2",
           "S5 yaw-rate law without the delta_dot term"),
    # ------------------------------------------------------------ frenet.py (S2, S5 helpers)
    Mutant("frenet_s_e_dot_sign", "coordpf_env/frenet.py",
           "1.0 - np.multiply(kappa, y_e)", "1.0 + np.multiply(kappa, y_e)",
           "S2 s_e_dot with (1 + kappa y_e)"),
    Mutant("frenet_y_e_dot_no_kappa", "coordpf_env/frenet.py",
           "y_e_dot = -ks * s_e + np.multiply(v, np.sin(psi_e))",
           "y_e_dot = np.multiply(v, np.sin(psi_e))",
           "S2 y_e_dot without -kappa s_dot s_e (so delta_dot misses it too)"),
    Mutant("frenet_delta_rate_no_sech2", "coordpf_env/frenet.py",
           "k_delta * (1.0 - th * th) * np.asarray(y_e_dot)",
           "k_delta * np.asarray(y_e_dot)",
           "S5 delta_dot without the 1 - tanh^2 factor"),
    Mutant("frenet_delta_no_sign_v", "coordpf_env/frenet.py",
           "return -np.sign(v) * theta_a * np.tanh(", "return -theta_a * np.tanh(",
           "S5 approach angle ignores sign(v) (reversing vehicles steer the wrong way)"),
    Mutant("frenet_sinc_diff_mean", "coordpf_env/frenet.py",
           "np.cos(0.5 * np.add(a, b))", "np.cos(0.5 * np.subtract(a, b))",
           "S5 sinc_diff with cos of the half difference instead of the half sum"),
    # ------------------------------------------------------------ coordination.py (S4)
    Mutant("coord_wrap_closed_low", "coordpf_env/coordination.py",
           "np.ceil(ds / lap - 0.5)", "np.floor(ds / lap + 0.5)",
           "S4 Delta s wrapped to [-L/2, L/2) instead of (-L/2, L/2]"),
    Mutant("coord_rate_denominator", "coordpf_env/coordination.py",
           "1.0 + np.square(delta_s))", "1.0 + np.abs(delta_s))",
           "S4 eq. 17: 1 + |Delta s| instead of the atan derivative 1 + Delta s^2"),
    Mutant("coord_rate_pace_unstretched", "coordpf_env/coordination.py",
           "fb = TWO_OVER_PI * k_v * (np.multiply(stretch_at_leader, v1_d) - s_dot)",
           "fb = TWO_OVER_PI * k_v * (v1_d - s_dot)",
           "S4 eq. 17: slot pace v_1^d instead of (1 - d kappa) v_1^d"),
    Mutant("coord_leader_unmasked", "coordpf_env/coordination.py",
           "+ where(follower, TWO_OVER_PI * k_v * np.arctan(delta_s), 0.0))",
           "+ TWO_OVER_PI * k_v * np.arctan(delta_s))",
           "S4 v_d: the atan feedback not masked off for the leader (equivalent: Delta s_1 = 0)"),
    # ------------------------------------------------------------ offset.py (S3)
    Mutant("offset_no_theta0", "coordpf_env/offset.py",
           "return sigma - d * (theta - theta0)", "return sigma - d * theta",
           "S3a without the integration constant theta(0)"),
    Mutant("offset_dkappa_power", "coordpf_env/offset.py",
           "return kappa * inv, dkappa * inv**3", "return kappa * inv, dkappa * inv**2",
           "S3 dkappa_i/ds_i = g / (1 - d kappa)^2 instead of ^3"),
    Mutant("offset_right_normal", "coordpf_env/offset.py",
           "return x - d * sin_theta, y + d * cos_theta",
           "return x + d * sin_theta, y - d * cos_theta",
           "S3 offset along the right normal (the paper's sign)"),
    # ------------------------------------------------------------ step_kernel.py (S3, S4, S7)
    Mutant("core_slot_minus_b", "coordpf_env/step_kernel.py",
           "slot_sigma = sigma1 + b", "slot_sigma = sigma1 - b",
           "S4 slot at sigma_1 - b_i instead of sigma_1 + b_i"),
    Mutant("core_rate_g_at_own_rabbit", "coordpf_env/step_kernel.py",
           "_desired_rate(d, bdk, stretch,", "_desired_rate(d, tdk * stretch**3, stretch,",
           "S4 eq. 17: g at the follower's own rabbit instead of at sigma_1 + b_i"),
    Mutant("core_sigma_rate_sign", "coordpf_env/step_kernel.py",
           "return _target_speed(s_e, v, cos_pe, k1) / (1.0 - d * kap)",
           "return _target_speed(s_e, v, cos_pe, k1) / (1.0 + d * kap)",
           "S3 sigma' = s_dot / (1 + d kappa) (wrong stretch sign in the target law)"),
    Mutant("core_leader_error_to_rabbit", "coordpf_env/step_kernel.py",
           "extra[5, w, i] = (leader_error(path, path_index, sigma, x, y) if i == 0",
           "extra[5, w, i] = (math.hypot(x - tx, y - ty) if i == 0",
           "S7 leader error = distance to its rabbit, not to its path"),
    Mutant("core_psi_e_unwrapped", "coordpf_env/step_kernel.py",
           "return (s_e, y_e, math.atan2(sin_pe, cos_pe), delta_s,",
           "return (s_e, y_e, math.atan2(sin_pe, cos_pe) % (2 * math.pi), delta_s,",
           "S2 psi_e wrapped to [0, 2 pi) instead of (-pi, pi]"),
    Mutant("core_slot_theta0_zero", "coordpf_env/step_kernel.py",
           "delta_s = _own_arc(slot_sigma, d, bth, fleet[THETA0]) - ts",
           "delta_s = _own_arc(slot_sigma, d, bth, 0.0) - ts",
           "S4 s_i^d by S3a with theta(0) = 0 at the slot only (Delta s off by d theta(0))"),
    Mutant("core_leader_newton_no_curvature", "coordpf_env/step_kernel.py",
           "sig = sig + along / (1.0 - k * normal)", "sig = sig + along",
           "S7 leader projection: Newton step without its curvature term"),
    Mutant("core_rk4_weights", "coordpf_env/step_kernel.py",
           "x = x + ((((k2[0] + k3[0]) * 2.0) + k1[0]) + k4[0]) * h6",
           "x = x + ((((k2[0] + k3[0]) * 1.0) + k1[0]) + k4[0]) * h6",
           "RK4: the midpoint stages weighted 1 instead of 2 in x"),
    Mutant("core_stage_heading", "coordpf_env/step_kernel.py",
           "c1, s1 = c0 * ch - s0 * sh, s0 * ch + c0 * sh",
           "c1, s1 = c0, s0",
           "RK4: the midpoint stages evaluated at the step's first heading"),
    Mutant("core_auv_sway_rows", "coordpf_env/step_kernel.py",
           "sw = sw + h6 * (g1[6] + 2.0 * (g2[6] + g3[6]) + g4[6])",
           "sw = sw + h6 * (g1[6] + 2.0 * (g2[6] + g3[6]))",
           "S9 RK4: the sway row's last stage dropped"),
    Mutant("core_reward_effort", "coordpf_env/step_kernel.py",
           "effort = -fleet[WEIGHTS + N_PENALTIES] * 0.5 * (a0 * a0 + a1 * a1)",
           "effort = -fleet[WEIGHTS + N_PENALTIES] * 0.5 * (a0 * a0 + a0 * a1)",
           "reward: the effort term with a0 a1 in place of a1^2"),
    # ------------------------------------------------------------ action path (S8c), reward table
    Mutant("actuator_lag_from_command", "coordpf_env/step_kernel.py",
           "u = prev + gain * (u - prev)", "u = u + gain * (u - prev)",
           "S8c lag: the step taken from the command instead of the previous applied value"),
    Mutant("actuator_rate_limit_dropped", "coordpf_env/step_kernel.py",
           "if step != 0.0:", "if step < 0.0:",
           "S8c: the rate limit never applied"),
    Mutant("input_scale_swapped", "coordpf_env/actions.py",
           "return scenario.limits.a_max, scenario.limits.r_max",
           "return scenario.limits.r_max, scenario.limits.a_max",
           "S1 action scale: a_max and r_max swapped (the presets' limits are equal)"),
    Mutant("reward_reference_added", "coordpf_env/step_kernel.py",
           "x = x - truth[ref, w, i]", "x = x + truth[ref, w, i]",
           "reward: the speed penalty charges v + v_d instead of v - v_d"),
    Mutant("term_errors_reference_added", "coordpf_env/reward.py",
           "column(p.error) - column(p.reference)", "column(p.error) + column(p.reference)",
           "reward table read by shaping and gates: v + v_d as the speed error"),
    Mutant("layout_offsets_by_one", "coordpf_env/layout.py",
           "offset += f.size", "offset += 1",
           "constants layout: each field one slot after the last, whatever its size"),
    Mutant("splice_first_rows", "coordpf_env/core.py",
           "out[worlds] = theirs", "out[:len(theirs)] = theirs",
           "Frame.splice writes the first rows instead of the restarted worlds'"),
    Mutant("restart_evaluates_all_worlds", "coordpf_env/task.py",
           "        state.assign(worlds, fresh)\n        return self.evaluate(fresh)",
           "        state.assign(worlds, fresh)\n        return self.evaluate(state)",
           "a restart evaluates every world, not only the re-drawn ones"),
    # ------------------------------------------------------------ path_kernels.py (paths)
    Mutant("paths_composite_no_lap_turn", "coordpf_env/path_kernels.py",
           "return x, y, th + laps * path[2], ct, st, kap, dkappa",
           "return x, y, th, ct, st, kap, dkappa",
           "Composite theta not unwrapped across laps (S3a breaks after lap 1)"),
    Mutant("paths_circle_pose_unsigned_kappa", "coordpf_env/path_kernels.py",
           "-dirn * sp, dirn * cp, path[5], 0.0)", "-dirn * sp, dirn * cp, abs(path[5]), 0.0)",
           "Circle loses the curvature sign of a clockwise circle"),
    Mutant("paths_wrap_low", "coordpf_env/paths.py",
           "return np.pi - np.mod(np.pi - a, TWO_PI)", "return np.mod(a + np.pi, TWO_PI) - np.pi",
           "wrap_to_pi onto [-pi, pi) instead of (-pi, pi]"),
    Mutant("paths_kernel_wrap_low", "coordpf_env/path_kernels.py",
           "return math.pi - np.mod(math.pi - a, TWO_PI)",
           "return np.mod(a + math.pi, TWO_PI) - math.pi",
           "the compiled wrap (parametric headings) onto [-pi, pi) instead of (-pi, pi]"),
    Mutant("paths_dkappa_sign", "coordpf_env/path_kernels.py",
           "* speed2 - 3.0 * cross * dot)", "* speed2 + 3.0 * cross * dot)",
           "parametric dkappa with the wrong sign on the speed-change term"),
    Mutant("paths_clothoid_horner", "coordpf_env/path_kernels.py",
           "x, y = x0 + px * du, y0 + py * du", "x, y = x0 + px, y0 + py * du",
           "clothoid position: the Taylor polynomial's last factor of u dropped in x"),
    Mutant("paths_spline_segment", "coordpf_env/path_kernels.py",
           "seg = min(max(_search_right(path, off, n, t) - 1, 0), n - 2)",
           "seg = min(max(_search_right(path, off, n, t), 0), n - 2)",
           "spline: the cubic piece after the one holding t"),
    # ------------------------------------------------------------ baselines/lyapunov.py (S5)
    Mutant("lyap_no_speed_ff", "baselines/commands.py",
           "return o.v_d_dot - k4 * (o.v - o.v_d)", "return -k4 * (o.v - o.v_d)",
           "S5 speed law without the v_d_dot feed-forward"),
    Mutant("lyap_gamma_sign", "baselines/lyapunov.py",
           "- g.gamma * o.y_e * o.v * sinc_diff", "+ g.gamma * o.y_e * o.v * sinc_diff",
           "S5 cross term with the wrong sign"),
    Mutant("lyap_no_gamma", "baselines/lyapunov.py",
           "- g.gamma * o.y_e * o.v * sinc_diff", "- o.y_e * o.v * sinc_diff",
           "S5 cross term ignores gamma (paper's gamma = 1 hard-coded)"),
    Mutant("lyap_rates_r_argument", "baselines/lyapunov.py",
           "error_rates(o.s_e, o.y_e, o.psi_e, o.v, 0.0, o.kappa, o.s_dot)",
           "error_rates(o.s_e, o.y_e, o.psi_e, o.v, 1.0, o.kappa, o.s_dot)",
           "S5 y_e_dot taken with r = 1 (equivalent: only psi_e_dot depends on r, unused)"),
    # ------------------------------------------------------------ metrics.py (S7)
    Mutant("metrics_convergence_off_by_one", "coordpf_env/metrics.py",
           "float(t[bad[-1] + 1])", "float(t[bad[-1]])",
           "S7 convergence time at the last violating sample"),
    Mutant("metrics_psi_last_half_field", "coordpf_env/metrics.py",
           '"psi_e_rms_last_half": float(rms(traj.psi_e[half:].ravel())),',
           '"psi_e_rms_last_half": float(rms(traj.y_e[half:].ravel())),',
           "S7 psi_e RMS over the last half read from the y_e record"),
    Mutant("metrics_formation_final_mean", "coordpf_env/metrics.py",
           '"formation_final": float(np.max(e[-1])),', '"formation_final": float(np.mean(e[-1])),',
           "S7 fleet final formation error as the mean, not the max over vehicles"),
)


@dataclass
class Result:
    """Outcome of one run of the test selection."""

    name: str
    status: str  # "killed", "survived", "timeout", "error"
    seconds: float
    detail: str


def tracked_files(root: Path) -> list[str]:
    """Files git knows about: tracked plus untracked-but-not-ignored (new test files)."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=root, check=True, capture_output=True).stdout
    return [p for p in out.decode().split("\0") if p and (root / p).is_file()]


def copy_repo(root: Path, dest: Path) -> None:
    for rel in tracked_files(root):
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / rel, target)


def snippet_count(mutant: Mutant, tree: Path = ROOT) -> int:
    """How often the mutant's original snippet occurs in ``tree`` (must be 1)."""
    return (tree / mutant.file).read_text().count(mutant.original)


def apply(mutant: Mutant, tree: Path) -> None:
    """Apply ``mutant`` in ``tree``; ValueError unless its snippet occurs exactly once."""
    path = tree / mutant.file
    text = path.read_text()
    count = snippet_count(mutant, tree)
    if count != 1:
        raise ValueError(f"mutant {mutant.name}: snippet {mutant.original!r} occurs {count} "
                         f"times in {mutant.file} (need exactly 1); update tools/mutants.py")
    path.write_text(text.replace(mutant.original, mutant.replacement))


def failure_line(output: str) -> str:
    """The first ``FAILED``/``ERROR`` line of pytest's short summary, shortened."""
    for line in output.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            return line.split(" - ")[0][:110]
    return output.strip().splitlines()[-1][:110] if output.strip() else ""


#: pytest processes running now, killed on SIGTERM / Ctrl-C
_LIVE: set[subprocess.Popen[str]] = set()
_LIVE_LOCK = threading.Lock()
_STOPPING = threading.Event()


def run_tests(tree: Path, tests: list[str], timeout: float) -> tuple[int | None, str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree), "MPLBACKEND": "Agg",
           "SDL_VIDEODRIVER": "dummy", "OMP_NUM_THREADS": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
    start = time.perf_counter()
    with subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True) as proc:
        with _LIVE_LOCK:
            _LIVE.add(proc)
        try:
            output, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return None, f"timeout after {timeout:.0f} s", time.perf_counter() - start
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)
    return proc.returncode, output, time.perf_counter() - start


def _stop(signum: int, _frame: object) -> None:
    """Kill the running pytest processes, then leave (temporary copies are removed)."""
    _STOPPING.set()
    with _LIVE_LOCK:
        for proc in _LIVE:
            proc.kill()
    sys.exit(128 + signum)


def run_one(mutant: Mutant | None, tests: list[str], timeout: float) -> Result:
    """Copy the repo, apply ``mutant`` (None: the unmutated baseline), run ``tests``."""
    name = mutant.name if mutant else "(baseline)"
    if _STOPPING.is_set():
        return Result(name, "error", 0.0, "stopped")
    with tempfile.TemporaryDirectory(prefix="coordpf-mutant-") as tmp:
        tree = Path(tmp)
        copy_repo(ROOT, tree)
        if mutant is not None:
            try:
                apply(mutant, tree)
            except ValueError as exc:
                return Result(name, "error", 0.0, str(exc))
        else:  # the copy must import its own packages, or no mutant would matter
            probe = subprocess.run(
                [sys.executable, "-c", "import coordpf_env, baselines; "
                 "print(coordpf_env.__file__); print(baselines.__file__)"],
                cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)},
                capture_output=True, text=True)
            files = probe.stdout.split()
            if probe.returncode != 0 or not all(f.startswith(str(tree)) for f in files):
                return Result(name, "error", 0.0, f"copy imports {files or probe.stderr}")
        rc, output, secs = run_tests(tree, tests, timeout)
    if rc is None:
        return Result(name, "timeout", secs, output)
    if rc == 0:
        return Result(name, "survived", secs, "")
    if rc in (1, 2) and mutant is not None:  # a test failed, or collection (import) did
        return Result(name, "killed", secs, failure_line(output))
    return Result(name, "error", secs, f"pytest exit {rc}: {failure_line(output)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--only", action="append", metavar="NAME",
                    help="run only this mutant (repeatable)")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="mutants run in parallel")
    ap.add_argument("--tests", nargs="+", default=list(DEFAULT_TESTS),
                    help="test selection passed to pytest (default: the maths tests)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per mutant run")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the check that the unmutated copy passes")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    if args.jobs < 1:
        ap.error(f"-j must be >= 1, got {args.jobs}")

    if args.list:
        width = max(len(m.name) for m in MUTANTS)
        for m in MUTANTS:
            found = "ok" if snippet_count(m) == 1 else f"snippet x{snippet_count(m)}"
            print(f"{m.name:<{width}}  {m.file:<28}  {found:<10}  {m.description}")
        print(f"{len(MUTANTS)} mutants")
        return 0

    chosen = list(MUTANTS)
    if args.only:
        known = {m.name for m in MUTANTS}
        unknown = sorted(set(args.only) - known)
        if unknown:
            ap.error(f"unknown mutant(s) {unknown}; see --list")
        chosen = [m for m in MUTANTS if m.name in set(args.only)]
    stale = [f"{m.name} ({m.file}: snippet found {snippet_count(m)} times)" for m in chosen
             if snippet_count(m) != 1]
    if stale:  # refuse before running anything: the code moved, update the snippets
        ap.error("mutant snippet(s) not found exactly once: " + "; ".join(stale))
    missing = [t for t in args.tests if not (ROOT / t.split("::")[0]).exists()]
    if missing:
        ap.error(f"test path(s) not found: {missing}")

    print(f"tests: {' '.join(args.tests)}", flush=True)
    if not args.no_baseline:
        base = run_one(None, args.tests, args.timeout)
        print(f"baseline: {base.status} in {base.seconds:.1f} s {base.detail}", flush=True)
        if base.status != "survived":
            print("the unmutated copy must pass the selection; fix that first", file=sys.stderr)
            return 2

    def job(m: Mutant) -> Result:
        res = run_one(m, args.tests, args.timeout)
        print(f"  {res.status:<8} {res.seconds:6.1f} s  {m.name}", flush=True)
        return res

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(job, chosen))

    width = max(len(m.name) for m in chosen)
    print()
    print(f"{'mutant':<{width}}  {'status':<8}  {'time':>6}  first failing test / description")
    for m, r in zip(chosen, results, strict=True):
        info = r.detail if r.status != "survived" else f"({m.description})"
        print(f"{m.name:<{width}}  {r.status:<8}  {r.seconds:5.1f}s  {info}")
    counts = {s: sum(r.status == s for r in results)
              for s in ("killed", "timeout", "survived", "error")}
    print(f"\n{len(results)} mutants: {counts['killed'] + counts['timeout']} killed "
          f"({counts['timeout']} by timeout), {counts['survived']} survived, "
          f"{counts['error']} errors")
    return 1 if counts["error"] else 0


if __name__ == "__main__":
    sys.exit(main())
