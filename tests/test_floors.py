"""The declared lowest versions (pyproject.toml) are the ones .ci/run's floor venv tests."""

from __future__ import annotations

import re

import pytest

from tests.sources import repo_file

tomllib = pytest.importorskip("tomllib")  # Python 3.11+



def test_declared_floors_are_the_tested_ones() -> None:
    deps = tomllib.loads(repo_file("pyproject.toml").read_text())["project"]["dependencies"]
    declared = dict(re.fullmatch(r"([A-Za-z0-9_.-]+)>=([0-9.]+)", d).groups() for d in deps)
    ci = repo_file(".ci", "run").read_text()
    pins = re.search(r"ECO_FLOORS=\(([^)]*)\)", ci)
    assert pins, ".ci/run has no ECO_FLOORS=(...) list"
    tested = dict(re.findall(r'"([A-Za-z0-9_.-]+)==([0-9.]+)"', pins.group(1)))
    assert set(tested) == set(declared) == {"numpy", "gymnasium", "pettingzoo", "numba"}
    for name, floor in declared.items():  # ">=1.1" declared, "==1.1.0" tested: one release
        assert _release(tested[name]) == _release(floor), (name, tested[name], floor)


def _release(version: str) -> tuple[int, ...]:
    parts = [int(p) for p in version.split(".")]
    return tuple(parts + [0] * (3 - len(parts)))
