"""The seeded warehouse layout generator: determinism, map properties, files, env use.

Only tuning seeds (``TUNING_SEEDS``) appear here; the evaluation seeds are for reported figures.
"""

import numpy as np
import pytest

import acodwa_env
from acodwa_env.config import RobotConfig
from acodwa_env.env.tasks import goal_spacing, roomy_cells
from acodwa_env.errors import ConfigError, LayoutError
from acodwa_env.grid import OccupancyGrid
from acodwa_env.layouts import generate_layout, load_layout, save_layout
from acodwa_env.layouts.cli import main
from acodwa_env.layouts.generator import (
    AISLE_BOUNDS,
    CELL_SIZE,
    EVALUATION_SEEDS,
    SITE_BOUNDS,
    TUNING_SEEDS,
    generate_with_plan,
    passage_rule_holds,
)

SEEDS = list(TUNING_SEEDS[:40])
ROBOT = RobotConfig()
MIN_CELLS, MAX_CELLS = (round(b / CELL_SIZE) for b in AISLE_BOUNDS)


def _runs(line: np.ndarray) -> list[int]:
    """Lengths of the free runs of a 1-D occupancy line that have a shelf at both ends."""
    out, start = [], None
    for i, occ in enumerate(line):
        if not occ and start is None:
            start = i
        elif occ and start is not None:
            if start > 0:
                out.append(i - start)
            start = None
    return out


def test_seed_sets_are_disjoint_and_tests_use_tuning_seeds():
    assert not set(TUNING_SEEDS) & set(EVALUATION_SEEDS)
    assert set(SEEDS) <= set(TUNING_SEEDS)


