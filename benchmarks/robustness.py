"""The reference controllers under each operating condition (SPEC S8), as figures.

    python -m benchmarks.robustness --out docs/figures [--scenario paper] [--policy SPEC ...]
        [--cases 20] [--workers K] [--loss 0,0.1,...] [--latency 0,0.3,1] [--current 0,...]
        [--noise 0,...] [--sweeps link,current,noise] [--horizon H] [--n-boot B]

Three sweeps of one suite scenario (default ``paper``, SPEC S6), each point the same
:data:`~benchmarks.cases.CASES_PER_SCENARIO` seeded cases as the suite's (the same
initial conditions at every point, so the curves are paired), every controller on every
point:

- ``link``: the sigma_1 link (S8d) of :data:`~coordpf_env.scenario.PAPER_LINK` (a packet
  every 0.5 s, bursty Gilbert-Elliott losses of mean burst 3 packets, or the shortest
  burst the loss rate allows, loss / (1 - loss), above 75 %) at loss rates ``--loss``,
  one panel per latency ``--latency``;
- ``current``: a constant current towards +y (across the vehicles' initial heading, as
  :data:`~coordpf_env.scenario.PAPER_CURRENT`) of speed ``--current`` x v_1^d;
- ``noise``: the sensing noise (S8b) :data:`~coordpf_env.scenario.PAPER_SENSING` scaled
  by ``--noise`` (0: exact measurements).

The score is S7's formation error of the fleet, RMS over the episode's second half
(``formation_rms_last_half``: the error the condition leaves once the initial transient
is over). Each point is the mean over cases with its 95% percentile-bootstrap band
(:func:`benchmarks.stats.bootstrap_mean`, cases resampled; the same resamples for every
controller at a point). A point's cases are simulated as the worlds of one
:func:`coordpf_env.episode.run_episodes` call (one job of :mod:`benchmarks.suite`), and
the jobs run in a process pool.

Outputs in ``--out``: ``robustness_<sweep>.png``, ``robustness.csv`` (one row per sweep,
latency, value and controller: mean, band, cases) and ``robustness.json`` (the same,
every per-case score, seeds, the scenario's config hash, versions, wall time).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import sys
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from agents.policies import NAMED
from benchmarks import stats
from benchmarks.cases import (
    CASES_PER_SCENARIO,
    MASTER_SEED,
    VERSION_SCENARIOS,
    Case,
    make_case,
)
from benchmarks.suite import Job, check_spec, run_jobs, software_versions
from benchmarks.suite import positive_int as _positive_int
from coordpf_env.commandline import CommandParser, check_output_dir, require, run_command
from coordpf_env.conditions import Conditions, ConstantCurrent, Link, Sensing
from coordpf_env.scenario import PAPER_CURRENT, PAPER_LINK, PAPER_SENSING, Scenario, config_hash
from coordpf_env.speed import ConstantSpeed, as_profile

#: the score of every point (S7), drawn in the figures
METRIC = "formation_rms_last_half"
METRIC_LABEL = "formation error RMS, 2nd half of the episode [m]"
#: also written to the CSV/JSON: the whole episode's RMS (dominated by the initial transient)
WHOLE = "formation_rms"
WHOLE_LABEL = "formation error RMS, whole episode [m]"
#: the controllers drawn by default: the paper's law, its gamma = 0.1 variant, and the
#: current-compensating ILOS baseline where this checkout has it
DEFAULT_POLICIES: tuple[str, ...] = ("lyapunov", "lyapunov:gamma=0.1",
                                     *(("ilos",) if "ilos" in NAMED else ()))
SWEEPS = ("link", "current", "noise")
DEFAULT_LOSS = tuple(round(0.1 * k, 1) for k in range(10))  # 0 .. 90 %
DEFAULT_LATENCY = (0.0, PAPER_LINK.latency, 1.0)
DEFAULT_CURRENT = tuple(round(0.05 * k, 2) for k in range(11))  # 0 .. 0.5 v_1^d
DEFAULT_NOISE = tuple(0.25 * k for k in range(13))  # 0 .. 3 x PAPER_SENSING
#: mean burst length of the link's losses [packets] (where the loss rate allows it)
BURST = PAPER_LINK.burst if PAPER_LINK.burst is not None else 3.0


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its sweep, panel (latency [s], link only) and x value."""

    sweep: str
    x: float
    latency: float | None = None

    @property
    def name(self) -> str:
        lat = "" if self.latency is None else f",latency={self.latency:g}"
        return f"{self.sweep}={self.x:g}{lat}"


