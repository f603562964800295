"""The versioned evaluation suite: scenarios x seeded initial conditions (x operating conditions).

Suite ``v1`` (coordpf 0.2) is every preset of :data:`coordpf_env.scenario.SCENARIOS` plus the harder
scenarios of :data:`HARD_SCENARIOS` (fleets of N = 2, 3, 5 and 8; a tight circle whose
inner follower sits near the S3 regularity limit; large initial errors; vehicles out
of order along the path; tight actuator limits; the racetrack without its clothoids,
a stress case whose curvature jumps at the joins), with :data:`CASES_PER_SCENARIO`
seeded cases each. Every case runs under its scenario's own actuator limits.

Seeds. One recorded master seed (:data:`MASTER_SEED`, stored in every results file)
generates all case seeds through :class:`numpy.random.SeedSequence`: case ``i`` of
scenario ``name`` uses ``SeedSequence(master, spawn_key=(crc32(name), i))``, so a case
does not depend on which other scenarios the suite holds. Every evaluation seed is
mapped into ``[EVAL_SEED_MIN, 2**63)``; training seeds (``coordpf train --seed``, and the
per-world seeds derived from them) must lie below :data:`EVAL_SEED_MIN` =
2**32 (:func:`check_training_seed`), so no evaluation episode starts from a training
episode's draw. PPO is trained on :data:`TRAINING_PRESETS` (preset names, their own
RandomStart distributions, training seeds; :data:`TRAINING_CURRICULUM`); the
evaluation cases also cover scenarios no training run sees.

Scenarios with a :class:`~coordpf_env.scenario.FixedStart` (the paper's) get their
variety from the case seed too: case 0 is the preset's own start, case i > 0 moves
each vehicle by up to :data:`FIXED_JITTER` (position [m], heading [rad]).

Suite ``v2`` (the default, :data:`SUITE_VERSION`) is every case of ``v1``, unchanged,
plus a **conditions axis** (SPEC S8): each scenario of :data:`CONDITION_BASES` under each
condition of :data:`CONDITIONS` (a constant cross current, noisy sensing, actuator lag, a
lossy delayed sigma_1 link, and all of them at once with the current slowly varying),
as the scenario ``<base>@<condition>`` (e.g. ``paper@lossy``) with
:data:`CASES_PER_SCENARIO` cases. The conditions are the ones of the ``paper_*``
presets (:data:`coordpf_env.scenario.PAPER_CURRENT` and its siblings), so
``paper@lossy`` is the ``paper_lossy`` preset under another name. Case ``i`` of
``<base>@<condition>`` uses the seed of case ``i`` of ``<base>``: the same initial
conditions under every condition, so that a condition's effect is a paired comparison
(the conditions' random streams are drawn from that seed's generator after the start).
The ideal cases of the bases form the condition ``none`` of the per-condition
aggregates (:meth:`Suite.by_condition`).

A new case, scenario or generator rule is a new suite version (:data:`SUITE_VERSIONS`):
``v1`` is ``v0`` (coordpf 0.1) with the presets of coordpf 0.2 (the ``paper`` follower
outside the circle as in the paper, the curvature-continuous racetrack, the
``varying_speed`` preset) and the ``racetrack_g1`` stress case; v0's numbers are not
comparable. ``v2`` adds the conditions axis; its ``v1`` cases give ``v1``'s numbers
exactly (``coordpf bench --suite-version v1`` reproduces ``v1`` byte for byte).
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from coordpf_env.conditions import Conditions, Link
from coordpf_env.graphs import Coordination
from coordpf_env.paths import Circle, Line, Sinusoid, racetrack
from coordpf_env.scenario import (
    SCENARIOS,
    FixedStart,
    RandomStart,
    Scenario,
    VehicleLimits,
    config_hash,
)

#: Every suite version this code reproduces, oldest first.
SUITE_VERSIONS: tuple[str, ...] = ("v1", "v2")
#: The latest suite version (the default of ``coordpf bench``).
SUITE_VERSION = SUITE_VERSIONS[-1]
#: The recorded master seed of the suite (v0, v1 and v2).
MASTER_SEED = 20_250_905
CASES_PER_SCENARIO = 20
#: Evaluation seeds are >= this; training seeds must be below it.
EVAL_SEED_MIN = 2**32
#: FixedStart perturbation half-widths for cases i > 0: (position [m], heading [rad]).
FIXED_JITTER = (3.0, 0.5)
#: The PPO training curriculum (entries of ``coordpf train ppo``'s ``curriculum``): the
#: RandomStart presets plus two wide-start variants on other paths than the suite's
#: ``large_error`` and ``out_of_order``. Training seeds are < EVAL_SEED_MIN, so no
#: training episode starts from an evaluation case's draw; the paper preset, the tight
#: circle, N = 8, the N = 2 line and the tight limits are never trained on.
TRAINING_CURRICULUM: tuple[str | dict, ...] = (
    "line", "circle", "sine", "figure_eight", "racetrack", "fleet5", "waypoints",
    {"scenario": "circle", "overrides": {
        "corridor": 40.0,
        "start": {"type": "RandomStart", "sigma0": [0.0, 188.0], "along": [-5.0, 5.0],
                  "cross": [-12.0, 12.0], "heading": [-2.5, 2.5]}}},
    {"scenario": "line", "overrides": {
        "horizon": 100.0, "start": {"type": "RandomStart", "along": [-20.0, 20.0]}}},
)
#: Preset names the curriculum draws from.
TRAINING_PRESETS: tuple[str, ...] = tuple(dict.fromkeys(
    e if isinstance(e, str) else e["scenario"] for e in TRAINING_CURRICULUM))
#: The config overlay of the shipped PPO policy (``coordpf train ppo --config FILE``):
#: the curriculum, 8 worlds per curriculum entry, and PPO settings for a short budget.
TRAINING_CONFIG: dict = {
    "scenario": "line",
    "curriculum": list(TRAINING_CURRICULUM),
    "n_worlds": 8,
    "checkpoint_freq": 0,
    "ppo": {"n_steps": 128, "batch_size": 2048, "n_epochs": 10},
    "eval": {"freq": 250_000, "episodes": 2, "at_start": False},
}
#: The two cases of the v1 CI suite (scenario, case index), a subset of the full suite.
MINI_CASES: tuple[tuple[str, int], ...] = (("circle", 0), ("circle", 1))
#: The CI suite of v2: v1's two cases and one case under every condition at once.
MINI_CASES_V2: tuple[tuple[str, int], ...] = (*MINI_CASES, ("circle@harsh", 0))
SUITES = ("full", "mini", "dynamics", "comm")


def _hard() -> dict[str, Scenario]:
    """The harder scenarios of the suite (built from presets where one fits)."""
    base = SCENARIOS
    out = {
        # SPEC S3 near the limit: inner follower at 1 - d kappa = 1 - 9/12 = 0.25
        # (k_v must stay below 0.25 v1_d), an outer one at -4 m.
        "tight_circle": Scenario(
            name="tight_circle", path=Circle(center=(0.0, 0.0), radius=12.0),
            offsets=(0.0, 9.0, -4.0), k_v=0.2,
            start=RandomStart(sigma0=(0.0, 75.0), cross=(-2.0, 2.0)), horizon=100.0),
        # large cross-track and heading errors (up to 15 m and 2.5 rad)
        "large_error": dataclasses.replace(
            base["sine"], name="large_error",
            start=RandomStart(along=(-5.0, 5.0), cross=(-15.0, 15.0), heading=(-2.5, 2.5)),
            corridor=40.0, horizon=100.0),
        # followers start up to 25 m ahead of or behind their slot: out of order
        "out_of_order": dataclasses.replace(
            base["racetrack"], name="out_of_order",
            start=RandomStart(sigma0=(0.0, 277.0), along=(-25.0, 25.0)), horizon=120.0),
        # N = 8 on a wide stadium
        "fleet8": Scenario(
            name="fleet8", path=racetrack(straight=80.0, radius=40.0),
            offsets=(0.0, 3.0, -3.0, 6.0, -6.0, 9.0, -9.0, 12.0), k_v=0.4,
            start=RandomStart(sigma0=(0.0, 411.0)), horizon=100.0),
        # N = 2 on a straight line (the smallest fleet, no curvature)
        "pair_line": Scenario(
            name="pair_line", path=Line(start=(0.0, 0.0), heading=0.3, length=150.0),
            offsets=(0.0, 6.0), start=RandomStart(cross=(-5.0, 5.0)), horizon=80.0),
        # stress case: curvature jumps at the joins. The racetrack preset as a G1 chain
        # (no clothoids, SPEC S3): v_i^d steps by d_i * 0.04 * v1_d at each join and
        # Delta s and the formation error spike there (~0.13 m, above S7's 0.1 m).
        "racetrack_g1": dataclasses.replace(
            base["racetrack"], name="racetrack_g1",
            path=racetrack(straight=60.0, radius=25.0, transition=0.0)),
        # tight actuator limits: a quarter of the default acceleration and yaw rate
        "tight_limits": dataclasses.replace(
            base["sine"], name="tight_limits", path=Sinusoid(amplitude=5.0, wavelength=100.0),
            limits=VehicleLimits(a_max=0.25, r_max=0.25, v_max=1.8), horizon=100.0),
    }
    return out


#: Harder scenarios of the suite (name -> Scenario); each uses its own limits.
HARD_SCENARIOS: Mapping[str, Scenario] = MappingProxyType(_hard())
#: The presets of suite v1 (coordpf 0.2's presets; later presets are not in v1).
V1_PRESETS: tuple[str, ...] = ("paper", "line", "circle", "sine", "figure_eight", "racetrack",
                               "fleet5", "waypoints", "varying_speed")
#: Every scenario of the full suite v1, presets first.
SUITE_SCENARIOS: Mapping[str, Scenario] = MappingProxyType(
    {**{k: SCENARIOS[k] for k in V1_PRESETS}, **HARD_SCENARIOS})

#: The label of the ideal world (no operating condition) in the per-condition aggregates.
NO_CONDITION = "none"
#: The conditions axis of v2 (label -> S8 conditions), those of the ``paper_<label>``
#: presets: a constant 0.2 m/s current towards +y (across the paths that run along x:
#: sine, fleet5, varying_speed, the racetrack's straights; across every circle
#: somewhere), navigation-grade sensing noise, a 0.5 s actuator lag with a rate limit,
#: sigma_1 every 0.5 s with 0.3 s latency and 30 % bursty loss, and all at once with
#: the current slowly varying (Gauss-Markov).
CONDITIONS: Mapping[str, Conditions] = MappingProxyType({
    label: cond for label in ("current", "noisy", "lag", "lossy", "harsh")
    if (cond := SCENARIOS[f"paper_{label}"].conditions) is not None})
#: The v1 scenarios that get the conditions axis in v2, chosen to span what the
#: conditions act on: the paper's N = 2 scenario (FixedStart), a constant-curvature
#: circle and the G2 racetrack (N = 3, closed paths on which a fixed current turns
#: from cross to along and back), the N = 5 fleet (four followers on lossy links), a
#: time-varying leader speed (the followers' prediction of sigma_1 integrates v_1^d(t))
#: and the sine path (N = 2, curvature of both signs).
CONDITION_BASES: tuple[str, ...] = ("paper", "circle", "racetrack", "fleet5",
                                    "varying_speed", "sine")


def conditioned(base: str, label: str) -> str:
    """The v2 scenario name of suite scenario ``base`` under condition ``label``."""
    return f"{base}@{label}"


def split_name(scenario_name: str) -> tuple[str, str]:
    """(base scenario, condition label) of a suite scenario name (``none`` without ``@``)."""
    base, sep, label = scenario_name.partition("@")
    return base, label if sep else NO_CONDITION


def _conditions_axis() -> dict[str, Scenario]:
    return {conditioned(b, k): dataclasses.replace(SUITE_SCENARIOS[b], name=conditioned(b, k),
                                                   conditions=c)
            for b in CONDITION_BASES for k, c in CONDITIONS.items()}


#: The dynamics axis of v2 (SPEC S9): the vehicle-model presets and the AUV in the
#: paper's cross current. It is a suite of its own (``--suite dynamics``), not rows of
#: ``full``: the kinematic learned policies and ILOS command a unicycle's acceleration
#: and yaw rate and cannot act on force/torque models (their layouts differ too), so
#: holding these cases apart keeps ``full``'s table complete for every policy.
DYNAMICS_PRESETS: tuple[str, ...] = ("paper_dynamic", "paper_auv", "auv_pipeline")


def _dynamics_axis() -> dict[str, Scenario]:
    out = {k: SCENARIOS[k] for k in DYNAMICS_PRESETS}
    name = conditioned("paper_auv", "current")
    out[name] = dataclasses.replace(SCENARIOS["paper_auv"], name=name,
                                    conditions=CONDITIONS["current"])
    return out


#: The communication axis (SPEC S10), a suite of its own (``--suite comm``): topologies
#: x per-edge Bernoulli loss x fleet size, fleet5's sinusoid with the followers 3 m
#: apart on alternating sides (fleet8's spacing), k_v = 0.5, every edge an S8d link of
#: its own (one packet a step). Case i of every topology and loss of a fleet size N
#: starts from the same draw (:func:`pairing_name`: ``comm_n<N>``).
COMM_TOPOLOGIES: tuple[str, ...] = ("star", "chain", "ring")
#: per-edge packet loss probabilities of the comm axis
COMM_LOSSES: tuple[float, ...] = (0.0, 0.3, 0.6)
#: fleet sizes of the comm axis and their horizons [s]: about 6 time constants of the
#: slowest topology's slowest consensus mode, the chain's, (2/pi) k_v lambda_min of its
#: grounded normalised Laplacian (lambda_min = 0.293, 0.0761, 0.0251 for N = 3, 5, 8)
COMM_HORIZONS: Mapping[int, float] = MappingProxyType({3: 120.0, 5: 300.0, 8: 800.0})
COMM_PREFIX = "comm_n"


def comm_name(n: int, topology: str, loss: float) -> str:
    """The comm suite's scenario name: ``comm_n<N>_<topology>_loss<percent>``."""
    return f"{COMM_PREFIX}{n}_{topology}_loss{round(100 * loss):02d}"