def test_same_seed_gives_the_same_map_and_seeds_differ():
    a, b = generate_layout(7), generate_layout(7)
    assert np.array_equal(a.grid.occupied, b.grid.occupied)
    assert np.array_equal(a.stations, b.stations)
    c = generate_layout(8)
    assert a.grid.occupied.shape != c.grid.occupied.shape or not np.array_equal(
        a.grid.occupied, c.grid.occupied
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_generated_map_properties(seed):
    layout, plan = generate_with_plan(seed)
    grid = layout.grid
    assert grid.resolution == CELL_SIZE
    for side in (grid.width, grid.height):
        assert SITE_BOUNDS[0] <= side * CELL_SIZE <= SITE_BOUNDS[1]
    free = ~grid.occupied
    # every free cell reachable from every other (one component from the first station)
    assert len(layout.stations) >= 1
    s0 = (int(layout.stations[0, 0]), int(layout.stations[0, 1]))
    assert np.array_equal(grid.reachable_from(s0), free)
    # the robot fits at any heading on a connected region that holds every station ...
    roomy = grid.inflated(ROBOT.radius)
    reach = roomy.reachable_from(s0)
    assert np.array_equal(reach, ~roomy.occupied)
    for x, y in layout.stations:
        assert free[y, x] and reach[y, x]
    # ... and every free cell is within one cell of it, in a free 1.5 m square (no slits)
    assert passage_rule_holds(free, [tuple(s) for s in layout.stations])
    for line in [*grid.occupied, *grid.occupied.T]:
        assert all(r >= MIN_CELLS for r in _runs(line))
    # aisle widths: drawn within 1.5-3 m, and the map has them where the shelf faces are
    occ = grid.occupied.T if plan.transposed else grid.occupied
    assert all(MIN_CELLS <= width <= MAX_CELLS for _, width in plan.aisles)
    for gaps in plan.cross_aisles:
        assert all(MIN_CELLS <= width <= MAX_CELLS for _, width in gaps)
    for y0, width in plan.aisles[1:-1]:
        faces = occ[y0 - 1] & occ[y0 + width]
        measured = [_free_len(occ[:, x], y0) for x in np.flatnonzero(faces)]
        measured = [m for m in measured if m > 0]
        assert measured, f"aisle at y={y0} has no shelf face on both sides"
        assert int(np.median(measured)) == width
        assert all(MIN_CELLS <= m <= MAX_CELLS for m in measured)


def _free_len(column: np.ndarray, y0: int) -> int:
    """Length of the free run of ``column`` that contains index ``y0`` (0 if it is blocked)."""
    if column[y0]:
        return 0
    lo, hi = y0, y0
    while lo > 0 and not column[lo - 1]:
        lo -= 1
    while hi + 1 < len(column) and not column[hi + 1]:
        hi += 1
    return hi - lo + 1


def test_features_occur_over_the_tuning_seeds():
    plans = [generate_with_plan(s)[1] for s in SEEDS[:20]]
    assert sum(p.kinks for p in plans) > 20
    assert sum(p.dead_ends for p in plans) > 5
    assert sum(p.pillars for p in plans) > 20
    assert any(p.cutout for p in plans) and not all(p.cutout for p in plans)
    assert any(p.transposed for p in plans) and not all(p.transposed for p in plans)
    assert any(p.aisles[k][1] == MIN_CELLS for p in plans for k in range(1, len(p.aisles) - 1))


@pytest.mark.parametrize("seed", SEEDS[:10])
def test_ascii_and_movingai_files_round_trip(seed, tmp_path):
    layout = generate_layout(seed)
    txt = load_layout(str(save_layout(layout, tmp_path / "m.txt")), resolution=CELL_SIZE)
    assert np.array_equal(txt.grid.occupied, layout.grid.occupied)
    assert sorted(map(tuple, txt.stations)) == sorted(map(tuple, layout.stations))
    mov = load_layout(str(save_layout(layout, tmp_path / "m.map")), resolution=CELL_SIZE)
    assert np.array_equal(mov.grid.occupied, layout.grid.occupied)
    assert len(mov.stations) == 0  # MovingAI has no station cell


def test_bad_parameters_and_seeds_are_named():
    with pytest.raises(ConfigError, match="aisle_width"):
        generate_layout(1, aisle_width=(1.0, 3.0))
    with pytest.raises(ConfigError, match=r"shelf_depth.*multiple"):
        generate_layout(1, shelf_depth=(1.2, 2.0))
    with pytest.raises(ConfigError, match="width"):
        generate_layout(1, width=(30.0, 25.0))
    with pytest.raises(ConfigError, match="unknown key"):
        generate_layout(1, aisles=3)
    with pytest.raises(ConfigError, match="non-negative integer"):
        generate_layout(-1)
    with pytest.raises(LayoutError, match="generated:17"):
        load_layout("generated:x")
    with pytest.raises(LayoutError, match="unknown map format"):
        save_layout(generate_layout(1), "m.png")


def test_command_line_writes_loadable_files(tmp_path, capsys):
    assert main(["--seed", "3", "--out", str(tmp_path)]) == 0
    layout = generate_layout(3)
    for suffix in (".txt", ".map"):
        loaded = load_layout(str(tmp_path / f"generated_3{suffix}"), resolution=CELL_SIZE)
        assert np.array_equal(loaded.grid.occupied, layout.grid.occupied)
    assert "generated_3.txt" in capsys.readouterr().out


def test_random_goals_of_a_fleet_keep_a_robot_apart_on_half_metre_cells():
    # goals 0.5 m apart (neighbouring cells) were drawn in 2 of 10 such episodes: the robot that
    # parked first covered the other's goal, and the other stood beside it to the end
    spacing = goal_spacing(acodwa_env.EnvConfig().robot.radius)
    assert spacing == pytest.approx(0.88, abs=1e-3)
    for layout, seed in (("generated:3", 2), ("generated:14", 3), ("generated:5", 0)):
        env = acodwa_env.parallel_env(
            layout=layout, n_robots=16, tasks={"min_distance": 10.0}, max_cycles=5
        )
        env.reset(seed=seed)
        goals = np.array([env.episode_context(a).goal for a in env.agents])
        d = np.hypot(*(goals[:, None, :2] - goals[None, :, :2]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() >= spacing - 1e-9, (layout, seed, d.min())


def test_env_runs_random_and_handling_tasks_on_a_generated_layout():
    env = acodwa_env.parallel_env(
        layout="generated:3", n_robots=3, tasks={"min_distance": 15.0}, max_cycles=20
    )
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped.layout
    assert layout.name == "generated_3" and layout.grid.resolution == CELL_SIZE
    for a in env.agents:
        ctx = env.episode_context(a)
        assert np.hypot(ctx.goal[0] - ctx.start[0], ctx.goal[1] - ctx.start[1]) >= 15.0
    for _ in range(5):
        obs, *_ = env.step({a: np.array([0.0, 0.5], np.float32) for a in env.agents})
    assert all(np.isfinite(o["lidar"]).all() for o in obs.values())
    env = acodwa_env.parallel_env(
        layout="generated:3", n_robots=2, tasks={"mode": "handling"}, max_cycles=20
    )
    env.reset(seed=1)
    sampler = env.unwrapped._sampler
    stations = {tuple(s) for s in layout.stations}
    here = (int(layout.stations[0, 0]), int(layout.stations[0, 1]))
    pickup = tuple(int(v) for v in sampler.pickups[0])
    for k in range(4):  # every second task goes to a drop-off station, the others to shelves
        goal = layout.grid.world_to_cell(*sampler.next_handling_goal(2 * k + 1, here, pickup))
        assert goal in stations and goal != here
        pick = layout.grid.world_to_cell(*sampler.next_handling_goal(2 * k, here, here))
        assert pick not in stations and layout.grid.is_free(pick)


def test_random_starts_keep_clear_of_shelf_corners_on_fine_cells():
    # 0.5 m cells, one shelf cell: the centre diagonal to it is 0.35 m from its corner, less
    # than the robot's 0.43 m bounding radius (the centre-to-centre estimate says 0.46 m)
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, 4] = True
    grid = OccupancyGrid(occ, resolution=0.5)
    cells = {tuple(c) for c in roomy_cells(grid, ROBOT.radius)}
    assert (5, 5) not in cells and (3, 3) not in cells  # diagonal to the corner
    assert (4, 6) in cells and (2, 4) in cells  # 0.75 m from the shelf's faces
    assert (5, 5) in {tuple(c) for c in grid.inflated(ROBOT.radius).free_cells()}
    # on 1 m cells every free cell still qualifies
    paper = load_layout("paper_30x30").grid
    assert len(roomy_cells(paper, ROBOT.radius)) == len(paper.free_cells())
    # and no random start on a generated layout overlaps a shelf (the env raises TaskError)
    env = acodwa_env.parallel_env(layout="generated:0", n_robots=8, max_cycles=5)
    for seed in range(10):
        env.reset(seed=seed)
