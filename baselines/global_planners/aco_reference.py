"""Plain-Python reference of the ant colony kernel (tests and the benchmark's speed ratio).

Same algorithm as :func:`baselines.global_planners.aco._aco_kernel` (eqs 11-13 with roll-back),
driven by numpy's random stream instead of the kernel's xorshift64*.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

REVERSE = np.array([1, 0, 3, 2, 7, 6, 5, 4], dtype=np.int64)


def aco_reference(
    start: int,
    goal: int,
    nbr: NDArray[np.int64],
    costs: NDArray[np.float64],
    etab: NDArray[np.float64],
    tau: NDArray[np.float64],
    params: dict[str, Any],
    rng: np.random.Generator,
) -> tuple[list[int], NDArray[np.float64], NDArray[np.float64], int]:
    """Plain-Python reference of :func:`_aco_kernel` (same algorithm, numpy's random stream).

    Args:
        start: flat start index.
        goal: flat goal index.
        nbr: (N, 8) neighbour table (-1 = no move).
        costs: (8,) move lengths, metres.
        etab: (N, 8) η^β per directed edge.
        tau: (N, 8) initial pheromone (updated in place).
        params: the planner's parameters (``n_ants``, ``n_iterations``, ``alpha``, ...).
        rng: random generator.

    Returns:
        Best path (flat indices), best-so-far trace, iteration-mean trace, successful ants.
    """
    p = params
    best: list[int] = []
    best_dirs: list[int] = []
    best_len = math.inf
    trace = np.empty(p["n_iterations"])
    mean_trace = np.empty(p["n_iterations"])
    n_success = 0
    for it in range(p["n_iterations"]):
        weight = tau ** p["alpha"] * etab
        delta = np.zeros_like(tau)
        lengths = []
        for _ in range(p["n_ants"]):
            path, dirs, tabu, steps = [start], [-1], {start}, 0
            while path[-1] != goal and steps < p["max_steps"]:
                steps += 1
                i = path[-1]
                allowed = [d for d in range(8) if nbr[i, d] >= 0 and nbr[i, d] not in tabu]
                if not allowed:
                    if not p["rollback"] or len(path) == 1:
                        break
                    path.pop()  # roll back; the dead cell stays in the tabu set
                    dirs.pop()
                    continue
                w = weight[i, allowed]
                total = w.sum()
                if total > 0 and np.isfinite(total):  # eq (11)
                    d = allowed[int(rng.choice(len(allowed), p=w / total))]
                else:
                    d = allowed[int(rng.integers(len(allowed)))]
                path.append(int(nbr[i, d]))
                dirs.append(d)
                tabu.add(path[-1])
            if path[-1] != goal:
                continue
            if p.get("shortcut"):
                path, dirs = shortcut_path(path, dirs, nbr)
            length = float(sum(costs[d] for d in dirs[1:]))
            lengths.append(length)
            for k in range(1, len(path)):  # eq (13)
                d = dirs[k]
                amount = p["q"] / costs[d] if p["deposit"] == "quantity" else p["q"] / length
                delta[path[k - 1], d] += amount
                delta[path[k], REVERSE[d]] += amount
            if length < best_len:
                best_len, best, best_dirs = length, list(path), list(dirs)
        n_success += len(lengths)
        for k in range(1, len(best) if p["n_elite"] > 0 else 0):
            d = best_dirs[k]
            delta[best[k - 1], d] += p["n_elite"] * p["q"] / best_len
            delta[best[k], REVERSE[d]] += p["n_elite"] * p["q"] / best_len
        tau *= 1.0 - p["rho"]
        tau += delta
        if p["tau_max"] > 0:
            np.clip(tau, p["tau_min"], p["tau_max"], out=tau)
        trace[it] = best_len
        mean_trace[it] = np.mean(lengths) if lengths else np.nan
    return best, trace, mean_trace, n_success


def shortcut_path(
    path: list[int], dirs: list[int], nbr: NDArray[np.int64]
) -> tuple[list[int], list[int]]:
    """From each kept cell, jump to the farthest later path cell one legal move away."""
    where = {c: k for k, c in enumerate(path)}
    out, out_dirs, i = [path[0]], [-1], 0
    while i < len(path) - 1:
        best, best_d = i + 1, dirs[i + 1]
        for d in range(8):
            j = int(nbr[path[i], d])
            if j >= 0 and where.get(j, -1) > best:
                best, best_d = where[j], d
        out.append(path[best])
        out_dirs.append(best_d)
        i = best
    return out, out_dirs