def reference_speed(scenario: Scenario) -> float:
    """v_1^d [m/s] of a scenario with a constant leader speed (the current's unit)."""
    profile = as_profile(scenario.v1_d)
    if not isinstance(profile, ConstantSpeed):
        raise ValueError(f"--scenario {scenario.name!r}: the current sweep needs a constant "
                         f"leader speed v1_d, got {scenario.v1_d!r}")
    return float(profile.speed)


def link_for(loss: float, latency: float) -> Link:
    """PAPER_LINK at ``loss`` and ``latency``; bursts of BURST packets, or loss/(1-loss)."""
    burst = max(BURST, loss / (1.0 - loss)) if loss < 1.0 else BURST
    return dataclasses.replace(PAPER_LINK, loss=loss, latency=latency, burst=burst)


def conditions_for(point: Point, scenario: Scenario) -> Conditions:
    """The S8 conditions of a point (each sweep varies one condition, the others off)."""
    if point.sweep == "link":
        assert point.latency is not None
        return Conditions(link=link_for(point.x, point.latency))
    if point.sweep == "current":
        speed = point.x * reference_speed(scenario)
        return Conditions(current=ConstantCurrent(speed=speed, direction=PAPER_CURRENT.direction))
    s = PAPER_SENSING
    return Conditions(sensing=Sensing(position_std=point.x * s.position_std,
                                      heading_std=point.x * s.heading_std,
                                      speed_std=point.x * s.speed_std))


def grid(sweeps: Sequence[str], loss: Sequence[float], latency: Sequence[float],
         current: Sequence[float], noise: Sequence[float]) -> list[Point]:
    """Every point of the chosen sweeps, in figure order."""
    out: list[Point] = []
    for sweep in sweeps:
        if sweep == "link":
            out += [Point("link", p, lat) for lat in latency for p in loss]
        elif sweep == "current":
            out += [Point("current", c) for c in current]
        else:
            out += [Point("noise", k) for k in noise]
    return out


def point_cases(base: str, scenario: Scenario, point: Point,
                cases: int) -> tuple[Scenario, tuple[Case, ...]]:
    """The point's scenario ``<base>@<point>`` and its cases: the suite's cases of
    ``base`` (same seeds, same starts) under the point's conditions."""
    sc = dataclasses.replace(scenario, name=f"{base}@{point.name}",
                             conditions=conditions_for(point, scenario))
    return sc, tuple(make_case(sc.name, sc, i) for i in range(cases))


# --------------------------------------------------------------------------- run
@dataclass
class RobustnessConfig:
    """Parsed options of ``python -m benchmarks.robustness``."""

    out: FsPath
    scenario: str = "paper"
    policies: tuple[str, ...] = DEFAULT_POLICIES
    cases: int = CASES_PER_SCENARIO
    workers: int = 1
    sweeps: tuple[str, ...] = SWEEPS
    loss: tuple[float, ...] = DEFAULT_LOSS
    latency: tuple[float, ...] = DEFAULT_LATENCY
    current: tuple[float, ...] = DEFAULT_CURRENT
    noise: tuple[float, ...] = DEFAULT_NOISE
    horizon: float | None = None
    n_boot: int = stats.N_BOOT
    figures: bool = True
    replot: bool = False


def base_scenario(cfg: RobustnessConfig) -> Scenario:
    """The swept suite scenario (with the ``--horizon`` override)."""
    sc = VERSION_SCENARIOS["v1"][cfg.scenario]
    return sc if cfg.horizon is None else dataclasses.replace(sc, horizon=cfg.horizon)


def _boot_seed(point: Point) -> int:
    """One bootstrap seed per point: every controller resamples the same cases."""
    key = [MASTER_SEED, zlib.crc32(point.name.encode())]
    return int(np.random.SeedSequence(key).generate_state(1)[0])


