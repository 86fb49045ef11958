"""A safety filter on another controller's command: eq (15) and the dynamic TTC rule of the DWA.

A learned local controller (``aco_ppo``, ``docs/rl.md``) commands any (v, ω) in the window; the
DWA keeps only the commands from which the robot can stop before an obstacle (eq 15, with one
control period of reaction) and that do not reach a dynamic obstacle's margin within
``dynamic_ttc`` seconds. :class:`CommandShield` applies those same two tests, with the DWA's own
rollouts (:class:`~baselines.local_controllers.dwa.DynamicWindowController`, the settings of a
planner config, ``aco_dwa`` by default), to the one command it is given, and slows it down when it
fails them: the command keeps its turn rate and takes the fastest of ``fractions`` of its speed
that passes; when none does, the robot stops (u = 0, ω = 0). It never adds speed or turns the
robot elsewhere: the controller it filters still decides where to go.

This is a shield in the sense of safe reinforcement learning (a filter between the policy and
the actuators, applied after training); ``docs/rl.md`` ("The command shield") gives the reading
and its measured effect. It uses what the robot has: its pose, velocity, the processed lidar
scan and the floor plan.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from acodwa_env.errors import ConfigError
from acodwa_env.policy import EpisodeContext
from baselines.local_controllers.dwa import DynamicWindowController
from baselines.local_controllers.scan import Scan

#: Speeds tried, as fractions of the commanded one, fastest first (the last is a turn in place).
FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.0)


@dataclass
class ShieldStats:
    """Counts of an episode: decisions filtered, slowed (still moving) and stopped (u = ω = 0)."""

    decisions: int = 0
    slowed: int = 0
    stopped: int = 0


class CommandShield:
    """The fastest safe version of a command (module docstring).

    Args:
        controller: the DWA whose rollouts and tests are used (its weights play no part).
        fractions: speeds tried, as fractions of the commanded speed, fastest first; must end
            with 0 (the turn in place).

    Raises:
        ConfigError: fractions not descending from at most 1 to 0.
    """

    def __init__(
        self, controller: DynamicWindowController, fractions: Sequence[float] = FRACTIONS
    ) -> None:
        f = [float(x) for x in fractions]
        if not f or f[-1] != 0.0 or f[0] > 1.0 or any(a <= b for a, b in pairwise(f)):
            raise ConfigError(
                f"shield fractions {tuple(fractions)} must descend from at most 1 to 0, "
                "e.g. (1.0, 0.75, 0.5, 0.25, 0.0)"
            )
        self.controller = controller
        self.fractions = np.asarray(f, dtype=np.float64)
        self.stats = ShieldStats()

    def reset(self, context: EpisodeContext) -> None:
        """Takes the floor plan and robot of a new episode."""
        self.controller.reset(context)
        self.stats = ShieldStats()

    def filter(self, pose: Sequence[float], v: float, w: float, scan: Scan) -> tuple[float, float]:
        """The command to execute instead of (v, ω): itself when it passes, else slower or a stop.

        Args:
            pose: robot pose (x, y, theta), world.
            v: commanded linear velocity, m/s.
            w: commanded angular velocity, rad/s.
            scan: the processed lidar scan of this step.
        """
        self.stats.decisions += 1
        vs = v * self.fractions
        ws = np.full(vs.size, float(w))
        ok = self.controller.safe(pose, vs, ws, scan)
        if ok[0]:
            return v, w
        passing = np.flatnonzero(ok)
        out = (float(vs[passing[0]]), float(ws[passing[0]])) if passing.size else (0.0, 0.0)
        if out == (0.0, 0.0):
            self.stats.stopped += 1
        else:
            self.stats.slowed += 1
        return out
