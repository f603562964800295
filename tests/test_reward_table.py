"""The reward's table (coordpf_env.reward.PENALTIES) is the one statement of which error each
term charges: the compiled reward (tests/test_compiled_step.py), the training-side shaping
and the residual gate all read it; here each reader against the mapping written out."""

from __future__ import annotations

import numpy as np

from agents.residual import gate_weight
from agents.shaping import precision_term, quadratic_term
from coordpf_env.observation import OBS_NAMES
from coordpf_env.reward import PENALTIES, SCALES, TERMS, observed_errors
from coordpf_env.scenario import RewardWeights

RNG = np.random.default_rng(3)
OBS = RNG.normal(0.0, 1.5, (7, len(OBS_NAMES)))


def _col(name: str) -> np.ndarray:
    return OBS[:, OBS_NAMES.index(name)]


def test_each_term_charges_its_error() -> None:
    got = observed_errors(OBS, OBS_NAMES)
    want = {"cross_track": _col("y_e"), "heading": _col("psi_e"), "along_track": _col("s_e"),
            "coordination": _col("delta_s"), "speed": _col("v") - _col("v_d")}
    assert list(got) == list(want) == [p.term for p in PENALTIES] == list(TERMS[:5])
    for term, x in want.items():
        np.testing.assert_array_equal(got[term], x, err_msg=term)
    assert SCALES == {"cross_track": 2.0, "heading": 0.5, "along_track": 2.0,
                      "coordination": 2.0, "speed": 0.5}


def test_shaping_reads_the_reward_errors() -> None:
    w = RewardWeights()
    z = {"cross_track": _col("y_e") / 2.0, "heading": _col("psi_e") / 0.5,
         "along_track": _col("s_e") / 2.0, "coordination": _col("delta_s") / 2.0,
         "speed": (_col("v") - _col("v_d")) / 0.5}
    want = -0.3 * sum(getattr(w, t) * np.abs(v) / (np.abs(v) + 0.05) for t, v in z.items())
    np.testing.assert_allclose(precision_term(OBS, OBS_NAMES, w, 0.3, 0.05), want, rtol=1e-13)
    want_q = -0.2 * sum(getattr(w, t) * z[t] ** 2
                        for t in ("cross_track", "along_track", "coordination"))
    np.testing.assert_allclose(quadratic_term(OBS, OBS_NAMES, w, 0.2), want_q, rtol=1e-13)


def test_the_residual_gate_reads_the_reward_errors() -> None:
    ze2 = ((_col("s_e") / 2.0) ** 2 + (_col("y_e") / 2.0) ** 2 + (_col("psi_e") / 0.5) ** 2
           + (_col("delta_s") / 2.0) ** 2 + ((_col("v") - _col("v_d")) / 0.5) ** 2)
    np.testing.assert_allclose(gate_weight(OBS, OBS_NAMES, 1.5), ze2 / (ze2 + 1.5 ** 2),
                               rtol=1e-13)
    np.testing.assert_allclose(gate_weight(OBS, OBS_NAMES, None, taper=0.7),
                               0.49 / (ze2 + 0.49), rtol=1e-13)
