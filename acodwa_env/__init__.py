"""acodwa_env: a pymunk multi-robot warehouse (PettingZoo) and the improved ACO-DWA benchmark.

Quick start::

    import acodwa_env
    env = acodwa_env.parallel_env(n_robots=4)
    obs, infos = env.reset(seed=0)

    single = acodwa_env.gym_env()  # robot_0 alone, a gymnasium.Env ("acodwa/WarehouseNav-v0")
    batch = acodwa_env.vector_env(num_envs=8, n_robots=4)  # 32 slots, arrays, autoreset
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from acodwa_env.config import EnvConfig, load_config
from acodwa_env.env import SingleRobotEnv, VectorWarehouse, WarehouseEnv
from acodwa_env.policy import Policy

__version__ = "0.1.0"
#: Registry id: ``pettingzoo.make("parallel", ENV_ID)``.
ENV_ID = "acodwa/Warehouse-v0"
#: Gymnasium id of the single-robot env: ``gymnasium.make(GYM_ENV_ID)``.
GYM_ENV_ID = "acodwa/WarehouseNav-v0"


def parallel_env(config: Any = None, render_mode: str | None = None, **kwargs: Any) -> WarehouseEnv:
    """Builds the parallel (simultaneous-action) warehouse environment.

    Args:
        config: an EnvConfig, a dict, a YAML path, a shipped env config name (``"paper_single"``)
            or None for the defaults.
        render_mode: ``"rgb_array"``, ``"human"`` or None.
        **kwargs: config overrides (``n_robots=8``) or ``overrides=["robot.v_max=1.5"]``.

    Returns:
        The environment.
    """
    return WarehouseEnv(config, render_mode=render_mode, **kwargs)


def raw_env(config: Any = None, render_mode: str | None = None, **kwargs: Any) -> Any:
    """The AEC version without wrappers (``parallel_to_aec`` of :func:`parallel_env`)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(config, render_mode=render_mode, **kwargs))


def env(config: Any = None, render_mode: str | None = None, **kwargs: Any) -> Any:
    """The AEC (turn-based) version with PettingZoo's standard order-enforcing wrappers."""
    from pettingzoo.utils import wrappers

    aec = raw_env(config, render_mode=render_mode, **kwargs)
    return wrappers.OrderEnforcingWrapper(wrappers.AssertOutOfBoundsWrapper(aec))


def gym_env(
    config: Any = None,
    render_mode: str | None = None,
    others: Callable[[], Policy] | None = None,
    **kwargs: Any,
) -> SingleRobotEnv:
    """Builds the single-robot Gymnasium environment of ``robot_0``.

    Args:
        config: an EnvConfig, a dict, a YAML path, or None for the defaults.
        render_mode: ``"rgb_array"``, ``"human"`` or None.
        others: builds one policy per other robot (``RandomPolicy``,
            ``lambda: make_policy("aco_dwa")``); None: robot_0 is alone (``n_robots`` = 1).
        **kwargs: config overrides (``max_cycles=300``) or ``overrides=["robot.v_max=1.5"]``.

    Returns:
        The environment (a :class:`gymnasium.Env`).
    """
    return SingleRobotEnv(config, render_mode=render_mode, others=others, **kwargs)


def vector_env(
    num_envs: int, config: Any = None, infos: str = "lean", **kwargs: Any
) -> VectorWarehouse:
    """Builds ``num_envs`` warehouse copies stepped as one batch (a Gymnasium vector env).

    Each robot of each copy is one slot (``copy * n_robots + robot``); observations, rewards
    and done flags are arrays over the slots; finished robots hold zero slots until their copy
    resets itself (:mod:`acodwa_env.env.vector`, ``docs/environment.md``).

    Args:
        num_envs: number of copies (an int >= 1).
        config: as for :func:`parallel_env`.
        infos: ``"lean"`` (final observations only) or ``"full"`` (per-slot infos too).
        **kwargs: config overrides (``n_robots=4``) or ``overrides=["robot.v_max=1.5"]``.

    Returns:
        The vector environment.
    """
    return VectorWarehouse(num_envs, config, infos=infos, **kwargs)  # type: ignore[arg-type]


def _register() -> None:
    try:
        from pettingzoo import register
    except ImportError:  # older PettingZoo without a registry
        return
    from pettingzoo import spec

    for kind, entry in (("parallel", "acodwa_env:parallel_env"), ("aec", "acodwa_env:env")):
        try:
            spec(kind, ENV_ID)
        except Exception:  # "not registered yet" is the normal case
            register(kind, ENV_ID, entry)
    import gymnasium

    if GYM_ENV_ID not in gymnasium.registry:  # importing twice (reload) must not warn
        gymnasium.register(GYM_ENV_ID, entry_point="acodwa_env:gym_env")


_register()

__all__ = [
    "ENV_ID",
    "GYM_ENV_ID",
    "EnvConfig",
    "SingleRobotEnv",
    "VectorWarehouse",
    "WarehouseEnv",
    "__version__",
    "env",
    "gym_env",
    "load_config",
    "parallel_env",
    "raw_env",
    "vector_env",
]
