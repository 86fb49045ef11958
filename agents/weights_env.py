"""``ppo_dwa``: a PettingZoo env whose per-robot action is the DWA objective weights (l, m, n).

The learned counterpart of the paper's pheromone-adapted weights (eqs 19-22). Every robot runs
the ACO + DWA navigation policy of ``baselines`` (``configs/planners/aco_dwa_fixed.yaml`` by
default: ACO global path, DWA local control). Each step the learner's action ``a ∈ [-1, 1]³``
becomes the weights ``(l, m, n) = softmax(log w0 + a / T)`` (w0 = the fixed weights
(0.45, 0.30, 0.25), so the zero action is the ``aco_dwa_fixed`` baseline) of the heading,
clearance and velocity critics of that robot's DWA; the DWA then picks (v, ω) and the warehouse
env steps. Rewards, episode ends and infos are the wrapped env's (its named reward terms), with
``infos[agent]["dwa_weights"]``.

Observation: the env's flat observation
(:class:`acodwa_env.env.observations.ObservationFlattener`) followed by
two dense-area features from the same lidar, over the front half-plane (±90°, the sector
the improved ACO-DWA clusters): the fraction of rays shorter than 1.5 m and the minimum range over
the lidar range.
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
from acodwa_env.policy import EpisodeContext

N_FEATURES = 2
DENSE_RANGE = 1.5
TERMS = ("heading", "clearance", "velocity")
W_PRIOR = (0.45, 0.30, 0.25)


def softmax_weights(
    action: NDArray[np.floating],
    temperature: float = 1.0,
    prior: tuple[float, float, float] = W_PRIOR,
) -> NDArray[np.float64]:
    """Maps a (3,) action in [-1, 1] to positive weights summing to 1.

    ``w = softmax(log prior + a / T)``: the zero action gives the prior (the fixed weights of
    ``aco_dwa_fixed``), so the untrained actor starts at the baseline and learns departures.
    """
    a = np.clip(np.asarray(action, dtype=np.float64).reshape(3), -1.0, 1.0) / temperature
    z = np.log(np.asarray(prior, dtype=np.float64)) + a
    e = np.exp(z - z.max())
    return e / e.sum()


class WeightedNavigation:
    """A baselines navigation policy whose DWA weights are set from outside every step.

    Args:
        planner: planner config name (``configs/planners/<name>.yaml``) with a DWA controller.
        planner_overrides: dotted overrides of that config.
        temperature: softmax temperature of :func:`softmax_weights`.
        prior: the weights of the zero action.
    """

    def __init__(
        self,
        planner: str,
        planner_overrides: Mapping[str, Any],
        temperature: float = 1.0,
        prior: tuple[float, float, float] = W_PRIOR,
    ) -> None:
        from baselines.local_controllers.dwa import DynamicWindowController
        from baselines.registry import make_policy

        policy: Any = make_policy(planner, **dict(planner_overrides))
        self.policy = policy
        if not isinstance(getattr(policy, "local", None), DynamicWindowController):
            raise ValueError(f"planner {planner!r} has no DWA local controller to weight")
        if policy.local.weight_adapter is not None:
            raise ValueError(f"planner {planner!r} already adapts its weights; use aco_dwa_fixed")
        self.temperature = temperature
        self.prior = (float(prior[0]), float(prior[1]), float(prior[2]))
        self.angles: NDArray[np.float64] = np.zeros(0)
        self.front: NDArray[np.bool_] = np.zeros(0, dtype=bool)
        self.range = 1.0
        self.history: list[NDArray[np.float64]] = []

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Plans globally and resets the DWA for a new episode."""
        self.policy.reset(context, seed=seed)
        ang = np.remainder(np.asarray(context.ray_angles) + np.pi, 2 * np.pi) - np.pi
        self.front = np.abs(ang) <= np.pi / 2
        self.range = float(context.lidar.range)
        self.history = []

    def features(
        self, flat: NDArray[np.float32], observation: Mapping[str, NDArray[np.float32]]
    ) -> NDArray[np.float32]:
        """The learner's observation: flat observation + dense-area features."""
        lid = np.asarray(observation["lidar"], dtype=np.float64)
        front = lid[self.front] if self.front.any() else lid
        dense = float(np.mean(front < DENSE_RANGE)) if front.size else 0.0
        nearest = float(front.min()) / self.range if front.size else 1.0
        extra = np.array([dense, nearest], dtype=np.float32)
        return np.concatenate([flat, np.clip(extra, 0.0, 1.0)]).astype(np.float32)

    def act(
        self, observation: Mapping[str, NDArray[np.float32]], action: NDArray[np.floating]
    ) -> NDArray[np.float32]:
        """Sets the DWA weights from ``action`` and returns the navigation policy's action."""
        w = softmax_weights(action, self.temperature, self.prior)
        self.policy.local.weights = dict(zip(TERMS, (float(x) for x in w), strict=True))
        self.history.append(w)
        return np.asarray(self.policy.act(observation), dtype=np.float32)

    def stats(self) -> dict[str, Any]:
        """Navigation stats plus the mean learned weights of the episode."""
        out = dict(self.policy.stats())
        if self.history:
            out["mean_dwa_weights"] = np.mean(self.history, axis=0).tolist()
        return out