def run(cfg: RobustnessConfig, progress: bool = True) -> dict[str, Any]:
    """Simulate every (point, controller) and summarise; returns the JSON document."""
    t0 = time.perf_counter()
    base = base_scenario(cfg)
    points = grid(cfg.sweeps, cfg.loss, cfg.latency, cfg.current, cfg.noise)
    per_point = {p: point_cases(cfg.scenario, base, p, cfg.cases) for p in points}
    jobs = [Job(spec, 0, spec, sc, cases) for sc, cases in per_point.values()
            for spec in cfg.policies]
    results = run_jobs(jobs, cfg.workers, progress)
    scores: dict[tuple[str, str], list[float]] = {}
    whole: dict[tuple[str, str], list[float]] = {}
    for r in results:
        scores.setdefault((r.scenario_name, r.label), []).append(float(r.metrics[METRIC]))
        whole.setdefault((r.scenario_name, r.label), []).append(float(r.metrics[WHOLE]))
    ended: dict[tuple[str, str], int] = {}
    for r in results:
        ended[(r.scenario_name, r.label)] = ended.get((r.scenario_name, r.label), 0) + r.terminated
    rows = []
    for p, (sc, _) in per_point.items():
        for spec in cfg.policies:
            vals = scores[(sc.name, spec)]
            est = stats.bootstrap_mean(vals, cfg.n_boot, seed=_boot_seed(p))
            alt = stats.bootstrap_mean(whole[(sc.name, spec)], cfg.n_boot, seed=_boot_seed(p))
            rows.append({"sweep": p.sweep, "latency": p.latency, "x": p.x, "policy": spec,
                         "mean": est.value, "lo": est.low, "hi": est.high, "cases": len(vals),
                         "terminated": ended[(sc.name, spec)], "scores": vals,
                         "whole_mean": alt.value, "whole_lo": alt.low, "whole_hi": alt.high,
                         "whole_scores": whole[(sc.name, spec)]})
    return {
        "metric": METRIC, "metric_label": METRIC_LABEL, "scenario": cfg.scenario,
        "config_hash": config_hash(base), "horizon": base.horizon,
        "v1_d": reference_speed(base) if "current" in cfg.sweeps else None,
        "cases": cfg.cases, "seeds": [c.seed for c in next(iter(per_point.values()))[1]],
        "policies": list(cfg.policies), "n_boot": cfg.n_boot, "confidence": stats.CONFIDENCE,
        "link": {"period": PAPER_LINK.period, "burst": BURST},
        "current_direction": PAPER_CURRENT.direction,
        "sensing_unit": dataclasses.asdict(PAPER_SENSING),
        "rows": rows, "software": software_versions(),
        "run": {"wall_s": round(time.perf_counter() - t0, 1), "workers": cfg.workers,
                "argv": list(sys.argv[1:])},
    }


