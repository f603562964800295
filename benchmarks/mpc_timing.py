"""Solve times of the NMPC policy (:mod:`baselines.mpc`), per vehicle and per control period.

    python -m benchmarks.mpc_timing --scenario paper --cases 3 --json mpc_timing_paper.json

One world at a time, so a control period's time is all its vehicles' solves on one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from agents.policies import load_policy
from baselines.mpc import MPCController
from benchmarks.cases import SUITE_VERSION, VERSION_DYNAMICS, VERSION_SCENARIOS, make_case
from benchmarks.suite import run_batch
from coordpf_env.metrics import episode_metrics
from coordpf_env.scenario import SCENARIOS


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.mpc_timing``: the MPC's solve times per vehicle and per control
    period, one world at a time (so a period's time is all its vehicles' solves, on one core)."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.mpc_timing", description=main.__doc__)
    p.add_argument("--scenario", default="paper")
    p.add_argument("--policy", default="mpc", help="an mpc spec, e.g. mpc:horizon=3")
    p.add_argument("--cases", type=int, default=1, help="benchmark cases 0..K-1")
    p.add_argument("--json", default=None, help="also write the numbers here")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    tables = (VERSION_SCENARIOS[SUITE_VERSION], VERSION_DYNAMICS[SUITE_VERSION], SCENARIOS)
    sc = next((t[a.scenario] for t in tables if a.scenario in t), None)
    if sc is None:
        print(f"python -m benchmarks.mpc_timing: unknown scenario {a.scenario!r}", file=sys.stderr)
        return 2

    policy = load_policy(a.policy, sc)
    if not isinstance(policy, MPCController):
        print(f"python -m benchmarks.mpc_timing: --policy must be an mpc spec, got {a.policy!r}",
              file=sys.stderr)
        return 2
    rms = []
    t0 = time.perf_counter()
    for i in range(a.cases):
        case = make_case(a.scenario, sc, i)
        traj = run_batch(sc, [case], policy)[0]
        rms.append(episode_metrics(traj)["formation_rms"])
    doc = {"scenario": a.scenario, "policy": a.policy, "cases": a.cases,
           "control_period_s": policy.problem.period, "intervals": policy.problem.m,
           "formation_rms": rms, "wall_s": round(time.perf_counter() - t0, 1),
           **policy.stats.summary()}
    print(json.dumps(doc, indent=1))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(doc, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
