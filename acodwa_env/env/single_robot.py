"""A single-robot Gymnasium view of the warehouse: robot_0 learns, the others follow a policy.

Single-agent code (Gymnasium's ``check_env``, stable-baselines3 ``PPO("MultiInputPolicy", env)``,
CleanRL scripts) takes :class:`SingleRobotEnv` as it is. The observation, action, reward and info
of a step are those of ``robot_0`` in the :class:`~acodwa_env.env.WarehouseEnv`; the episode
ends when ``robot_0`` terminates or is truncated. Other robots are absent (``others=None``: the
warehouse holds one robot) or each driven by a fresh :class:`~acodwa_env.policy.Policy` from the
``others`` factory, reset every episode with its own
:class:`~acodwa_env.policy.EpisodeContext`; workers and carts follow the config's
``obstacles.*`` as always.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from acodwa_env.config import EnvConfig, load_config
from acodwa_env.env.warehouse_env import WarehouseEnv
from acodwa_env.errors import ConfigError
from acodwa_env.policy import EpisodeContext, Policy

#: The robot that the single-robot env controls.
EGO = "robot_0"


class SingleRobotEnv(gymnasium.Env):
    """``robot_0`` of the warehouse as a Gymnasium env.

    Args:
        config: an EnvConfig, a dict, a YAML path, or None for the defaults.
        render_mode: ``"rgb_array"``, ``"human"`` or None.
        others: builds the policy of each other robot (a class such as
            :class:`~acodwa_env.policy.RandomPolicy`, or ``lambda: make_policy("aco_dwa")``);
            None leaves robot_0 alone in the warehouse (``n_robots`` becomes 1).
        overrides: dotted config overrides (``["lidar.n_rays=16"]``).
        **fields: config fields (``max_cycles=300``, ``observation="flat"``).

    Raises:
        ConfigError: on an invalid config, ``n_robots > 1`` without ``others``, or an
            ``others`` that does not build a Policy.
    """

    metadata = {  # noqa: RUF012 -- Gymnasium reads a class attribute
        "render_modes": WarehouseEnv.metadata["render_modes"],
        "render_fps": WarehouseEnv.metadata["render_fps"],
    }

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | str | None = None,
        render_mode: str | None = None,
        others: Callable[[], Policy] | None = None,
        overrides: list[str] | None = None,
        **fields: Any,
    ) -> None:
        cfg = load_config(load_config(config, overrides), fields)
        if others is None:
            if fields.get("n_robots", 1) != 1:
                raise ConfigError(
                    f"n_robots={fields['n_robots']} needs a policy for the other robots; pass "
                    "others=<policy factory> (e.g. acodwa_env.policy.RandomPolicy) or n_robots=1"
                )
            cfg = load_config(cfg, {"n_robots": 1})
        elif not callable(others):
            raise ConfigError(
                f"others={others!r} is not callable; pass a factory that returns a Policy "
                "(a Policy class, or lambda: make_policy('aco_dwa'))"
            )
        self.warehouse = WarehouseEnv(cfg, render_mode=render_mode)
        self.config = cfg
        self.render_mode = render_mode
        self.observation_space = self.warehouse.observation_space(EGO)
        self.action_space = self.warehouse.action_space(EGO)
        self._policies: dict[str, Policy] = {}
        for agent in self.warehouse.possible_agents[1:]:
            assert others is not None
            policy = others()
            if not isinstance(policy, Policy):
                raise ConfigError(
                    f"others() returned {type(policy).__name__}, which has no reset(context, "
                    "seed=...) and act(observation); return an acodwa_env.policy.Policy"
                )
            self._policies[agent] = policy
        self._root: np.random.SeedSequence | None = None
        self._others_obs: dict[str, Any] = {}
        self._done = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Starts an episode; ``seed`` seeds the warehouse and the other robots' policies.

        Args:
            seed: the episode seed; later resets without one continue the sequence.
            options: unused; accepted for API compatibility.

        Returns:
            robot_0's observation and info.
        """
        super().reset(seed=seed)
        if seed is not None or self._root is None:
            self._root = np.random.SeedSequence(seed)
        episode = self._root.spawn(1)[0]
        env_seed, *policy_seeds = episode.generate_state(1 + len(self._policies))
        obs, infos = self.warehouse.reset(seed=int(env_seed))
        for s, (agent, policy) in zip(policy_seeds, self._policies.items(), strict=True):
            policy.reset(self.warehouse.episode_context(agent), seed=int(s))
        self._others_obs = {a: obs[a] for a in self._policies}
        self._done = False
        return obs[EGO], infos[EGO]

    def step(self, action: NDArray[np.float32]) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Moves robot_0 by ``action`` and every other live robot by its policy.

        Args:
            action: robot_0's normalised (linear, angular) action in [-1, 1]².

        Returns:
            robot_0's observation, reward, terminated, truncated and info.

        Raises:
            RuntimeError: when called before :meth:`reset` or after the episode ended.
            ActionError: on a NaN/inf or wrongly shaped action (nothing moves).
        """
        if self._done:
            raise RuntimeError("the episode is over (or never started); call reset() first")
        actions = {a: self._policies[a].act(o) for a, o in self._others_obs.items()}
        actions[EGO] = action
        obs, rewards, terms, truncs, infos = self.warehouse.step(actions)
        live = set(self.warehouse.agents)
        self._others_obs = {a: obs[a] for a in self._policies if a in live}
        terminated, truncated = bool(terms[EGO]), bool(truncs[EGO])
        self._done = terminated or truncated
        return obs[EGO], float(rewards[EGO]), terminated, truncated, infos[EGO]

    def episode_context(self, agent: str = EGO) -> EpisodeContext:
        """What ``agent`` (default robot_0) knows at the start of the episode."""
        return self.warehouse.episode_context(agent)

    def render(self) -> NDArray[np.uint8] | None:
        """The warehouse's frame (``rgb_array``) or window (``human``)."""
        return self.warehouse.render()

    def close(self) -> None:
        """Closes the window, if any."""
        self.warehouse.close()


__all__ = ["EGO", "SingleRobotEnv"]
