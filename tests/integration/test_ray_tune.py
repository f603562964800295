"""coordpf tune --ray: Ray Tune's Optuna search gives the local search's trials on one node."""

from __future__ import annotations

import pytest

pytest.importorskip("ray.tune", reason="ray[tune] (the [ray] extra) is not installed")
pytest.importorskip("optuna", reason="the [tune] extra (optuna) is not installed")

from benchmarks.tuning import Objective, search_local, search_ray  # noqa: E402


def test_ray_tune_reproduces_the_local_search_on_one_node() -> None:
    obj = Objective("ilos", "pair_line", 1)
    local = search_local(obj, 4, seed=11)
    remote = search_ray(obj, 4, seed=11, workers=1)
    print("local", local, "\nremote", remote)
    # the same trials (gains and objective); Ray's result grid need not keep their order
    assert sorted(remote, key=repr) == sorted(local, key=repr)
    assert local[0][0] == {"delta": 2.0, "sigma": 0.5, "k_psi": 1.0, "k4": 1.0}  # the defaults
