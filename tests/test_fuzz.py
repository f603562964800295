"""Runs the fuzz catalogue (tests/fuzz_catalogue.py): no input may end ``bad``.

Every bad or borderline configuration must either raise a clear ValueError at
construction (naming the field and showing the value) or be accepted and roll out
finite, in-space and fast; the same for actions and resets through every view.
"""

from __future__ import annotations

import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import fuzz_catalogue as fc  # noqa: E402


def _run(cases: list[fc.Case]) -> tuple[collections.Counter[str], list[str]]:
    counts: collections.Counter[str] = collections.Counter()
    bad = []
    for case in cases:
        outcome, detail = fc.classify(case)
        counts[outcome] += 1
        if outcome == fc.BAD:
            bad.append(f"{case.label}: {detail}")
    return counts, bad


def _report(what: str, cases: list[fc.Case], counts: collections.Counter[str]) -> None:
    print(f"\nfuzz {what}: tried {len(cases)} / {fc.CLEAR} {counts[fc.CLEAR]} / "
          f"{fc.FINE} {counts[fc.FINE]} / {fc.BAD} {counts[fc.BAD]}")


#: the SB3 VecEnv view is covered where stable-baselines3 is installed ([rl] extra)
SB3 = ("CoordPFVecEnv",) if fc.HAS_SB3 else ()
OWNERS = ("Scenario.", "VehicleLimits.", "FixedStart.", "RandomStart.", "RewardWeights.",
          "Line.", "Circle.", "Sinusoid.", "Lemniscate.", "WaypointSpline.", "Composite.",
          "racetrack.", "LyapunovGains.", "CoordPFParallelEnv(", "FleetEnv(",
          "SingleVehicleEnv(", "FleetVectorEnv(", *(f"{n}(" for n in SB3), "load_policy")
VIEWS = ("ParallelEnv.", "FleetEnv.", "SingleVehicleEnv.", "FleetVectorEnv.",
         *(f"{n}." for n in SB3))


def test_fuzz_constructors() -> None:
    cases = fc.config_cases()
    assert len(cases) >= 300
    assert all(any(c.label.startswith(o) for c in cases) for o in OWNERS)
    counts, bad = _run(cases)
    _report("constructors", cases, counts)
    assert not bad, "\n".join(bad)
    assert counts[fc.CLEAR] > 0 and counts[fc.FINE] > 0  # both kinds are exercised


def test_fuzz_actions_and_resets() -> None:
    cases = fc.interaction_cases()
    assert len(cases) >= 100
    for view in VIEWS:
        assert any(c.label.startswith(view + "step") for c in cases)
        assert any(c.label.startswith(view + "reset") for c in cases)
    counts, bad = _run(cases)
    _report("actions and resets", cases, counts)
    assert not bad, "\n".join(bad)
    assert counts[fc.CLEAR] > 0 and counts[fc.FINE] > 0


def test_classifier_flags_what_it_should() -> None:
    """The catalogue's judge itself: unclear messages, other exceptions, NaN outputs."""
    def raises(exc: Exception) -> fc.Case:
        def run() -> None:
            raise exc
        return fc.Case("probe", run, ("Owner.x",), fc.markers(3.5))

    assert fc.classify(raises(ValueError("Owner.x = 3.5: must be < 1")))[0] == fc.CLEAR
    assert fc.classify(raises(ValueError("must be < 1")))[0] == fc.BAD  # field not named
    assert fc.classify(raises(ValueError("Owner.x must be < 1")))[0] == fc.BAD  # no value
    assert fc.classify(raises(TypeError("Owner.x = 3.5")))[0] == fc.BAD
    assert fc.classify(raises(OverflowError("x")))[0] == fc.BAD
    nan_out = fc.Case("nan", lambda: fc._finite(float("nan"), "reward"), (), ())
    assert fc.classify(nan_out)[0] == fc.BAD
    assert fc.classify(fc.Case("fine", lambda: None, (), ()))[0] == fc.FINE
