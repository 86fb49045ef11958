"""Priority yielding for any navigation stack: ``<stack>+priority`` (Zhang et al. 2021).

The paper cites priority sequences: a low-priority robot gives way to a high-priority one. The
wrapper adds this to a stack through the fleet channel (:mod:`acodwa_env.fleet`). Every robot
publishes its pose, the stretch of its own global path ahead of it (``horizon`` metres) and its
priority: the step its task began, then its id (the older task goes first). A robot yields (it
stops, and its stack is not stepped) when the path ahead of it comes within ``clearance`` of the
path ahead of a robot of higher priority while it has not yet entered that robot's path. A robot
already standing on the other's path does not yield: stopping there would block it.

The stack underneath is unchanged. Only what the robots published is read, never the
simulator's state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.geometry import resample_polyline
from acodwa_env.kinematics import encode_action
from acodwa_env.policy import EpisodeContext, Policy


class PriorityYield:
    """Wraps a policy that exposes its global path (``.path``) with priority yielding.

    Args:
        inner: the stack (a :class:`~baselines.navigation_policy.NavigationPolicy`).
        name: the label, ``<stack>+priority``.
        horizon: how much of its own path ahead a robot publishes and checks, m.
        clearance: paths closer than this conflict, m.
    """

    def __init__(
        self, inner: Policy, *, name: str, horizon: float = 3.0, clearance: float = 0.9
    ) -> None:
        if not (horizon > 0 and clearance > 0):
            raise ConfigError(f"horizon and clearance must be > 0, got {horizon}, {clearance}")
        self.inner, self.name = inner, name
        self.horizon, self.clearance = horizon, clearance
        self.yield_steps = 0

    def reset(self, context: EpisodeContext, *, seed: int | None = None) -> None:
        """Resets the stack and joins the fleet channel."""
        if context.fleet is None:
            raise ConfigError(
                f"{self.name} needs the fleet channel: set fleet_channel: true in the env config"
            )
        self.inner.reset(context, seed=seed)
        self.context, self.channel = context, context.fleet
        self.robot = int(context.agent.rsplit("_", 1)[-1])
        self.goal: tuple[float, float] | None = None
        self.task_start, self.step, self.yield_steps = 0, 0, 0

    def act(self, observation: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
        """Publishes, then yields to a conflicting higher-priority robot or steps the stack."""
        pose = np.asarray(observation["pose"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        g = np.asarray(observation["goal"], dtype=np.float64)
        goal = (float(pose[0] + c * g[0] - s * g[1]), float(pose[1] + s * g[0] + c * g[1]))
        if self.goal is None or math.dist(goal, self.goal) > 0.5:
            self.goal, self.task_start = goal, self.step
        ahead = self._ahead(pose)
        me = (self.task_start, self.robot)
        self.channel.publish(
            self.context.agent, robot=self.robot, pose=pose[:2].copy(), ahead=ahead, priority=me
        )
        self.step += 1
        for agent, msg in self.channel.read().items():
            if agent == self.context.agent or tuple(msg["priority"]) >= me:
                continue
            theirs = np.vstack([msg["pose"][None], msg["ahead"]])
            if _near(pose[:2][None], theirs, self.clearance):
                continue  # standing on its path: stopping would block it
            if _near(ahead, theirs, self.clearance):
                self.yield_steps += 1
                return encode_action(0.0, 0.0, self.context.robot.limits)
        return self.inner.act(observation)

    def stats(self) -> dict[str, Any]:
        """The stack's statistics, plus the steps spent yielding."""
        inner = getattr(self.inner, "stats", None)
        out = dict(inner()) if callable(inner) else {}
        return out | {"policy": self.name, "yield_steps": self.yield_steps}

    def overlay(self) -> dict[str, list[Any]] | None:
        """The stack's overlay."""
        inner = getattr(self.inner, "overlay", None)
        return inner() if callable(inner) else None

    def _ahead(self, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        """Points every 0.25 m along the own path over the next ``horizon`` metres."""
        path = getattr(self.inner, "path", None)
        if path is None or len(path) < 2:
            return pose[:2][None].copy()
        k = int(np.argmin(np.hypot(*(path - pose[:2]).T)))
        dense = resample_polyline(np.vstack([pose[:2], path[k:]]), 0.25)
        return dense[: int(self.horizon / 0.25) + 1]


def _near(a: NDArray[np.float64], b: NDArray[np.float64], distance: float) -> bool:
    """Whether any point of ``a`` is within ``distance`` of any point of ``b``."""
    d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    return bool(d.min() < distance)
