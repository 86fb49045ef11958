"""The warehouse as a BenchMARL task: the unmodified env through TorchRL's PettingZooWrapper.

BenchMARL keeps its environments in a fixed list, so :func:`register` adds
``acodwa/warehouse`` to its task registry (the CLI of :mod:`agents.benchmarl.run` calls it).
The task config (``conf/task/acodwa/warehouse.yaml``) holds env config fields
(:class:`acodwa_env.config.EnvConfig`); observations are always the flat ``Box`` that
BenchMARL's MLPs take.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarl.environments import Task, task_config_registry
from benchmarl.environments.common import _read_yaml_config
from benchmarl.environments.pettingzoo.common import PettingZooClass
from torchrl.envs import EnvBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

import acodwa_env
from acodwa_env.config import EnvConfig, load_config
from acodwa_env.errors import ConfigError

#: Folder of the Hydra configs (``config.yaml`` and ``task/acodwa/warehouse.yaml``).
CONF = Path(__file__).parent / "conf"
#: The task's name in BenchMARL's registry and on its command line.
TASK_NAME = "acodwa/warehouse"


def env_config(config: dict[str, Any]) -> EnvConfig:
    """Validates a task config as an env config with flat observations.

    Raises:
        ConfigError: on an unknown key, an invalid value, or ``observation`` other than flat.
    """
    cfg = load_config(dict(config))
    if cfg.observation != "flat":
        raise ConfigError(
            f"the BenchMARL task needs observation=flat (BenchMARL's models take one vector), "
            f"got observation={cfg.observation!r}; drop the key or set it to flat"
        )
    return cfg


class WarehouseClass(PettingZooClass):
    """The task: continuous (v, w) actions, the global ``state()`` for centralised critics.

    Finished robots are masked (``use_mask=True``) while the others drive on
    (``done_on_any=False``): an episode ends when every robot is done.
    """

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        """Builds one warehouse (BenchMARL vectorises with a SerialEnv of ``num_envs``)."""
        cfg = env_config(self.config)
        return lambda: PettingZooWrapper(
            env=acodwa_env.parallel_env(cfg),
            use_mask=True,
            done_on_any=False,
            return_state=True,
            seed=seed,
            device=device,
        )

    def supports_continuous_actions(self) -> bool:
        """Actions are the normalised (linear, angular) Box."""
        return True

    def supports_discrete_actions(self) -> bool:
        """No discrete actions."""
        return False

    def has_state(self) -> bool:
        """``env.state()``: poses, velocities, goals of all robots and the moving obstacles."""
        return True

    def has_render(self, env: EnvBase) -> bool:
        """No video logging (BenchMARL's renderer needs torchvision and moviepy)."""
        return False

    def max_steps(self, env: EnvBase) -> int:
        """``max_cycles`` of the task's env config."""
        return env_config(self.config).max_cycles

    @staticmethod
    def env_name() -> str:
        """The environment folder of the task configs."""
        return "acodwa"


class WarehouseTask(Task):
    """The warehouse tasks (one: ``WAREHOUSE``, its config in ``conf/task/acodwa``)."""

    WAREHOUSE = None

    @staticmethod
    def associated_class() -> type[WarehouseClass]:
        """The task class."""
        return WarehouseClass

    def get_from_yaml(self, path: str | None = None) -> WarehouseClass:
        """The task with its config from ``path`` (default: this package's YAML)."""
        default = CONF / "task" / self.env_name() / f"{self.name.lower()}.yaml"
        return self.get_task(config=_read_yaml_config(str(path or default)))


def register() -> None:
    """Adds ``acodwa/warehouse`` to BenchMARL's task registry (idempotent)."""
    task_config_registry[TASK_NAME] = WarehouseTask.WAREHOUSE


__all__ = ["CONF", "TASK_NAME", "WarehouseClass", "WarehouseTask", "env_config", "register"]