# --------------------------------------------------------------------------- outputs
def write_csv(path: FsPath, doc: dict[str, Any]) -> None:
    """One row per (sweep, latency, x, controller): mean and 95% band of the score (and of
    the whole episode's formation RMS)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["sweep", "latency_s", "x", "x_unit", "policy", f"{METRIC}_mean", "ci_lo",
                "ci_hi", f"{WHOLE}_mean", f"{WHOLE}_ci_lo", f"{WHOLE}_ci_hi", "cases",
                "terminated"])
    units = {"link": "loss rate", "current": "fraction of v1_d",
             "noise": "x PAPER_SENSING"}
    for r in doc["rows"]:
        w.writerow([r["sweep"], "" if r["latency"] is None else repr(r["latency"]),
                    repr(r["x"]), units[r["sweep"]], r["policy"], repr(r["mean"]),
                    repr(r["lo"]), repr(r["hi"]), repr(r["whole_mean"]), repr(r["whole_lo"]),
                    repr(r["whole_hi"]), r["cases"], r["terminated"]])
    path.write_text(buf.getvalue())


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot(out: FsPath, doc: dict[str, Any]) -> list[FsPath]:
    """``robustness_<sweep>.png``: the score against the swept quantity, one curve per
    controller with its 95% bootstrap band; the link sweep has one panel per latency
    and a second row with the whole episode's RMS."""
    plt = _plt()
    files = []
    rows = doc["rows"]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    cases = doc["cases"]
    sens = doc["sensing_unit"]
    xlabels = {
        "link": "packet loss rate [%]",
        "current": f"cross-current speed [m/s] (v_1^d = {doc['v1_d']} m/s)"
        if doc["v1_d"] else "cross-current speed",
        "noise": (f"sensing noise scale [x]: 1 = 1 sigma of position {sens['position_std']:g} m,"
                  f"\nheading {sens['heading_std']:g} rad, speed {sens['speed_std']:g} m/s"),
    }
    titles = {
        "link": (f"sigma_1 link: a packet every {doc['link']['period']:g} s, bursty losses "
                 f"(mean burst {doc['link']['burst']:g} packets or longer)"),
        "current": "constant current across the initial heading (towards +y)",
        "noise": "Gaussian sensing noise on position, heading and speed",
    }
    for sweep in dict.fromkeys(r["sweep"] for r in rows):
        mine = [r for r in rows if r["sweep"] == sweep]
        panels = list(dict.fromkeys(r["latency"] for r in mine))
        # the link leaves micrometres once converged (the followers' prediction of sigma_1
        # is exact while the leader runs at v_1^d): a log axis, and the whole episode too
        scores = [("", METRIC_LABEL)] + ([("whole_", WHOLE_LABEL)] if sweep == "link" else [])
        fig, axes = plt.subplots(len(scores), len(panels),
                                 figsize=(max(6.0, 4.2 * len(panels) + 0.8),
                                          3.3 * len(scores) + 0.8),
                                 squeeze=False, sharey="row", layout="constrained")
        for row, (key, ylabel) in enumerate(scores):
            for ax, lat in zip(axes[row], panels, strict=True):
                for i, spec in enumerate(doc["policies"]):
                    pts = sorted((r for r in mine if r["latency"] == lat
                                  and r["policy"] == spec), key=lambda r: r["x"])
                    x = np.array([r["x"] for r in pts])
                    if sweep == "link":
                        x = 100.0 * x
                    elif sweep == "current" and doc["v1_d"]:
                        x = x * doc["v1_d"]
                    col = colors[i % len(colors)]
                    ax.plot(x, [r[key + "mean"] for r in pts], "o-", ms=3, lw=1.4, color=col,
                            label=spec if row == 0 and lat == panels[0] else None)
                    ax.fill_between(x, [r[key + "lo"] for r in pts],
                                    [r[key + "hi"] for r in pts], color=col, alpha=0.2, lw=0)
                ax.set_xlabel(xlabels[sweep], fontsize=8)
                ax.grid(alpha=0.3)
                ax.tick_params(labelsize=8)
                if sweep == "link" and row == 0:
                    ax.set_yscale("log")
                else:
                    ax.set_ylim(bottom=0.0)
                if lat is not None:
                    ax.set_title(f"latency {lat:g} s", fontsize=9)
            axes[row, 0].set_ylabel(ylabel + (" (log axis)" if sweep == "link" and row == 0
                                              else ""), fontsize=8)
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8)
        fig.suptitle(f"{doc['scenario']}: {titles[sweep]}\nmean over {cases} cases, 95% "
                     "bootstrap band", fontsize=9)
        f = out / f"robustness_{sweep}.png"
        fig.savefig(f, dpi=100)
        plt.close(fig)
        files.append(f)
    return files


# --------------------------------------------------------------------------- CLI
def _floats(name: str, lo: float, hi: float, hi_open: bool = False) -> Any:
    """argparse type: comma-separated numbers in [lo, hi] (or [lo, hi))."""
    def conv(text: str) -> tuple[float, ...]:
        try:
            vals = tuple(float(v) for v in text.split(",") if v.strip())
        except ValueError:
            vals = ()
        bad = [v for v in vals if not (math.isfinite(v) and lo <= v
                                       and (v < hi if hi_open else v <= hi))]
        if not vals or bad:
            end = ")" if hi_open else "]"
            raise argparse.ArgumentTypeError(f"{name} must be comma-separated numbers in "
                                             f"[{lo:g}, {hi:g}{end}, got {text!r}")
        return vals
    return conv


def _sweeps(text: str) -> tuple[str, ...]:
    vals = tuple(v.strip() for v in text.split(",") if v.strip())
    bad = [v for v in vals if v not in SWEEPS]
    if not vals or bad:
        raise argparse.ArgumentTypeError(f"--sweeps must be comma-separated names of {SWEEPS}, "
                                         f"got {text!r}")
    return tuple(dict.fromkeys(vals))


