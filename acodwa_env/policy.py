"""The one protocol for everything that acts: planners, learners and the random policy.

A policy is reset with an :class:`EpisodeContext` (what a real robot knows before it moves: the
static floor plan, its own start pose and goal, its sensor and drive specs) and then maps one
agent's observation to one action. The evaluation runner hands policies nothing else, so no
policy can read the simulator's ground truth of other robots.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from acodwa_env.config import LidarConfig, RobotConfig
from acodwa_env.fleet import FleetChannel
from acodwa_env.layouts import Layout


@dataclass(frozen=True, eq=False)
class EpisodeContext:
    """What a robot knows at the start of an episode.

    Attributes:
        agent: agent name, ``robot_<i>``.
        layout: the static floor plan (occupancy grid and stations).
        start: start pose (x m, y m, theta rad).
        goal: first goal (x m, y m); later goals arrive through the ``goal`` observation.
        robot: footprint and drive limits.
        lidar: lidar specification.
        ray_angles: lidar ray angles in the robot frame, rad, shape (n_rays,).
        dt: control period, s.
        goal_tolerance: arrival radius, m.
        fleet: the episode's :class:`~acodwa_env.fleet.FleetChannel` when the env config has
            ``fleet_channel: true``, else None (sensors only).
    """

    agent: str
    layout: Layout
    start: tuple[float, float, float]
    goal: tuple[float, float]
    robot: RobotConfig
    lidar: LidarConfig
    ray_angles: NDArray[np.float64]
    dt: float
    goal_tolerance: float
    fleet: FleetChannel | None = None


@runtime_checkable
class Policy(Protocol):
    """Anything that acts for one agent."""

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Prepares for a new episode (plans globally, clears state)."""
        ...

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Returns the normalised action in [-1, 1]² for one observation."""
        ...


@runtime_checkable
class ReportsStats(Protocol):
    """Capability: a policy that reports what it planned (docs/evaluation.md, planning metrics).

    Keys the evaluation reads, each optional: ``cells``/``plan_cells``, ``length``/
    ``plan_length``, ``trace``, ``wall_time``, ``convergence_iteration``, ``step_times``.
    """

    def stats(self) -> Mapping[str, Any]:
        """The episode's planning statistics so far."""
        ...


@runtime_checkable
class DrawsOverlay(Protocol):
    """Capability: a policy that shows its plan in the render (``env.set_overlay``)."""

    def overlay(self) -> Mapping[str, Any] | None:
        """``{"polylines": [...], "markers": [...]}`` in world coordinates, or None."""
        ...


class RandomPolicy:
    """Uniform random actions from a seeded generator (the floor of every comparison)."""

    def __init__(self, **_: Any) -> None:
        self._rng = np.random.default_rng()

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Reseeds the generator."""
        self._rng = np.random.default_rng(seed)

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Draws an action uniformly in [-1, 1]²."""
        return self._rng.uniform(-1.0, 1.0, size=2).astype(np.float32)


def agent_seed(seed: int, index: int) -> int:
    """The policy seed of agent ``index`` in the episode with ``seed``.

    One derivation for the evaluation runner, the training callbacks and the scripts, so that a
    policy sees the same random stream wherever an episode is replayed.
    """
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])
