"""acodwa_env: a pymunk multi-robot warehouse (PettingZoo) and the improved ACO-DWA benchmark.

Quick start::

    import acodwa_env
    env = acodwa_env.parallel_env(n_robots=4)
    obs, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from acodwa_env.config import EnvConfig, load_config
from acodwa_env.env import WarehouseEnv

__version__ = "0.1.0"
#: Registry id: ``pettingzoo.make("parallel", ENV_ID)``.
ENV_ID = "acodwa/Warehouse-v0"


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


_register()

__all__ = [
    "ENV_ID",
    "EnvConfig",
    "WarehouseEnv",
    "__version__",
    "env",
    "load_config",
    "parallel_env",
    "raw_env",
]
