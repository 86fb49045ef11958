"""Global planners: A*, ACO (eqs 11-13), GA, and the path post-processing (eqs 9-10)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from acodwa_env.errors import ConfigError, PlanningError
from acodwa_env.geometry import path_length
from acodwa_env.layouts import load_layout, parse_ascii
from acodwa_env.metrics import convergence_iteration, stagnation_iteration
from acodwa_env.metrics import grid_turns as count_turns
from baselines.global_planners import (
    GLOBAL_PLANNERS,
    AntColonyPlanner,
    AStarPlanner,
    GeneticPlanner,
    make_global_planner,
)
from baselines.global_planners.aco_reference import shortcut_path
from baselines.global_planners.postprocess import (
    adjust_nodes,
    postprocess_path,
    prune_line_of_sight,
    segment_clearance,
    smooth_chaikin,
    validate_grid_path,
)

TASKS = [
    ("corridor_12x5", (1, 3), (10, 2)),
    ("trap_12x10", (1, 5), (10, 5)),
    ("small_warehouse_12x12", (0, 0), (11, 11)),
    ("paper_30x30", (0, 0), (29, 29)),
]
#: The classic MATLAB 20x20 ACO benchmark map (xuedidi/path_planning@ab93a765, yiqun2.m),
#: first row = top; start top-left, goal bottom-right, corner cutting allowed (G2D.m).
MATLAB_20 = """
......###...........
.##...###...........
.##...###...........
......###...........
......###...........
.###..###...........
.###..###...........
.###..###.####......
.###......####......
..........####......
.......#######......
.......#######......
...........###.####.
...........###.####.
####.......###.####.
####..######........
......######.....##.
..........##.....##.
..........##..#.....
..........##........
"""
ENCLOSED = """
........
..###...
..#.#...
..###...
........
"""


def planners(small: bool) -> list:
    k = 300 if small else 800
    return [
        AStarPlanner(),
        AntColonyPlanner(n_iterations=k),
        GeneticPlanner(n_generations=k, turn_weight=0.0),
    ]


@pytest.mark.parametrize(("name", "start", "goal"), TASKS)
def test_planners_valid_and_near_optimal(name: str, start, goal) -> None:
    grid = load_layout(name).grid
    optimal = grid.astar(start, goal)[1]
    for planner in planners(small=name != "paper_30x30"):
        result = planner.plan(grid, start, goal, np.random.default_rng(0))
        validate_grid_path(grid, result.cells)
        assert tuple(result.cells[0]) == start and tuple(result.cells[-1]) == goal
        assert result.length == pytest.approx(path_length(result.cells), abs=1e-9)
        assert result.length <= 1.05 * optimal + 1e-9, (type(planner).__name__, result.length)
        assert len(result.trace) == result.iterations
        assert np.all(np.diff(result.trace[np.isfinite(result.trace)]) <= 1e-12)
        assert result.info["convergence_iteration"] is not None


def test_escape_from_trap() -> None:
    """Start inside the U trap: A* and GA are near-optimal; traditional ACO is not (see docs)."""
    grid = load_layout("trap_12x10").grid
    start, goal = (6, 4), (11, 4)
    optimal = grid.astar(start, goal)[1]
    ga = GeneticPlanner(n_generations=300, turn_weight=0.0).plan(
        grid, start, goal, np.random.default_rng(0)
    )
    assert ga.length <= 1.05 * optimal
    literal = AntColonyPlanner(n_iterations=300).plan(grid, start, goal, np.random.default_rng(0))
    validate_grid_path(grid, literal.cells)
    # without the shortcut, roll-back keeps the first steps into the dead end and the goal
    # heuristic (beta 7) reinforces that detour: ~13-17 % excess (docs/planners_global.md)
    assert literal.length <= 1.2 * optimal
    for seed in range(5):  # the shipped configuration: with the shortcut local search
        aco = AntColonyPlanner(n_iterations=300, shortcut=True).plan(
            grid, start, goal, np.random.default_rng(seed)
        )
        validate_grid_path(grid, aco.cells)
        assert aco.length <= 1.05 * optimal, (seed, aco.length, optimal)


def test_shortcut_removes_detours_hand_built() -> None:
    """A step into a dead end and back, and a staircase: each is cut to single moves."""
    grid = load_layout("open_10x10").grid
    nbr = grid.neighbour_table()
    w = grid.width
    cells = [(1, 1), (2, 2), (1, 2), (1, 3), (2, 3), (3, 3), (3, 4)]
    path = [y * w + x for x, y in cells]
    move = {(int(nbr[a, d]), a): d for a in range(nbr.shape[0]) for d in range(8) if nbr[a, d] >= 0}
    dirs = [-1] + [move[(b, a)] for a, b in itertools.pairwise(path)]
    out, out_dirs = shortcut_path(path, dirs, nbr)
    assert [(c % w, c // w) for c in out] == [(1, 1), (1, 2), (2, 3), (3, 4)]
    assert all(nbr[a, d] == b for a, b, d in zip(out, out[1:], out_dirs[1:], strict=False))
    assert path_length([(c % w, c // w) for c in out]) < path_length(cells)


def test_default_ga_trades_length_for_turns() -> None:
    grid = load_layout("paper_30x30").grid
    result = GeneticPlanner().plan(grid, (0, 0), (29, 29), np.random.default_rng(0))
    validate_grid_path(grid, result.cells)
    assert result.info["fitness"] == pytest.approx(result.length + 0.5 * result.info["turns"])
    assert result.info["turns"] < AStarPlanner().plan(grid, (0, 0), (29, 29)).info["turns"]


@pytest.mark.parametrize("make", [lambda: AntColonyPlanner(n_iterations=50), GeneticPlanner])
def test_same_seed_same_path(make) -> None:
    grid = load_layout("small_warehouse_12x12").grid
    a = make().plan(grid, (0, 0), (11, 11), np.random.default_rng(7))
    b = make().plan(grid, (0, 0), (11, 11), np.random.default_rng(7))
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_array_equal(a.trace, b.trace)


@pytest.mark.parametrize(
    ("start", "goal", "match"),
    [((0, 0), (3, 2), "enclosed"), ((2, 1), (7, 4), "blocked"), ((0, 0), (2, 1), "blocked")],
)
def test_planners_raise_planning_error(start, goal, match: str) -> None:
    grid = parse_ascii(ENCLOSED).grid
    for planner in (AStarPlanner(), AntColonyPlanner(n_iterations=3), GeneticPlanner()):
        with pytest.raises(PlanningError, match=match):
            planner.plan(grid, start, goal, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("kwargs", "value"),
    [
        ({"n_ants": 0}, "0"),
        ({"n_ants": -3}, "-3"),
        ({"rho": 0.0}, "0.0"),
        ({"rho": 1.5}, "1.5"),
        ({"heuristic": "manhattan"}, "manhattan"),
        ({"deposit": "density"}, "density"),
        ({"tau_min": 1.0, "tau_max": 0.5}, "0.5"),
        ({"heuristic_weight": np.full((3, 3), -1.0)}, "heuristic_weight"),
    ],
)
def test_aco_config_errors_name_the_value(kwargs, value: str) -> None:
    with pytest.raises(ConfigError, match=value):
        AntColonyPlanner(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "value"),
    [({"pop_size": 0}, "0"), ({"mutation_rate": 2.0}, "2.0"), ({"n_elite": 60}, "60")],
)
def test_ga_config_errors_name_the_value(kwargs, value: str) -> None:
    with pytest.raises(ConfigError, match=value):
        GeneticPlanner(**kwargs)


def test_registry() -> None:
    assert {"astar", "aco", "ga"} <= set(GLOBAL_PLANNERS)
    assert isinstance(make_global_planner("aco", n_ants=5), AntColonyPlanner)


def test_turn_count_hand_built() -> None:
    assert count_turns([(0, 0), (1, 0), (2, 0)]) == 0
    assert count_turns([(0, 0), (1, 0), (2, 1), (3, 2)]) == 1  # a 45° change counts
    assert count_turns([(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)]) == 3  # staircase
    assert count_turns([(0, 0), (1, 0), (0, 0)]) == 1  # U-turn counts once
    assert count_turns([(0, 0)]) == 0
    assert path_length([(0, 0), (1, 1), (1, 2)], 0.5) == pytest.approx((2**0.5 + 1) * 0.5)


def test_convergence_and_stagnation_iterations() -> None:
    trace = np.array([np.inf, 10.0, 9.0, 9.0, 8.0, 8.0, 8.0, 8.0])
    assert convergence_iteration(trace) == 5
    assert stagnation_iteration(trace, window=3) == 5
    assert stagnation_iteration(trace, window=10) is None


def test_matlab_20x20_oracle() -> None:
    """docs/algorithms.md §2.4 oracle: ≤ 35.22 within about 40 iterations in ≥ 4 of 5 seeds.

    With the shortcut local search (shipped configs) it holds at 40 iterations; without it the
    colony needs ~60-140 iterations (docs/planners_global.md), asserted at 200.
    """
    grid = parse_ascii(MATLAB_20).grid

    def lengths(n_iterations: int, shortcut: bool) -> list[float]:
        return [
            AntColonyPlanner(
                n_iterations=n_iterations, allow_corner_cutting=True, shortcut=shortcut
            )
            .plan(grid, (0, 19), (19, 0), np.random.default_rng(seed))
            .length
            for seed in range(5)
        ]

    fast = lengths(40, True)
    assert sum(length <= 35.22 for length in fast) >= 4, fast
    literal = lengths(200, False)
    assert sum(length <= 35.22 for length in literal) >= 4, literal


def test_kernel_matches_reference_distribution() -> None:
    """One iteration of many ants: the numba kernel and the Python reference agree."""
    grid = load_layout("trap_12x10").grid
    stats = {}
    for backend in ("numba", "python"):
        planner = AntColonyPlanner(
            n_ants=1500, n_iterations=1, heuristic="edge_goal", beta=2.0, rollback=False,
            backend=backend,
        )  # fmt: skip
        r = planner.plan(grid, (6, 4), (11, 4), np.random.default_rng(3))
        stats[backend] = (r.info["ant_success_rate"], r.mean_trace[0])
    (s_n, m_n), (s_p, m_p) = stats["numba"], stats["python"]
    assert abs(s_n - s_p) < 0.06, stats  # ~4 sigma for p ~ 0.5, n = 1500
    assert abs(m_n - m_p) < 0.06 * m_p, stats
    means = {}
    for backend in ("numba", "python"):  # the shortcut local search, both backends
        planner = AntColonyPlanner(
            n_ants=1000, n_iterations=1, heuristic="edge_goal", beta=2.0, shortcut=True,
            backend=backend,
        )  # fmt: skip
        means[backend] = planner.plan(grid, (6, 4), (11, 4), np.random.default_rng(3)).mean_trace[0]
    assert abs(means["numba"] - means["python"]) < 0.05 * means["python"], means
    assert means["python"] < m_p  # shorter than the ants' raw paths
    grid = load_layout("small_warehouse_12x12").grid
    for backend in ("numba", "python"):
        r = AntColonyPlanner(n_ants=20, n_iterations=30, backend=backend).plan(
            grid, (0, 0), (11, 11), np.random.default_rng(1)
        )
        assert r.length == pytest.approx(grid.astar((0, 0), (11, 11))[1])


def test_literal_aco_variant_runs() -> None:
    grid = load_layout("small_warehouse_12x12").grid
    r = AntColonyPlanner(n_iterations=100, heuristic="edge", deposit="quantity").plan(
        grid, (0, 0), (11, 11), np.random.default_rng(0)
    )
    validate_grid_path(grid, r.cells)
    assert r.length >= grid.astar((0, 0), (11, 11))[1] - 1e-9


def test_improved_aco_hooks() -> None:
    grid = load_layout("paper_30x30").grid
    weight = np.ones(grid.occupied.shape)
    weight[:, 10:20] = 0.5  # discourage the middle columns
    r = AntColonyPlanner(
        n_iterations=100, heuristic_weight=weight, pheromone_init="goal_directed", n_elite=2,
        tau_min=0.01, tau_max=10.0,
    ).plan(grid, (0, 0), (29, 29), np.random.default_rng(0))  # fmt: skip
    validate_grid_path(grid, r.cells)
    with pytest.raises(ConfigError, match="shape"):
        AntColonyPlanner(n_iterations=1, heuristic_weight=np.ones((3, 3))).plan(
            grid, (0, 0), (29, 29), np.random.default_rng(0)
        )


def test_postprocess_keeps_clearance() -> None:
    grid = load_layout("small_warehouse_12x12").grid
    field = grid.distance_field()
    cells = np.asarray(grid.astar((0, 0), (11, 11))[0])
    raw = grid.cells_to_world(cells)
    raw_clear = min(segment_clearance(field, a, b) for a, b in itertools.pairwise(raw))
    adjusted = adjust_nodes(raw, field, threshold=0.6)
    assert len(adjusted) == len(raw)
    smooth = smooth_chaikin(adjusted, field, spacing=0.1)
    np.testing.assert_allclose(smooth[0], raw[0])
    np.testing.assert_allclose(smooth[-1], raw[-1])
    assert field.query(smooth[:, 0], smooth[:, 1]).min() >= min(raw_clear, 0.3) - 0.05
    assert np.hypot(*np.diff(smooth, axis=0).T).max() <= 0.1 + 1e-9
    pruned = prune_line_of_sight(raw, field)
    assert len(pruned) < len(raw)
    dense = postprocess_path(grid, cells, prune=True)
    assert field.query(dense[:, 0], dense[:, 1]).min() > 0.0
    with pytest.raises(PlanningError, match="cuts a corner"):
        validate_grid_path(parse_ascii("#.\n..").grid, [(0, 0), (1, 1)])
