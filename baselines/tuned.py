"""Tuned policy specs: the gains a search found for one classical policy on one scenario, as data.

A tuned spec is a JSON file (:data:`FORMAT`) written by ``coordpf tune``
(:mod:`benchmarks.tuning`) and read wherever a policy spec is accepted, as
``POLICY@FILE``:

- ``lyapunov@tuned/lyapunov/paper.json``: the S5 law (backstepping on it for the S9
  models) with the gains of that file;
- ``lyapunov@DIR``: per scenario, the file ``DIR/<scenario>.json``, or for a scenario
  under an operating condition (``paper@lag``) without a file of its own, the file of
  the preset that is the same scenario under another name (``DIR/paper_lag.json``: the
  suite's ``paper@<label>`` is the ``paper_<label>`` preset), else the file of its base
  scenario (``DIR/circle.json`` for ``circle@lag``, gains tuned in the ideal world);
- ``lyapunov@tuned`` / ``ilos@tuned``: the shipped directory :data:`SHIPPED_DIR`
  ``/<policy>/``.

The file holds the policy name, its gains, the scenario and training cases it was tuned
on, the objective (its recorded value on those cases, and the default gains' value),
the search (sampler, seed, trials, workers or Ray), the command and its wall time. On
load it is validated: a file that is not a tuned spec, a spec for another policy, an
unknown gain or a value outside the gain's range is a ``ValueError`` naming the file,
the field, the value and what is allowed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path as FsPath
from typing import Any

#: the ``format`` field of every tuned spec file
FORMAT = "coordpf.tuned_spec/1"
#: the policies whose gains can be tuned
TUNABLE = ("lyapunov", "ilos")
#: the shipped tuned specs (``POLICY@tuned``): ``SHIPPED_DIR/<policy>/<scenario>.json``
SHIPPED_DIR = FsPath(__file__).resolve().parent / "tuned"
#: the spec text naming the shipped directory
SHIPPED = "tuned"


def split_spec(spec: str) -> tuple[str, str] | None:
    """``"POLICY@PATH"`` -> (POLICY, PATH); None for a spec without ``@``.

    Raises:
        ValueError: a ``@`` spec whose policy cannot be tuned or whose path is empty.
    """
    name, sep, path = spec.partition("@")
    if not sep:
        return None
    if name not in TUNABLE:
        raise ValueError(f"policy spec {spec!r}: only {list(TUNABLE)} take a tuned spec file "
                         f"(POLICY@FILE), got {name!r}")
    if not path:
        raise ValueError(f"policy spec {spec!r}: a tuned spec needs a file or directory after "
                         "'@' (e.g. lyapunov@tuned)")
    return name, path


def spec_file(policy: str, path: str, scenario_name: str) -> FsPath:
    """The tuned spec file that ``POLICY@PATH`` means for a scenario (module docstring)."""
    root = SHIPPED_DIR / policy if path == SHIPPED else FsPath(path)
    if root.is_file():
        return root
    if not root.is_dir():
        raise ValueError(f"policy spec '{policy}@{path}': {str(root)!r} is neither a tuned spec "
                         "file nor a directory of them")
    names = candidate_names(scenario_name)
    for name in names:
        f = root / f"{name}.json"
        if f.is_file():
            return f
    raise ValueError(f"policy spec '{policy}@{path}': no tuned spec for scenario "
                     f"{scenario_name!r} in {str(root)!r} (looked for "
                     + ", ".join(f"{n}.json" for n in names) + ")")


def candidate_names(scenario_name: str) -> tuple[str, ...]:
    """The scenario names whose tuned spec ``POLICY@DIR`` takes for a scenario, in order:
    its own, then for ``base@label`` the preset ``base_label`` where one exists (the same
    scenario under another name), then ``base``."""
    from coordpf_env.scenario import SCENARIOS

    base, sep, label = scenario_name.partition("@")
    preset = f"{base}_{label}"
    alias = (preset,) if sep and preset in SCENARIOS else ()
    return tuple(dict.fromkeys((scenario_name, *alias, base)))


def _fail(path: FsPath, field: str, value: Any, allowed: str) -> ValueError:
    return ValueError(f"tuned spec {str(path)!r}: {field} = {value!r}: {allowed}")


def read_spec(path: str | FsPath, policy: str | None = None) -> dict[str, Any]:
    """A tuned spec file's content, checked (the gains themselves: :func:`gains_of`).

    Args:
        path: the JSON file.
        policy: the policy the caller wants; a file for another one is refused.

    Raises:
        ValueError: unreadable JSON, another format, another policy, or malformed gains.
    """
    p = FsPath(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"tuned spec {str(p)!r} is not a readable JSON file ({err})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise _fail(p, "format", got, f"must be {FORMAT!r} (a file written by coordpf tune)")
    name = doc.get("policy")
    if name not in TUNABLE:
        raise _fail(p, "policy", name, f"must be one of {list(TUNABLE)}")
    if policy is not None and name != policy:
        raise _fail(p, "policy", name, f"this is a spec for another policy; it was loaded as "
                                       f"{policy!r} ({name}@FILE loads it)")
    gains = doc.get("gains")
    if not isinstance(gains, dict) or not gains:
        raise _fail(p, "gains", gains, "must be a non-empty object of gain name -> number")
    for key, value in gains.items():
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise _fail(p, f"gains.{key}", value, "must be a finite number")
    return doc


def gains_of(doc: dict[str, Any], allowed: tuple[str, ...], source: str) -> dict[str, float]:
    """The ``gains`` of a checked spec, refusing names outside ``allowed`` (the policy's
    gains dataclass checks the ranges)."""
    unknown = sorted(set(doc["gains"]) - set(allowed))
    if unknown:
        raise ValueError(f"tuned spec {source!r}: unknown gain(s) {unknown} for policy "
                         f"{doc['policy']!r}; allowed: {sorted(allowed)}")
    return {k: float(v) for k, v in doc["gains"].items()}


def inline_spec(policy: str, gains: dict[str, float]) -> str:
    """The equivalent inline spec ``POLICY:k=v,...`` (``repr`` of each value: exact)."""
    return policy + ":" + ",".join(f"{k}={v!r}" for k, v in gains.items())
