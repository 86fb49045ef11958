"""``aco_ppo``'s training env: the warehouse with each robot's own ACO path in its observation.

Every robot has a :class:`~agents.path_following.PathFollower` (the global planner of
``configs/planners/aco_dwa.yaml``, replanned on new goals and when blocked). The learner's action is
the env's own (v, ω) action; its observation is the env's flat observation followed by the next
K waypoints of the robot's plan in its frame and its progress along the plan
(:func:`agents.path_following.n_features`). Its reward is the wrapped env's named reward terms
(collisions, goal, time; the env's own ``rewards.progress`` is normally set to 0 in the train
config) plus ``path_reward`` per metre of progress along the plan (the decrease of the distance
still to go along it, :meth:`~agents.path_following.PathFollower.update`). Plans are cached per
(start cell, goal cell) in each process (``cache=True``; see :mod:`agents.path_following`).

With ``residual=True`` the executed action is ``clip(base + action, -1, 1)``, the base being the
``aco`` tracker's command along the same path (:mod:`agents.residual`), and the observation ends
with that base command.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from acodwa_env.config import EnvConfig, load_config
from acodwa_env.env import WarehouseEnv
from acodwa_env.env.observations import ObservationFlattener
from agents.path_following import PathFollower, n_features
from agents.residual import TrackerBase, combine


class PathFollowEnv(ParallelEnv):
    """The warehouse env whose observations carry each robot's ACO path (module docstring).

    Args:
        config: env config (path, dict or EnvConfig); its ``observation`` is forced to dict.
        planner: planner config whose global planner plans the paths (``aco_dwa``).
        planner_overrides: dotted overrides of that config.
        n_waypoints: waypoints in the observation (K).
        spacing: arc length between waypoints, m.
        path_reward: reward per metre of progress along the plan.
        residual: the action corrects the tracker's command along the plan (module docstring).
        base_planner: planner config of that tracker (``aco``).
        cache: reuse plans per (start cell, goal cell) in this process.
    """

    metadata = {"name": "warehouse_aco_path_v0", "render_modes": ["rgb_array"]}  # noqa: RUF012 -- PettingZoo reads a class attribute

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | str | None = None,
        planner: str = "aco_dwa",
        planner_overrides: Mapping[str, Any] | None = None,
        n_waypoints: int = 5,
        spacing: float = 1.0,
        path_reward: float = 1.0,
        residual: bool = False,
        base_planner: str = "aco",
        cache: bool = True,
    ) -> None:
        cfg = load_config(config, {"observation": "dict"})
        self.env = WarehouseEnv(cfg)
        self.config = cfg
        self.render_mode = None
        self.possible_agents = list(self.env.possible_agents)
        self.agents: list[str] = []
        self.followers = {
            a: PathFollower(
                planner, planner_overrides, n_waypoints=n_waypoints, spacing=spacing, cache=cache
            )
            for a in self.possible_agents
        }
        self.path_reward = float(path_reward)
        self.bases = (
            {a: TrackerBase(base_planner) for a in self.possible_agents} if residual else None
        )
        self._flat: Any = None
        dim = cfg.lidar.n_rays + 8 + n_features(n_waypoints, residual)
        self._obs_space = spaces.Box(-1.0, 1.0, (dim,), np.float32)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}
        self._root = np.random.SeedSequence()

    def observation_space(self, agent: str) -> spaces.Space:
        """Flat observation + waypoints + progress."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """The env's normalised (v, ω) action."""
        return self.action_spaces[agent]

    def _features(self, obs: Mapping[str, Any]) -> tuple[dict[str, NDArray[np.float32]], dict]:
        out, gains = {}, {}
        for a, o in obs.items():
            follower = self.followers[a]
            gains[a] = follower.update(o)
            extra = follower.features(np.asarray(o["pose"], dtype=np.float64))
            if self.bases is not None:
                extra = np.concatenate([extra, self.bases[a].command(o, follower)])
            out[a] = np.concatenate([self._flat(o), extra]).astype(np.float32)
        return out, gains

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Resets the env and plans every robot's first path."""
        if seed is not None:
            self._root = np.random.SeedSequence(seed)
        obs, infos = self.env.reset(seed=seed)
        policy_seeds = self._root.spawn(1)[0].generate_state(len(self.possible_agents))
        self.agents = list(self.env.agents)
        for i, a in enumerate(self.agents):
            self.followers[a].reset(self.env.episode_context(a), seed=int(policy_seeds[i]))
            if self.bases is not None:
                self.bases[a].reset(self.env.episode_context(a))
        self._flat = ObservationFlattener(self.env.episode_context(self.agents[0]))
        feats, _ = self._features(obs)
        return feats, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Steps the env; adds ``path_reward`` x the progress along each robot's plan."""
        actions = dict(actions)
        if self.bases is not None:  # the base command computed with the last observation
            actions = {a: combine(self.bases[a].last, act) for a, act in actions.items()}
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        feats, gains = self._features(obs)
        rewards = dict(rewards)
        for a, gain in gains.items():
            rewards[a] = float(rewards[a]) + self.path_reward * gain
            infos[a]["path_progress"] = gain
        self.agents = list(self.env.agents)
        return feats, rewards, terms, truncs, infos

    def episode_context(self, agent: str) -> Any:
        """The wrapped env's episode context."""
        return self.env.episode_context(agent)

    def render(self) -> Any:
        """Rendering is the wrapped env's business (not used in training)."""
        return None

    def close(self) -> None:
        """Closes the wrapped env."""
        self.env.close()