class DWAWeightsEnv(ParallelEnv):
    """The warehouse env with DWA weights as actions (see the module docstring).

    Args:
        config: env config (path, dict or EnvConfig); its ``observation`` is forced to dict.
        planner: planner config with a DWA local controller (``aco_dwa_fixed``).
        planner_overrides: dotted overrides of the planner config.
        temperature: softmax temperature.
        prior: the weights of the zero action.
    """

    metadata = {"name": "warehouse_dwa_weights_v0", "render_modes": ["rgb_array"]}  # noqa: RUF012 -- PettingZoo reads a class attribute

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | str | None = None,
        planner: str = "aco_dwa_fixed",
        planner_overrides: Mapping[str, Any] | None = None,
        temperature: float = 1.0,
        prior: tuple[float, float, float] = W_PRIOR,
    ) -> None:
        cfg = load_config(config, {"observation": "dict"})
        self.env = WarehouseEnv(cfg)
        self.config = cfg
        self.render_mode = None
        self.possible_agents = list(self.env.possible_agents)
        self.agents: list[str] = []
        over = {"navigation.on_unreachable": "straight"} | dict(planner_overrides or {})
        self.navs = {
            a: WeightedNavigation(planner, over, temperature, prior) for a in self.possible_agents
        }
        self._flat: Any = None
        dim = cfg.lidar.n_rays + 8 + N_FEATURES
        self._obs_space = spaces.Box(-1.0, 1.0, (dim,), np.float32)
        self._act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._act_space)
        self._dict_obs: dict[str, Any] = {}
        self._root = np.random.SeedSequence()

    def observation_space(self, agent: str) -> spaces.Space:
        """Flat observation + dense-area features."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """Three weight logits in [-1, 1]."""
        return self.action_spaces[agent]

    def _features(self, obs: Mapping[str, Any]) -> dict[str, NDArray[np.float32]]:
        self._dict_obs = dict(obs)
        return {a: self.navs[a].features(self._flat(o), o) for a, o in obs.items()}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Resets the env and every robot's navigation policy (one ACO plan each)."""
        if seed is not None:
            self._root = np.random.SeedSequence(seed)
        obs, infos = self.env.reset(seed=seed)
        policy_seeds = self._root.spawn(1)[0].generate_state(len(self.possible_agents))
        self.agents = list(self.env.agents)
        for i, a in enumerate(self.agents):
            self.navs[a].reset(self.env.episode_context(a), seed=int(policy_seeds[i]))
        self._flat = ObservationFlattener(self.env.episode_context(self.agents[0]))
        return self._features(obs), infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Sets each live robot's DWA weights from its action, runs the DWA, steps the env."""
        moves, weights = {}, {}
        for a in self.env.agents:
            if a not in actions:
                raise ValueError(f"no action for live agent {a!r}")
            moves[a] = self.navs[a].act(self._dict_obs[a], actions[a])
            weights[a] = self.navs[a].history[-1]
        obs, rewards, terms, truncs, infos = self.env.step(moves)
        for a in infos:
            infos[a]["dwa_weights"] = weights.get(a)
        self.agents = list(self.env.agents)
        return self._features(obs), rewards, terms, truncs, infos

    def episode_context(self, agent: str) -> EpisodeContext:
        """The wrapped env's episode context."""
        return self.env.episode_context(agent)

    def render(self) -> Any:
        """Rendering is the wrapped env's business (not used in training)."""
        return None

    def close(self) -> None:
        """Closes the wrapped env."""
        self.env.close()
