"""Registration of the env layer's ids with PettingZoo's and Gymnasium's registries.

PettingZoo's registry (``pettingzoo.register`` / ``pettingzoo.make``, in the PettingZoo
releases that have one) gets the ParallelEnv as ``coordpf/CoordPF-v0`` for
``"parallel"`` and, through PettingZoo's Parallel-to-AEC conversion, for ``"aec"``. A
PettingZoo without a registry skips that registration (see
:data:`PETTINGZOO_REGISTRY`); the env is then made directly,
``coordpf_env.parallel_env(...)`` or ``coordpf_env.env.env(...)``, and everything
else works the same. Gymnasium gets the centralised fleet view ``coordpf/Fleet-v0``
with its vector entry point. :func:`register_envs` is idempotent (an id already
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

#: Gymnasium id -> (entry point, vector entry point)
GYMNASIUM_ENVS = {
    FLEET_ID: ("coordpf_env.gym_env:FleetEnv", "coordpf_env.vector:FleetVectorEnv"),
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


def register_gymnasium(envs: dict[str, tuple[str, str]]) -> None:
    """Register Gymnasium ids (id -> (entry point, vector entry point)), each once."""
    import gymnasium

    for env_id, (entry_point, vector_entry_point) in envs.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point,
                               vector_entry_point=vector_entry_point)


def register_envs() -> None:
    """Register the env layer's ids with PettingZoo and Gymnasium (safe to call repeatedly).

    The PettingZoo id only where PettingZoo has a registry (:data:`PETTINGZOO_REGISTRY`).
    """
    import pettingzoo

    if PETTINGZOO_REGISTRY:
        registries = {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}
        for env_type, entry_point in PETTINGZOO_ENVS.items():
            if PETTINGZOO_ID not in registries[env_type]:
                pettingzoo.register(env_type, id=PETTINGZOO_ID, entry_point=entry_point)
    register_gymnasium(GYMNASIUM_ENVS)
