"""The global planner protocol, its result type and the registry that YAML names."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.grid import Cell, OccupancyGrid


@dataclass(frozen=True)
class PlanResult:
    """A global path and how the planner got there.

    Attributes:
        cells: (n, 2) int array of grid cells (ix, iy), start to goal inclusive.
        points: (n, 2) float array of the cells' world centres, metres.
        length: path length, metres.
        trace: best-so-far cost after each iteration (ACO/GA; one entry for A*).
        mean_trace: iteration-mean cost of the feasible solutions (NaN where none).
        iterations: iterations run.
        wall_time: wall-clock seconds spent planning.
        info: planner-specific diagnostics (ant success rate, ...).
    """

    cells: NDArray[np.int64]
    points: NDArray[np.float64]
    length: float
    trace: NDArray[np.float64]
    mean_trace: NDArray[np.float64]
    iterations: int
    wall_time: float
    info: dict[str, Any] = field(default_factory=dict)


class GlobalPlanner(Protocol):
    """Plans a path on the static occupancy grid."""

    def plan(
        self,
        grid: OccupancyGrid,
        start: Cell,
        goal: Cell,
        rng: np.random.Generator,
        *,
        iterations: int | None = None,
        heuristic_weight: NDArray[np.float64] | None = None,
    ) -> PlanResult:
        """Returns a path from ``start`` to ``goal`` (raises PlanningError if none exists).

        ``iterations`` overrides the iteration budget for this plan (a shorter replan);
        ``heuristic_weight`` multiplies an ACO's η_j for this plan. A planner that has no use
        for one says so in its docstring; the caller's planner object is never changed.
        """
        ...


GLOBAL_PLANNERS: dict[str, Callable[..., GlobalPlanner]] = {}


def register_global_planner(name: str) -> Callable[[type], type]:
    """Class decorator that makes a planner constructible by its YAML name."""

    def deco(cls: type) -> type:
        GLOBAL_PLANNERS[name] = cls
        return cls

    return deco


def make_global_planner(name: str, **params: Any) -> GlobalPlanner:
    """Builds a registered global planner.

    Args:
        name: registry key (``"astar"``, ``"aco"``, ``"ga"``).
        **params: constructor parameters.

    Returns:
        The planner.

    Raises:
        ConfigError: for an unknown name.
    """
    if name not in GLOBAL_PLANNERS:
        raise ConfigError(
            f"unknown global planner {name!r}; choose one of {sorted(GLOBAL_PLANNERS)}"
        )
    return GLOBAL_PLANNERS[name](**params)
