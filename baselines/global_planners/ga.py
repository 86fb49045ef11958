"""Genetic-algorithm global planner on the occupancy grid (docs/algorithms.md §2.5).

The paper compares against a GA but never defines it; this is the usual grid design.

- **Chromosome**: a variable-length sequence of free cells from start to goal, consecutive genes
  8-adjacent without corner cutting.
- **Initialisation**: goal-biased random walks with a tabu list and roll-back, P(j) ∝
  (1 + d_E(j, goal))^−b_init, always feasible.
- **Selection**: tournament of k; **elitism**: the best ``n_elite`` survive unchanged.
- **Crossover** (probability p_c): single point at a common node (a uniformly chosen cell that
  both parents visit); the tails are swapped, so feasibility is preserved. No common node: the
  parents are copied.
- **Mutation** (probability p_m): re-route the sub-path between two genes i < j (j − i ≤
  ``max_span``) by a random walk biased towards gene j (exponent b_mut).
- **Repair**: loop removal (a repeated cell truncates the path between its occurrences), then
  the deletion operator (drop gene k when genes k−1 and k+1 are adjacent) and a node
  replacement (swap gene k for a common neighbour of k−1 and k+1 with a shorter two-step cost).
- **Fitness** (minimised): f = L + w_T·T, L the length in metres, T the number of turns (§4.3).

The convergence trace is the best-so-far fitness per generation (C* of §4.7). Everything runs in
one numba kernel with the xorshift64* stream of :mod:`baselines.global_planners.aco`, seeded
from the generator passed to :meth:`GeneticPlanner.plan`. Setting ``NUMBA_DISABLE_JIT=1`` runs
the identical code as plain Python (the benchmark's reference).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.geometry import path_length
from acodwa_env.grid import MOVES, Cell, OccupancyGrid
from acodwa_env.metrics import convergence_iteration, grid_turns, stagnation_iteration
from baselines.global_planners.aco import _uniform
from baselines.global_planners.astar import check_task
from baselines.global_planners.base import PlanResult, register_global_planner
from baselines.global_planners.params import require_int, require_number


@njit(cache=True)
def _direction(nbr, a, b):  # pragma: no cover - compiled
    for d in range(8):
        if nbr[a, d] == b:
            return d
    return -1


@njit(cache=True)
def _biased_walk(  # pragma: no cover - compiled
    src, dst, nbr, width, bias, stamp, mark, out, max_steps, w, state
):
    # Random walk src -> dst, tabu (stamp == mark), roll-back; P(j) ∝ (1 + d(j, dst))^-bias.
    n = 1
    out[0] = src
    stamp[src] = mark
    cur = src
    dx0, dy0 = dst % width, dst // width
    for _ in range(max_steps):
        if cur == dst:
            return n
        total = 0.0
        for d in range(8):
            j = nbr[cur, d]
            w[d] = 0.0
            if j >= 0 and stamp[j] != mark:
                w[d] = (1.0 + math.hypot(j % width - dx0, j // width - dy0)) ** -bias
                total += w[d]
        if total == 0.0:
            if n == 1:
                return -1
            n -= 1
            cur = out[n - 1]
            continue
        r = _uniform(state) * total
        acc = 0.0
        pick = -1
        for d in range(8):
            if w[d] > 0.0:
                acc += w[d]
                pick = d
                if acc >= r:
                    break
        cur = nbr[cur, pick]
        stamp[cur] = mark
        out[n] = cur
        n += 1
    return n if cur == dst else -1


@njit(cache=True)
def _remove_loops(path, n, pos):  # pragma: no cover - compiled
    m = 0
    for k in range(n):
        c = path[k]
        p = pos[c]
        if p >= 0:
            for t in range(p + 1, m):
                pos[path[t]] = -1
            m = p + 1
        else:
            path[m] = c
            pos[c] = m
            m += 1
    for t in range(m):
        pos[path[t]] = -1
    return m


@njit(cache=True)
def _shortcut(path, n, nbr, costs):  # pragma: no cover - compiled
    changed = True
    while changed:
        changed = False
        k = 1
        while k < n - 1:
            a, b, c = path[k - 1], path[k], path[k + 1]
            if _direction(nbr, a, c) >= 0:  # deletion operator
                path[k : n - 1] = path[k + 1 : n]
                n -= 1
                changed = True
                continue
            best = costs[_direction(nbr, a, b)] + costs[_direction(nbr, b, c)] - 1e-9
            pick = -1
            for d in range(8):
                m = nbr[a, d]
                if m >= 0 and m != b:
                    dm = _direction(nbr, m, c)
                    if dm >= 0 and costs[d] + costs[dm] < best:
                        best = costs[d] + costs[dm]
                        pick = m
            if pick >= 0:  # node replacement
                path[k] = pick
                changed = True
            k += 1
    return n


@njit(cache=True)
def _repair(path, n, nbr, costs, pos):  # pragma: no cover - compiled
    n = _remove_loops(path, n, pos)
    n = _shortcut(path, n, nbr, costs)
    return _remove_loops(path, n, pos)


@njit(cache=True)
def _fitness(path, n, nbr, costs, w_turn):  # pragma: no cover - compiled
    length = 0.0
    turns = 0
    prev = -1
    for k in range(1, n):
        d = _direction(nbr, path[k - 1], path[k])
        length += costs[d]
        if prev >= 0 and d != prev:
            turns += 1
        prev = d
    return length + w_turn * turns, length


@njit(cache=True)
def _tournament(fit, k, state):  # pragma: no cover - compiled
    best = -1
    for _ in range(k):
        i = min(int(_uniform(state) * fit.size), fit.size - 1)
        if best < 0 or fit[i] < fit[best]:
            best = i
    return best


@njit(cache=True)
def _ga_kernel(  # pragma: no cover - compiled
    start, goal, nbr, costs, width, pop_size, n_gen, pc, pm, w_turn, k_tour, n_elite,
    init_bias, mut_bias, max_span, seed, trace, mean_trace, best_out,
):  # fmt: skip
    n_cells = nbr.shape[0]
    cap = 3 * n_cells + 3
    state = np.full(1, seed, dtype=np.uint64)
    stamp = np.zeros(n_cells, dtype=np.int64)
    pos = np.full(n_cells, -1, dtype=np.int64)
    w = np.empty(8)
    walk = np.empty(cap, dtype=np.int64)
    pop = np.empty((pop_size, cap), dtype=np.int64)
    new = np.empty_like(pop)
    lens = np.empty(pop_size, dtype=np.int64)
    new_lens = np.empty_like(lens)
    fit = np.empty(pop_size)
    new_fit = np.empty(pop_size)
    kids = np.empty((2, cap), dtype=np.int64)
    kid_lens = np.empty(2, dtype=np.int64)
    mark = 0
    best_fit, best_n = np.inf, 0
    for i in range(pop_size):
        mark += 1
        n = _biased_walk(
            start, goal, nbr, width, init_bias, stamp, mark, walk, 2 * n_cells, w, state
        )
        if n < 0:
            return 0
        n = _repair(walk, n, nbr, costs, pos)
        pop[i, :n] = walk[:n]
        lens[i] = n
        fit[i] = _fitness(walk, n, nbr, costs, w_turn)[0]
    for gen in range(n_gen):
        order = np.argsort(fit)
        for e in range(n_elite):
            new[e, : lens[order[e]]] = pop[order[e], : lens[order[e]]]
            new_lens[e], new_fit[e] = lens[order[e]], fit[order[e]]
        cnt = n_elite
        while cnt < pop_size:
            a, b = _tournament(fit, k_tour, state), _tournament(fit, k_tour, state)
            na, nb = lens[a], lens[b]
            ka, kb = -1, -1
            if _uniform(state) < pc:  # common-node crossover
                for t in range(1, na - 1):
                    pos[pop[a, t]] = t
                n_common = 0
                for t in range(1, nb - 1):
                    if pos[pop[b, t]] >= 0:
                        n_common += 1
                if n_common > 0:
                    pick = min(int(_uniform(state) * n_common), n_common - 1)
                    for t in range(1, nb - 1):
                        if pos[pop[b, t]] >= 0:
                            if pick == 0:
                                kb, ka = t, pos[pop[b, t]]
                                break
                            pick -= 1
                for t in range(1, na - 1):
                    pos[pop[a, t]] = -1
            if ka >= 0:
                kids[0, :ka] = pop[a, :ka]
                kids[0, ka : ka + nb - kb] = pop[b, kb:nb]
                kid_lens[0] = ka + nb - kb
                kids[1, :kb] = pop[b, :kb]
                kids[1, kb : kb + na - ka] = pop[a, ka:na]
                kid_lens[1] = kb + na - ka
            else:
                kids[0, :na], kids[1, :nb] = pop[a, :na], pop[b, :nb]
                kid_lens[0], kid_lens[1] = na, nb
            for c in range(2):
                if cnt >= pop_size:
                    break
                kid, n = kids[c], kid_lens[c]
                if n >= 3 and _uniform(state) < pm:  # re-route mutation
                    i = min(int(_uniform(state) * (n - 2)), n - 3)
                    hi = min(n - 1, i + max_span)
                    j = i + 2 + min(int(_uniform(state) * (hi - i - 1)), hi - i - 2)
                    mark += 1
                    nw = _biased_walk(
                        kid[i],
                        kid[j],
                        nbr,
                        width,
                        mut_bias,
                        stamp,
                        mark,
                        walk,
                        4 * max_span,
                        w,
                        state,
                    )
                    if nw > 0:
                        tail = kid[j + 1 : n].copy()
                        kid[i : i + nw] = walk[:nw]
                        kid[i + nw : i + nw + tail.size] = tail
                        n = i + nw + tail.size
                n = _repair(kid, n, nbr, costs, pos)
                new[cnt, :n] = kid[:n]
                new_lens[cnt] = n
                new_fit[cnt] = _fitness(kid, n, nbr, costs, w_turn)[0]
                cnt += 1
        pop, new = new, pop
        lens, new_lens = new_lens, lens
        fit, new_fit = new_fit, fit
        i = np.argmin(fit)
        if fit[i] < best_fit - 1e-12:
            best_fit, best_n = fit[i], lens[i]
            best_out[:best_n] = pop[i, :best_n]
        trace[gen] = best_fit
        mean_trace[gen] = fit.mean()
    return best_n


@register_global_planner("ga")
class GeneticPlanner:
    """Genetic-algorithm planner (docs/algorithms.md §2.5); the paper runs 800 generations.

    Args:
        pop_size: population size (> 1).
        n_generations: generations (> 0).
        crossover_rate: p_c in [0, 1].
        mutation_rate: p_m in [0, 1].
        turn_weight: w_T, metres of fitness per turn (≥ 0).
        tournament_size: k of the tournament selection (> 0).
        n_elite: individuals copied unchanged each generation (0 ≤ n_elite < pop_size).
        init_bias: goal bias exponent of the initial random walks (≥ 0; 0 = unbiased).
        mutation_bias: target bias exponent of the re-routing walks (≥ 0).
        max_span: most genes a mutation re-routes (≥ 2).

    Raises:
        ConfigError: for any invalid value, naming it.
    """

    def __init__(
        self,
        *,
        pop_size: int = 50,
        n_generations: int = 800,
        crossover_rate: float = 0.8,
        mutation_rate: float = 0.2,
        turn_weight: float = 0.5,
        tournament_size: int = 3,
        n_elite: int = 2,
        init_bias: float = 1.5,
        mutation_bias: float = 4.0,
        max_span: int = 12,
    ) -> None:
        require_int(pop_size=pop_size, n_generations=n_generations)
        require_int(tournament_size=tournament_size, max_span=max_span)
        unit = lambda v: 0 <= v <= 1  # noqa: E731
        require_number(
            unit, "in [0, 1]", crossover_rate=crossover_rate, mutation_rate=mutation_rate
        )
        require_number(lambda v: v >= 0, ">= 0", turn_weight=turn_weight, init_bias=init_bias)
        require_number(lambda v: v >= 0, ">= 0", mutation_bias=mutation_bias)
        require_number(lambda v: v > 1, "> 1", pop_size=pop_size)
        require_number(lambda v: v >= 2, ">= 2", max_span=max_span)
        require_number(
            lambda v: 0 <= v < pop_size and v == int(v),
            f"integer in [0, {pop_size})",
            n_elite=n_elite,
        )
        self.params = dict(
            pop_size=int(pop_size), n_generations=int(n_generations),
            crossover_rate=float(crossover_rate), mutation_rate=float(mutation_rate),
            turn_weight=float(turn_weight), tournament_size=int(tournament_size),
            n_elite=int(n_elite), init_bias=float(init_bias), mutation_bias=float(mutation_bias),
            max_span=int(max_span),
        )  # fmt: skip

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
        """Evolves a path.

        Args:
            grid: the static occupancy grid.
            start: start cell (ix, iy).
            goal: goal cell (ix, iy).
            rng: the random generator (the same seed gives the same path).
            iterations: this plan's generations (default ``n_generations``).
            heuristic_weight: not supported (the GA has no heuristic); must be None.

        Returns:
            The fittest path; ``trace`` is the best-so-far fitness L + w_T·T per generation,
            ``mean_trace`` the population-mean fitness, ``info`` holds ``convergence_iteration``,
            ``stagnation_iteration``, ``turns`` and ``fitness``.

        Raises:
            PlanningError: if start or goal is blocked or the goal is enclosed.
        """
        t0 = time.perf_counter()
        p = self.params
        start, goal = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
        nbr = grid.neighbour_table()
        check_task(grid, start, goal, nbr)
        costs = np.array([m[2] for m in MOVES]) * grid.resolution
        if heuristic_weight is not None:
            raise ConfigError("the GA has no heuristic to weight; heuristic_weight is ACO's")
        if iterations is not None:
            require_int(iterations=iterations)
        k = int(p["n_generations"] if iterations is None else iterations)
        trace, mean_trace = np.empty(k), np.empty(k)
        best = np.empty(3 * nbr.shape[0] + 3, dtype=np.int64)
        n = _ga_kernel(
            start[1] * grid.width + start[0], goal[1] * grid.width + goal[0], nbr, costs,
            grid.width, p["pop_size"], k, p["crossover_rate"], p["mutation_rate"],
            p["turn_weight"], p["tournament_size"], p["n_elite"], p["init_bias"],
            p["mutation_bias"], p["max_span"], np.uint64(rng.integers(1, 2**63 - 1)), trace,
            mean_trace, best,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        if n <= 0:
            raise PlanningError(f"GA found no initial path from {start} to {goal}")
        flat = best[:n]
        cells = np.stack([flat % grid.width, flat // grid.width], axis=1).astype(np.int64)
        k_conv = convergence_iteration(trace)
        return PlanResult(
            cells=cells,
            points=grid.cells_to_world(cells),
            length=path_length(cells, grid.resolution),
            trace=trace,
            mean_trace=mean_trace,
            iterations=k,
            wall_time=wall,
            info={
                "convergence_iteration": k_conv,
                "stagnation_iteration": stagnation_iteration(trace, 50),
                "turns": grid_turns(cells),
                "fitness": float(trace[-1]),
                "time_to_convergence": wall * (k_conv or k) / k,
            },
        )