def comm_scenario(n: int, topology: str, loss: float) -> Scenario:
    """The comm axis' scenario of fleet size ``n``, ``topology`` and per-edge ``loss``."""
    offsets = tuple(float(3 * ((k + 1) // 2) * (-1) ** (k + 1)) for k in range(n))
    return Scenario(name=comm_name(n, topology, loss),
                    path=Sinusoid(amplitude=6.0, wavelength=100.0), offsets=offsets, k_v=0.5,
                    limits=VehicleLimits(v_max=2.5), start=RandomStart(),
                    horizon=COMM_HORIZONS[n],
                    coordination=Coordination(topology=topology, link=Link(loss=loss)))


def _comm_axis() -> dict[str, Scenario]:
    return {comm_name(n, t, p): comm_scenario(n, t, p)
            for n in COMM_HORIZONS for t in COMM_TOPOLOGIES for p in COMM_LOSSES}


def pairing_name(scenario_name: str) -> str:
    """The name whose case seeds a suite scenario's cases take: a conditioned scenario
    ``<base>@<condition>`` takes its base's, a comm scenario ``comm_n<N>_...`` its fleet
    size's (``comm_n<N>``), every other scenario its own."""
    base = split_name(scenario_name)[0]
    if base.startswith(COMM_PREFIX):
        return base.split("_", 2)[0] + "_" + base.split("_", 2)[1]
    return base


#: The scenarios of the dynamics suite of each version (none in v1).
VERSION_DYNAMICS: Mapping[str, Mapping[str, Scenario]] = MappingProxyType({
    "v1": MappingProxyType({}), "v2": MappingProxyType(_dynamics_axis())})

#: The scenarios of the comm suite of each version (none in v1).
VERSION_COMM: Mapping[str, Mapping[str, Scenario]] = MappingProxyType({
    "v1": MappingProxyType({}), "v2": MappingProxyType(_comm_axis())})

#: Every scenario of the full suite of each version, in suite order.
VERSION_SCENARIOS: Mapping[str, Mapping[str, Scenario]] = MappingProxyType({
    "v1": SUITE_SCENARIOS,
    "v2": MappingProxyType({**SUITE_SCENARIOS, **_conditions_axis()}),
})
#: The mini (CI) suite of each version.
VERSION_MINI: Mapping[str, tuple[tuple[str, int], ...]] = MappingProxyType({
    "v1": MINI_CASES, "v2": MINI_CASES_V2})


def has_condition_axis(version: str) -> bool:
    """Whether suite ``version``'s outputs carry the conditions axis (a ``condition``
    column and per-condition aggregates): every version after v1."""
    return version != "v1"


@dataclass(frozen=True)
class Case:
    """One evaluation case: a scenario and the seed of its initial conditions.

    Attributes:
        scenario_name: the suite scenario it belongs to (table row group).
        index: case number within the scenario.
        seed: seed of the episode's ``np.random.Generator`` (>= EVAL_SEED_MIN for an
            evaluation case, below it for a tuning case, :func:`training_case`).
        scenario: the scenario run; it differs from the suite scenario only in
            ``start`` (a jittered FixedStart), so all cases of a scenario share the
            dynamics and can be simulated as one batch.
    """

    scenario_name: str
    index: int
    seed: int
    scenario: Scenario

    @property
    def case_id(self) -> str:
        return f"{self.scenario_name}/{self.index:02d}"

    @property
    def condition(self) -> str:
        """The case's operating-condition label (:data:`NO_CONDITION` in the ideal world)."""
        return split_name(self.scenario_name)[1]


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of cases and the scenarios they come from."""

    name: str
    version: str
    master_seed: int
    scenarios: Mapping[str, Scenario]
    cases: tuple[Case, ...]

    def by_scenario(self) -> dict[str, tuple[Case, ...]]:
        """Cases grouped per scenario, in suite order."""
        out: dict[str, list[Case]] = {}
        for c in self.cases:
            out.setdefault(c.scenario_name, []).append(c)
        return {k: tuple(v) for k, v in out.items()}

    def config_hashes(self) -> dict[str, str]:
        """:func:`~coordpf_env.scenario.config_hash` of every scenario."""
        return {k: config_hash(s) for k, s in self.scenarios.items()}

    def by_condition(self) -> dict[str, tuple[Case, ...]]:
        """The cases of the conditions axis grouped per condition label, ``none`` (the
        ideal cases of the bases that appear under some condition) first; empty for a
        suite without the axis. Every group covers the same base scenarios when the
        suite is whole, so the groups compare like with like."""
        bases = {split_name(c.scenario_name)[0] for c in self.cases
                 if c.condition != NO_CONDITION}
        out: dict[str, list[Case]] = {}
        if not bases:
            return {}
        for c in self.cases:
            if split_name(c.scenario_name)[0] in bases:
                out.setdefault(c.condition, []).append(c)
        order = [NO_CONDITION, *CONDITIONS]
        return {k: tuple(out[k]) for k in sorted(out, key=order.index)}


def _check_int(name: str, value: object, low: int = 0) -> int:
    if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def case_seed(master_seed: int, scenario_name: str, index: int) -> int:
    """The evaluation seed of case ``index`` of ``scenario_name`` (see module docstring)."""
    _check_int("master_seed", master_seed)
    _check_int("index", index)
    ss = np.random.SeedSequence(master_seed, spawn_key=(zlib.crc32(scenario_name.encode()), index))
    hi, lo = (int(w) for w in ss.generate_state(2, np.uint32))
    return EVAL_SEED_MIN + (((hi << 32) | lo) % (2**63 - EVAL_SEED_MIN))


def check_training_seed(seed: int) -> int:
    """Raise ValueError unless ``seed`` is a valid training seed (0 <= seed < EVAL_SEED_MIN)."""
    s = _check_int("training seed", seed)
    if s >= EVAL_SEED_MIN:
        raise ValueError(f"training seed must be < {EVAL_SEED_MIN} (2**32; larger seeds are "
                         f"reserved for evaluation cases), got {seed!r}")
    return s


def _jittered_start(start: FixedStart, seed: int) -> FixedStart:
    """A FixedStart moved by up to FIXED_JITTER, drawn from its own generator."""
    rng = np.random.default_rng(seed)
    n = len(start.positions)
    dpos = rng.uniform(-FIXED_JITTER[0], FIXED_JITTER[0], size=(n, 2))
    dpsi = rng.uniform(-FIXED_JITTER[1], FIXED_JITTER[1], size=n)
    return FixedStart(
        positions=tuple((float(p[0] + d[0]), float(p[1] + d[1]))
                        for p, d in zip(start.positions, dpos, strict=True)),
        headings=tuple(float(h + d) for h, d in zip(start.headings, dpsi, strict=True)),
        speeds=start.speeds)


def make_case(scenario_name: str, scenario: Scenario, index: int,
              master_seed: int = MASTER_SEED) -> Case:
    """Case ``index`` of a scenario: its seed and, for a FixedStart, its jittered start.

    A conditioned scenario ``<base>@<condition>`` takes the seed of its base's case
    (the same initial conditions under every condition).
    """
    seed = case_seed(master_seed, pairing_name(scenario_name), index)
    run = scenario
    if isinstance(scenario.start, FixedStart) and index > 0:
        run = dataclasses.replace(scenario, start=_jittered_start(scenario.start, seed))
    return Case(scenario_name, index, seed, run)


def build_suite(name: str = "full", master_seed: int = MASTER_SEED,
                cases_per_scenario: int = CASES_PER_SCENARIO,
                scenarios: tuple[str, ...] | None = None,
                version: str = SUITE_VERSION) -> Suite:
    """The ``full``, ``mini``, ``dynamics`` or ``comm`` suite of ``version``.

    Args:
        name: ``"full"`` (every scenario of :data:`VERSION_SCENARIOS` ``[version]``),
            ``"mini"`` (the cases of :data:`VERSION_MINI` ``[version]``, a subset of the
            full suite) or ``"dynamics"`` (every scenario of :data:`VERSION_DYNAMICS`
            ``[version]``, from v2) or ``"comm"`` (every scenario of
            :data:`VERSION_COMM` ``[version]``, from v2).
        master_seed: the seed every case seed derives from.
        cases_per_scenario: cases per scenario of the full suite (fewer only for
            quick looks; the published numbers use the default).
        scenarios: restrict the suite to these scenario names.
        version: one of :data:`SUITE_VERSIONS` (default the latest).
    """
    if name not in SUITES:
        raise ValueError(f"suite must be one of {SUITES}, got {name!r}")
    if version not in SUITE_VERSIONS:
        raise ValueError(f"suite version must be one of {SUITE_VERSIONS}, got {version!r}")
    _check_int("master_seed", master_seed)
    _check_int("cases_per_scenario", cases_per_scenario, 1)
    table = {"dynamics": VERSION_DYNAMICS, "comm": VERSION_COMM}.get(
        name, VERSION_SCENARIOS)[version]
    if name in ("dynamics", "comm") and not table:
        raise ValueError(f"suite version {version!r} has no {name} suite (from v2 on)")
    if scenarios is not None:
        unknown = sorted(set(scenarios) - set(table))
        if unknown:
            raise ValueError(f"unknown suite {version} scenario(s) {unknown}; allowed: "
                             f"{sorted(table)}")
    if name == "mini":
        picks = [(s, i) for s, i in VERSION_MINI[version] if scenarios is None or s in scenarios]
    else:
        names = [s for s in table if scenarios is None or s in scenarios]
        picks = [(s, i) for s in names for i in range(cases_per_scenario)]
    cases = tuple(make_case(s, table[s], i, master_seed) for s, i in picks)
    used = {c.scenario_name: table[c.scenario_name] for c in cases}
    return Suite(name, version, master_seed, MappingProxyType(used), cases)


#: The master seed of the tuning cases (:func:`training_case`).
TUNING_SEED = 20_251_021


def training_case(scenario_name: str, scenario: Scenario, index: int,
                  master_seed: int = TUNING_SEED) -> Case:
    """Training case ``index`` of a scenario, for tuning gains (``coordpf tune``).

    Built by the rule of :func:`make_case` (a conditioned scenario takes its base's
    seeds; a FixedStart is jittered from case 1 on), but its seed is a training seed,
    below :data:`EVAL_SEED_MIN`, so no tuning episode starts from a benchmark case's
    draw: ``SeedSequence(master, spawn_key=(crc32(base), index))`` reduced modulo
    ``EVAL_SEED_MIN``.
    """
    _check_int("master_seed", master_seed)
    _check_int("index", index)
    ss = np.random.SeedSequence(master_seed,
                                spawn_key=(zlib.crc32(pairing_name(scenario_name).encode()),
                                           index))
    seed = check_training_seed(int(ss.generate_state(1, np.uint64)[0]) % EVAL_SEED_MIN)
    run = scenario
    if isinstance(scenario.start, FixedStart) and index > 0:
        run = dataclasses.replace(scenario, start=_jittered_start(scenario.start, seed))
    return Case(scenario_name, index, seed, run)


def horizon_of(case: Case) -> float:
    """The case's horizon [s] (the censoring value of an infinite convergence time)."""
    return float(case.scenario.horizon)


__all__ = [
    "CASES_PER_SCENARIO", "COMM_HORIZONS", "COMM_LOSSES", "COMM_TOPOLOGIES", "CONDITIONS",
    "CONDITION_BASES", "Case", "DYNAMICS_PRESETS", "EVAL_SEED_MIN", "VERSION_DYNAMICS",
    "FIXED_JITTER", "HARD_SCENARIOS", "MASTER_SEED", "MINI_CASES", "MINI_CASES_V2",
    "NO_CONDITION", "SUITES", "SUITE_SCENARIOS", "SUITE_VERSION", "SUITE_VERSIONS", "Suite",
    "TRAINING_CONFIG", "TRAINING_CURRICULUM", "TRAINING_PRESETS", "TUNING_SEED", "VERSION_MINI",
    "VERSION_COMM", "VERSION_SCENARIOS", "build_suite", "case_seed", "check_training_seed",
    "comm_name", "comm_scenario", "conditioned", "has_condition_axis", "horizon_of",
    "make_case", "pairing_name", "split_name", "training_case",
]


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.cases [--training-config FILE]``: list the suite, or write
    :data:`TRAINING_CONFIG` as JSON for ``coordpf train ppo --config FILE``."""
    import argparse
    import json
    import sys

    p = argparse.ArgumentParser(prog="python -m benchmarks.cases", description=main.__doc__)
    p.add_argument("--training-config", default=None, metavar="FILE")
    p.add_argument("--suite-version", choices=SUITE_VERSIONS, default=SUITE_VERSION)
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    if a.training_config:
        with open(a.training_config, "w") as fh:
            json.dump(TRAINING_CONFIG, fh, indent=1)
        print(f"wrote {a.training_config}")
        return 0
    suite = build_suite(version=a.suite_version)
    for name, cases in suite.by_scenario().items():
        sc = suite.scenarios[name]
        print(f"{name:22s} N={sc.n_vehicles} cases={len(cases)} config={config_hash(sc)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
