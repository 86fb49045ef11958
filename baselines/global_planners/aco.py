"""Ant colony global planner: eqs (11)-(13) of the paper as read in docs/algorithms.md §2-§3.1.

Each of K iterations sends M ants from the start. An ant at cell i moves to a free 8-neighbour j
that is not in its tabu list (cells it has visited) with probability (eq 11)

    P_ij = τ_ij^α η_ij^β / Σ_{s ∈ allowed(i)} τ_is^α η_is^β,

uniformly when the sum underflows to 0. The heuristic (eq 12) is ``"edge"`` (literal
η_ij = 1/D_ij), ``"goal"`` (η_j = 1/d_E(j, goal), η = 100 at the goal; the default, as the
classic MATLAB grid ACO) or ``"edge_goal"`` (1/(D_ij + d_E(j, goal))), optionally multiplied per
cell by a ``heuristic_weight`` map (the improved ACO-DWA's static gap term). An ant with no
allowed move rolls back one cell and keeps the dead cell tabu. After all ants have walked, the
pheromone evaporates once and the successful ants deposit (eq 13 with the evaporation law the
paper omits): τ_ij ← (1 − ρ)τ_ij + Σ_m Δτ_ij^m, with Δτ = Q/L_m (``"cycle"``, default) or the
literal Q/D_ij (``"quantity"``) on both directions of each edge of ant m's path. Optional elite
ants add e·Q/L_best on the best path; optional MMAS bounds clamp τ to [τ_min, τ_max].

The walks run in a numba kernel (:func:`_aco_kernel`) driven by an in-kernel xorshift64* stream
seeded from the ``np.random.Generator`` passed to :meth:`AntColonyPlanner.plan`;
:func:`aco_reference` is the same algorithm in plain Python and numpy, used by the tests and the
benchmark (``backend="python"``).

References: Dorigo, Maniezzo, Colorni (1996) Ant System; Stützle & Hoos (2000) MMAS.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from acodwa_env.errors import PlanningError
from acodwa_env.grid import MOVES, Cell, OccupancyGrid
from acodwa_env.metrics import convergence_iteration, grid_turns, stagnation_iteration
from baselines.global_planners.aco_reference import aco_reference
from baselines.global_planners.astar import check_task
from baselines.global_planners.base import PlanResult, register_global_planner
from baselines.global_planners.params import require, require_choice, require_int, require_number

HEURISTICS = ("edge", "goal", "edge_goal")
DEPOSITS = ("cycle", "quantity")
PHEROMONE_INITS = ("uniform", "goal_directed")
#: Index of the reverse move of each of the 8 ``MOVES``.
ETA_AT_GOAL = 100.0


@njit(cache=True)
def _uniform(state: NDArray[np.uint64]) -> float:  # pragma: no cover - compiled
    """xorshift64* (Vigna 2016): one uniform draw in [0, 1) from a 1-element state array."""
    x = state[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    state[0] = x
    return float((x * np.uint64(2685821657736338717)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _walk(  # pragma: no cover - compiled
    start, goal, nbr, weight, stamp, mark, path, dirs, max_steps, rollback, state
):
    # One ant, eq (11): roulette over allowed(i) = free neighbours not in the tabu list
    # (stamp == mark). Returns the path's node count, or -1 if the ant failed.
    n = 1
    path[0] = start
    stamp[start] = mark
    cur = start
    steps = 0
    while cur != goal:
        if steps >= max_steps:
            return -1
        steps += 1
        total = 0.0
        cnt = 0
        for d in range(8):
            j = nbr[cur, d]
            if j >= 0 and stamp[j] != mark:
                cnt += 1
                total += weight[cur, d]
        if cnt == 0:
            if not rollback or n == 1:
                return -1
            n -= 1  # roll back; the dead cell stays tabu
            cur = path[n - 1]
            continue
        u = _uniform(state)
        pick = -1
        if total > 0.0 and total < np.inf:
            r = u * total
            acc = 0.0
            for d in range(8):
                j = nbr[cur, d]
                if j >= 0 and stamp[j] != mark:
                    acc += weight[cur, d]
                    pick = d
                    if acc >= r:
                        break
        else:
            k = min(int(u * cnt), cnt - 1)
            for d in range(8):
                j = nbr[cur, d]
                if j >= 0 and stamp[j] != mark:
                    pick = d
                    if k == 0:
                        break
                    k -= 1
        cur = nbr[cur, pick]
        stamp[cur] = mark
        path[n] = cur
        dirs[n] = pick
        n += 1
    return n


@njit(cache=True)
def _shortcut(path, dirs, n, nbr, where, wstamp, mark):  # pragma: no cover - compiled
    # Local search on one ant's path (in place): from each kept cell, jump to the farthest
    # later path cell that is one legal move away. Returns the new node count.
    for k in range(n):
        where[path[k]] = k
        wstamp[path[k]] = mark
    i = 0
    m = 1
    while i < n - 1:
        c = path[i]
        best = i + 1
        best_d = dirs[i + 1]
        for d in range(8):
            j = nbr[c, d]
            if j >= 0 and wstamp[j] == mark and where[j] > best:
                best = where[j]
                best_d = d
        path[m] = path[best]
        dirs[m] = best_d
        m += 1
        i = best
    return m


@njit(cache=True)
def _aco_kernel(  # pragma: no cover - compiled
    start, goal, nbr, costs, etab, tau, n_ants, n_iter, alpha, rho, q, quantity, rollback,
    max_steps, tau_min, tau_max, n_elite, shortcut, seed, trace, mean_trace, best_path,
    best_dirs,
):  # fmt: skip
    n_cells = nbr.shape[0]
    state = np.full(1, seed, dtype=np.uint64)
    stamp = np.zeros(n_cells, dtype=np.int64)
    where = np.zeros(n_cells, dtype=np.int64)
    wstamp = np.zeros(n_cells, dtype=np.int64)
    path = np.empty(max_steps + 1, dtype=np.int64)
    dirs = np.empty(max_steps + 1, dtype=np.int64)
    delta = np.zeros_like(tau)
    weight = np.empty_like(tau)
    rev = np.array([1, 0, 3, 2, 7, 6, 5, 4])
    best_len = np.inf
    best_n = 0
    n_success = 0
    mark = 0
    for it in range(n_iter):
        if alpha == 1.0:
            weight[:] = tau * etab
        else:
            weight[:] = tau**alpha * etab
        delta[:] = 0.0
        s = 0.0
        ok = 0
        for _ in range(n_ants):
            mark += 1
            n = _walk(start, goal, nbr, weight, stamp, mark, path, dirs, max_steps, rollback, state)
            if n < 0:
                continue
            if shortcut:
                n = _shortcut(path, dirs, n, nbr, where, wstamp, mark)
            length = 0.0
            for k in range(1, n):
                length += costs[dirs[k]]
            ok += 1
            s += length
            for k in range(1, n):
                d = dirs[k]
                amount = q / costs[d] if quantity else q / length
                delta[path[k - 1], d] += amount
                delta[path[k], rev[d]] += amount
            if length < best_len:
                best_len = length
                best_n = n
                best_path[:n] = path[:n]
                best_dirs[:n] = dirs[:n]
        n_success += ok
        if n_elite > 0 and best_n > 0:
            for k in range(1, best_n):
                d = best_dirs[k]
                delta[best_path[k - 1], d] += n_elite * q / best_len
                delta[best_path[k], rev[d]] += n_elite * q / best_len
        tau *= 1.0 - rho
        tau += delta
        if tau_max > 0.0:
            np.clip(tau, tau_min, tau_max, tau)
        trace[it] = best_len
        mean_trace[it] = s / ok if ok > 0 else np.nan
    return best_n, n_success


@register_global_planner("aco")
class AntColonyPlanner:
    """Ant colony planner on the occupancy grid (eqs 11-13).

    Args:
        n_ants: ants per iteration, M (> 0).
        n_iterations: iterations, K (> 0); the paper runs 800.
        alpha: pheromone exponent α (≥ 0).
        beta: heuristic exponent β (≥ 0).
        rho: evaporation rate ρ in (0, 1].
        q: deposit constant Q (> 0).
        tau0: initial pheromone τ0 (> 0).
        heuristic: eq (12) reading, one of ``HEURISTICS``.
        deposit: eq (13) reading, one of ``DEPOSITS``.
        rollback: on a dead end pop the last cell (kept tabu) instead of discarding the ant.
        shortcut: local search on every ant's path before its length and deposit (eq 13):
            from each kept cell jump to the farthest later path cell one legal move away.
            Removes the detours that roll-back and a strong goal heuristic leave (a step into
            a dead end and back); every jump shortens the path.
        max_steps: moves (roll-backs included) an ant may make; default 2 × free cells, enough
            for a complete randomised depth-first search.
        allow_corner_cutting: allow diagonal moves past a blocked orthogonal cell (classic
            MATLAB convention); the default forbids them.
        tau_min: MMAS lower bound (with ``tau_max``; both None = no clamp).
        tau_max: MMAS upper bound.
        n_elite: elite weight e: the best-so-far path gets e·Q/L_best each iteration (0 = off).
        pheromone_init: ``"uniform"`` (τ0 everywhere) or ``"goal_directed"`` (improved-ACO
            initialisation, τ_ij = τ0·(1 + init_gain·max(0, (d_E(i,g) − d_E(j,g))/D_ij))).
        init_gain: strength of the goal-directed initialisation (≥ 0).
        heuristic_weight: optional (height, width) array of factors ≥ 0 multiplying η_j per
            destination cell (hook for the ACO-DWA static gap heuristic).
        backend: ``"numba"`` (compiled kernel) or ``"python"`` (:func:`aco_reference`).

    Raises:
        ConfigError: for any invalid value, naming it.
    """

    def __init__(
        self,
        *,
        n_ants: int = 50,
        n_iterations: int = 800,
        alpha: float = 1.0,
        beta: float = 7.0,
        rho: float = 0.3,
        q: float = 1.0,
        tau0: float = 8.0,
        heuristic: str = "goal",
        deposit: str = "cycle",
        rollback: bool = True,
        shortcut: bool = False,
        max_steps: int | None = None,
        allow_corner_cutting: bool = False,
        tau_min: float | None = None,
        tau_max: float | None = None,
        n_elite: float = 0.0,
        pheromone_init: str = "uniform",
        init_gain: float = 1.0,
        heuristic_weight: NDArray[np.float64] | None = None,
        backend: str = "numba",
    ) -> None:
        require_int(n_ants=n_ants, n_iterations=n_iterations)
        require_number(lambda v: v >= 0, ">= 0", alpha=alpha, beta=beta, init_gain=init_gain)
        require_number(lambda v: v >= 0, ">= 0", n_elite=n_elite)
        require_number(lambda v: v > 0, "> 0", q=q, tau0=tau0)
        require_number(lambda v: 0 < v <= 1, "in (0, 1] (evaporation rate)", rho=rho)
        require_choice(heuristic=(heuristic, HEURISTICS), deposit=(deposit, DEPOSITS))
        require_choice(pheromone_init=(pheromone_init, PHEROMONE_INITS))
        require_choice(backend=(backend, ("numba", "python")))
        if max_steps is not None:
            require_int(max_steps=max_steps)
        require(
            (tau_min is None) == (tau_max is None) and (tau_min is None or 0 < tau_min < tau_max),  # type: ignore[operator]
            f"MMAS bounds need 0 < tau_min < tau_max (or both None), got {tau_min!r}, {tau_max!r}",
        )
        self.params: dict[str, Any] = dict(
            n_ants=int(n_ants), n_iterations=int(n_iterations), alpha=float(alpha),
            beta=float(beta), rho=float(rho), q=float(q), tau0=float(tau0), heuristic=heuristic,
            deposit=deposit, rollback=bool(rollback), shortcut=bool(shortcut), max_steps=max_steps,
            allow_corner_cutting=bool(allow_corner_cutting),
            tau_min=0.0 if tau_min is None else float(tau_min),
            tau_max=0.0 if tau_max is None else float(tau_max), n_elite=float(n_elite),
            pheromone_init=pheromone_init, init_gain=float(init_gain), backend=backend,
        )  # fmt: skip
        self.heuristic_weight = None
        if heuristic_weight is not None:
            hw = np.asarray(heuristic_weight, dtype=np.float64)
            require(
                hw.ndim == 2 and bool(np.all(np.isfinite(hw))) and bool(np.all(hw >= 0)),
                "heuristic_weight must be a 2-D (height, width) array of finite values >= 0",
            )
            self.heuristic_weight = hw

    def edge_tables(
        self, grid: OccupancyGrid, goal: Cell, heuristic_weight: NDArray[np.float64] | None = None
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Neighbour table, move lengths D_ij, η_ij^β (eq 12) and the initial τ_ij.

        Args:
            grid: the occupancy grid.
            goal: goal cell.
            heuristic_weight: factors on η_j for this plan (default: the constructor's).

        Returns:
            ``(nbr, costs, etab, tau)`` with shapes (N, 8), (8,), (N, 8), (N, 8).
        """
        p = self.params
        nbr = grid.neighbour_table(allow_corner_cutting=p["allow_corner_cutting"])
        costs = np.array([m[2] for m in MOVES]) * grid.resolution
        iy, ix = np.divmod(np.arange(nbr.shape[0]), grid.width)
        d_goal = np.hypot(ix - goal[0], iy - goal[1]) * grid.resolution
        valid = nbr >= 0
        d_j = d_goal[np.where(valid, nbr, 0)]
        if p["heuristic"] == "goal":
            eta = np.where(d_j > 0, 1.0 / np.maximum(d_j, 1e-300), ETA_AT_GOAL)
        elif p["heuristic"] == "edge":
            eta = np.broadcast_to(1.0 / costs, nbr.shape)
        else:
            eta = 1.0 / (costs + d_j)
        weight = self.heuristic_weight if heuristic_weight is None else heuristic_weight
        if weight is not None:
            require(
                weight.shape == grid.occupied.shape,
                f"heuristic_weight has shape {weight.shape}, the grid is "
                f"{grid.occupied.shape} (height, width)",
            )
            eta = eta * weight.ravel()[np.where(valid, nbr, 0)]
        etab = np.where(valid, eta ** p["beta"], 0.0)
        tau = np.full(nbr.shape, p["tau0"])
        if p["pheromone_init"] == "goal_directed":
            progress = np.clip((d_goal[:, None] - d_j) / costs, 0.0, 1.0)
            tau *= 1.0 + p["init_gain"] * np.where(valid, progress, 0.0)
        return nbr, costs, etab, tau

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
        """Runs the colony.

        Args:
            grid: the static occupancy grid.
            start: start cell (ix, iy).
            goal: goal cell (ix, iy).
            rng: the random generator (the same seed gives the same path).
            iterations: this plan's K (default ``n_iterations``), e.g. a shorter replan.
            heuristic_weight: this plan's factors on η_j (default: the constructor's).

        Returns:
            The best path found, with ``trace`` (best-so-far length per iteration, inf before
            the first success), ``mean_trace`` and ``info`` (``convergence_iteration``,
            ``stagnation_iteration``, ``ant_success_rate``, ``turns``, ...).

        Raises:
            PlanningError: if start or goal is blocked, the goal is enclosed, or no ant reached
                the goal.
        """
        t0 = time.perf_counter()
        start, goal = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
        p = dict(self.params)
        if iterations is not None:
            require_int(iterations=iterations)
            p["n_iterations"] = int(iterations)
        nbr, costs, etab, tau = self.edge_tables(grid, goal, heuristic_weight)
        check_task(grid, start, goal, nbr)
        if p["max_steps"] is None:
            p["max_steps"] = 2 * int((~grid.occupied).sum())
        s, g, k = (
            start[1] * grid.width + start[0],
            goal[1] * grid.width + goal[0],
            p["n_iterations"],
        )
        if p["backend"] == "python":
            best, trace, mean_trace, n_success = aco_reference(s, g, nbr, costs, etab, tau, p, rng)
        else:
            trace, mean_trace = np.empty(k), np.empty(k)
            best_path = np.empty(p["max_steps"] + 1, dtype=np.int64)
            best_dirs = np.empty_like(best_path)
            n_best, n_success = _aco_kernel(
                s, g, nbr, costs, etab, tau, p["n_ants"], k, p["alpha"], p["rho"], p["q"],
                p["deposit"] == "quantity", p["rollback"], p["max_steps"], p["tau_min"],
                p["tau_max"], p["n_elite"], p["shortcut"], np.uint64(rng.integers(1, 2**63 - 1)),
                trace, mean_trace, best_path, best_dirs,
            )  # fmt: skip
            best = best_path[:n_best].tolist()
        wall = time.perf_counter() - t0
        if not best:
            raise PlanningError(
                f"no ant reached goal {goal} from {start} in {k} iterations of {p['n_ants']} ants; "
                "raise max_steps or enable rollback"
            )
        cells = np.array([(c % grid.width, c // grid.width) for c in best], dtype=np.int64)
        k_conv = convergence_iteration(trace)
        return PlanResult(
            cells=cells,
            points=grid.cells_to_world(cells),
            length=float(trace[-1]),
            trace=trace,
            mean_trace=mean_trace,
            iterations=k,
            wall_time=wall,
            info={
                "convergence_iteration": k_conv,
                "stagnation_iteration": stagnation_iteration(trace, 50),
                "ant_success_rate": n_success / (k * p["n_ants"]),
                "turns": grid_turns(cells),
                "time_to_convergence": wall * (k_conv or k) / k,
                "backend": p["backend"],
            },
        )
