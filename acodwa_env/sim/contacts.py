"""Collision events from pymunk 7 contact callbacks, per unordered pair, debounced.

A **collision event** (docs/algorithms.md §4.1) is a contact ``begin`` for an unordered pair
(robot-robot, robot-static, robot-obstacle counted separately). A new event for the same pair
needs at least ``debounce`` seconds of separation, so sub-step jitter and a robot grinding along
a wall count once. Both robots of a robot-robot pair see the event.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pymunk

from acodwa_env.sim.robot import OBSTACLE, ROBOT, SHELF, WALL

KINDS = ("robot", "static", "obstacle")
_KIND_OF_TYPE = {ROBOT: 0, SHELF: 1, WALL: 1, OBSTACLE: 2}


@dataclass
class _PairState:
    touching: int = 0
    last_separate: float = -np.inf
    begin_time: float = 0.0


@dataclass
class ContactTracker:
    """Counts debounced contact events and contact time per robot and kind.

    Attributes:
        n_robots: number of robots.
        debounce: separation (s) needed before a pair counts again.
        time: simulated time (s); the world advances it every substep.
        new_events: (n_robots, 3) int array of events since :meth:`clear_step`.
        totals: (n_robots, 3) int array of events since reset.
        touching: (n_robots, 3) int array of pairs in contact now.
    """

    n_robots: int
    debounce: float
    time: float = 0.0
    robot_of_shape: dict[pymunk.Shape, int] = field(default_factory=dict)
    _pairs: dict[tuple[Any, Any], _PairState] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.new_events = np.zeros((self.n_robots, 3), dtype=np.int64)
        self.totals = np.zeros((self.n_robots, 3), dtype=np.int64)
        self.touching = np.zeros((self.n_robots, 3), dtype=np.int64)

    def install(self, space: pymunk.Space) -> None:
        """Registers the begin/separate callbacks for every robot pair type."""
        for other in (ROBOT, SHELF, WALL, OBSTACLE):
            space.on_collision(ROBOT, other, begin=self._begin, separate=self._separate)

    def clear_step(self) -> None:
        """Resets the per-step event counts (call at the start of each control step)."""
        self.new_events[:] = 0

    def _members(self, arbiter: pymunk.Arbiter) -> tuple[list[tuple[int, int]], tuple[Any, Any]]:
        a, b = arbiter.shapes
        ia = self.robot_of_shape.get(a)
        ib = self.robot_of_shape.get(b)
        if ia is not None and ib is not None:
            key = (min(ia, ib), max(ia, ib))
            return [(ia, 0), (ib, 0)], key
        if ia is None:
            a, b, ia = b, a, ib
        assert ia is not None, "a robot collision handler saw no robot shape"
        kind = _KIND_OF_TYPE[b.collision_type]
        return [(ia, kind)], (ia, id(b))

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        members, key = self._members(arbiter)
        state = self._pairs.setdefault(key, _PairState())
        if state.touching == 0:
            if self.time - state.last_separate >= self.debounce:
                for robot, kind in members:
                    self.new_events[robot, kind] += 1
                    self.totals[robot, kind] += 1
            for robot, kind in members:
                self.touching[robot, kind] += 1
            state.begin_time = self.time
        state.touching += 1

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        members, key = self._members(arbiter)
        state = self._pairs.get(key)
        if state is None or state.touching == 0:
            return
        state.touching -= 1
        if state.touching == 0:
            state.last_separate = self.time
            for robot, kind in members:
                self.touching[robot, kind] -= 1
