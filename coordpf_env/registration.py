"""Registration of the env layer's ids with PettingZoo's and Gymnasium's registries.

PettingZoo's registry (``pettingzoo.register`` / ``pettingzoo.make``, in the PettingZoo
releases that have one) gets the ParallelEnv as ``coordpf/CoordPF-v0`` for
``"parallel"`` and, through PettingZoo's Parallel-to-AEC conversion, for ``"aec"``. A
PettingZoo without a registry skips that registration (see
:data:`PETTINGZOO_REGISTRY`); the env is then made directly,
``coordpf_env.parallel_env(...)`` or ``coordpf_env.env.env(...)``, and everything
else works the same. Gymnasium gets the centralised fleet view ``coordpf/Fleet-v0``
with its vector entry point. Each id has a task v1 twin, ``coordpf/CoordPF-v1`` and
``coordpf/Fleet-v1`` (the same entry points with ``version="v1"``:
:mod:`coordpf_env.reward_v1`). :func:`register_envs` is idempotent (an id already
present is left alone, so no "overriding" warning).

Every entry point named here is in this package. The view that needs a controller
for the vehicles nobody learns, ``coordpf/SingleVehicle-v0``, is registered by the
layer that holds the controller (:mod:`baselines.envs`, when ``baselines`` is
imported; ``gymnasium.make("baselines:coordpf/SingleVehicle-v0")`` imports it).

    >>> import pettingzoo, gymnasium
    >>> env = pettingzoo.make("parallel", "coordpf/CoordPF-v0", scenario="line", max_cycles=200)
    >>> fleet = gymnasium.make("coordpf/Fleet-v0", scenario="sine")
"""

from __future__ import annotations

PETTINGZOO_ID = "coordpf/CoordPF-v0"
FLEET_ID = "coordpf/Fleet-v0"
#: task v1's ids (:mod:`coordpf_env.reward_v1`): the same entry points with ``version="v1"``
PETTINGZOO_ID_V1 = "coordpf/CoordPF-v1"
FLEET_ID_V1 = "coordpf/Fleet-v1"

#: Gymnasium id -> (entry point, vector entry point)
GYMNASIUM_ENVS = {
    env_id: ("coordpf_env.gym_env:FleetEnv", "coordpf_env.vector:FleetVectorEnv")
    for env_id in (FLEET_ID, FLEET_ID_V1)
}
#: PettingZoo env type -> entry point
PETTINGZOO_ENVS = {
    "parallel": "coordpf_env.env:CoordPFParallelEnv",
    "aec": "coordpf_env.env:env",
}


def _pettingzoo_has_registry() -> bool:
    import pettingzoo

    return all(hasattr(pettingzoo, name)
               for name in ("register", "parallel_registry", "aec_registry"))


#: Whether the installed PettingZoo has a registry, so that
#: ``pettingzoo.make("parallel", "coordpf/CoordPF-v0")`` works. Without one the id is not
#: registered; make the env with ``coordpf_env.parallel_env(...)``.
PETTINGZOO_REGISTRY: bool = _pettingzoo_has_registry()


#: the notice Gymnasium's ``make`` gives for a ``-v0`` id while its ``-v1`` is registered
#: (its versioning rule; v0 stays supported and bit-identical): a warnings filter's message
NEWER_VERSION_NOTICE = r".*is out of date\. You should consider upgrading to version `v1`"


def version_kwargs(env_id: str) -> dict[str, str]:
    """The entry point's keyword arguments of an id: ``{"version": "v1"}`` for ``*-v1``."""
    return {"version": "v1"} if env_id.endswith("-v1") else {}


def register_gymnasium(envs: dict[str, tuple[str, str]]) -> None:
    """Register Gymnasium ids (id -> (entry point, vector entry point)), each once; an id
    ending in ``-v1`` makes task v1 (:func:`version_kwargs`)."""
    import gymnasium

    for env_id, (entry_point, vector_entry_point) in envs.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point,
                               vector_entry_point=vector_entry_point,
                               kwargs=version_kwargs(env_id))


def register_envs() -> None:
    """Register the env layer's ids with PettingZoo and Gymnasium (safe to call repeatedly).

    The PettingZoo id only where PettingZoo has a registry (:data:`PETTINGZOO_REGISTRY`).
    """
    import pettingzoo

    if PETTINGZOO_REGISTRY:
        registries = {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}
        for env_type, entry_point in PETTINGZOO_ENVS.items():
            for env_id in (PETTINGZOO_ID, PETTINGZOO_ID_V1):
                if env_id not in registries[env_type]:
                    pettingzoo.register(env_type, id=env_id, entry_point=entry_point,
                                        kwargs=version_kwargs(env_id))
    register_gymnasium(GYMNASIUM_ENVS)