def build_parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="python -m benchmarks.robustness",
                      description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=FsPath, required=True, help="folder of the PNG/CSV/JSON files")
    p.add_argument("--scenario", default="paper",
                   help="suite scenario to sweep (default paper, SPEC S6)")
    p.add_argument("--policy", action="append", default=[], metavar="SPEC",
                   help=f"controller spec (repeatable; default {', '.join(DEFAULT_POLICIES)})")
    p.add_argument("--cases", type=_positive_int("--cases"), default=CASES_PER_SCENARIO,
                   help=f"seeded cases per point (default {CASES_PER_SCENARIO})")
    p.add_argument("--workers", type=_positive_int("--workers"), default=1)
    p.add_argument("--sweeps", type=_sweeps, default=SWEEPS, help="link,current,noise")
    p.add_argument("--loss", type=_floats("--loss", 0.0, 0.99), default=DEFAULT_LOSS,
                   help="packet loss rates (default 0,0.1,...,0.9)")
    p.add_argument("--latency", type=_floats("--latency", 0.0, 60.0), default=DEFAULT_LATENCY,
                   help="link latencies [s] (default 0,0.3,1)")
    p.add_argument("--current", type=_floats("--current", 0.0, 2.0), default=DEFAULT_CURRENT,
                   help="current speeds as fractions of v_1^d (default 0,0.05,...,0.5)")
    p.add_argument("--noise", type=_floats("--noise", 0.0, 10.0), default=DEFAULT_NOISE,
                   help="scales of PAPER_SENSING (default 0,0.25,...,3)")
    p.add_argument("--horizon", type=_floats("--horizon", 0.0, 1e4), default=None,
                   help="episode horizon [s] (default the scenario's; for quick looks)")
    p.add_argument("--n-boot", type=_positive_int("--n-boot"), default=stats.N_BOOT)
    p.add_argument("--no-figures", action="store_true", help="CSV and JSON only")
    p.add_argument("--replot", action="store_true",
                   help="only redraw the figures from OUT/robustness.json (no simulation)")
    p.add_argument("--no-progress", action="store_true")
    return p


def parse_args(argv: Sequence[str]) -> tuple[RobustnessConfig, bool]:
    """Command line -> (config, progress); every input checked before any work."""
    parser = build_parser()
    a = parser.parse_args(list(argv))
    if a.replot:
        if not (a.out / "robustness.json").is_file():
            parser.error(f"--replot: no robustness.json in {str(a.out)!r}")
        return RobustnessConfig(a.out, replot=True), False
    policies = tuple(a.policy) or DEFAULT_POLICIES
    horizon = None if a.horizon is None else a.horizon[0]
    cfg = RobustnessConfig(a.out, a.scenario, policies, a.cases, a.workers, a.sweeps, a.loss,
                           a.latency, a.current, a.noise, horizon, a.n_boot, not a.no_figures)
    try:
        check_output_dir(a.out)
        if cfg.figures:
            require(("matplotlib",), "the figures (or pass --no-figures)")
        if a.scenario not in VERSION_SCENARIOS["v1"]:
            raise ValueError(f"--scenario must be one of {sorted(VERSION_SCENARIOS['v1'])}, "
                             f"got {a.scenario!r}")
        if horizon is not None and horizon <= 0.0:
            raise ValueError(f"--horizon must be > 0 s, got {horizon!r}")
        if len(set(policies)) != len(policies):
            raise ValueError(f"--policy specs must be unique, got {list(policies)}")
        base = base_scenario(cfg)
        for p in grid(cfg.sweeps, cfg.loss, cfg.latency, cfg.current, cfg.noise):
            point_cases(cfg.scenario, base, p, 1)  # every condition validates here
        for spec in policies:
            check_spec(spec)
    except ValueError as exc:
        if a.debug:
            raise
        parser.error(str(exc).splitlines()[0])
    return cfg, not a.no_progress


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.robustness`` entry point."""
    args = list(sys.argv[1:] if argv is None else argv)
    cfg, progress = parse_args(args)

    def body() -> int:
        if cfg.replot:
            doc = json.loads((cfg.out / "robustness.json").read_text())
            require(("matplotlib",), "the figures")
            print(f"robustness: redrew {', '.join(f.name for f in plot(cfg.out, doc))}")
            return 0
        doc = run(cfg, progress)
        cfg.out.mkdir(parents=True, exist_ok=True)
        write_csv(cfg.out / "robustness.csv", doc)
        figures = plot(cfg.out, doc) if cfg.figures else []
        doc["figures"] = [f.name for f in figures]
        (cfg.out / "robustness.json").write_text(json.dumps(doc, indent=1) + "\n")
        print(f"robustness: {len(doc['rows'])} points x controllers, {cfg.cases} cases each, "
              f"in {doc['run']['wall_s']:.1f} s ({cfg.workers} workers) -> {cfg.out}")
        return 0

    return run_command("python -m benchmarks.robustness", body, "--debug" in args)


if __name__ == "__main__":
    sys.exit(main())
