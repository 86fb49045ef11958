"""Configs, layouts (ASCII, MovingAI, Nav2) and bad input."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import acodwa_env
from acodwa_env.config import load_config
from acodwa_env.errors import ActionError, ConfigError, LayoutError, TaskError
from acodwa_env.layouts import (
    load_layout,
    load_movingai_scen,
    packaged_file,
    packaged_layouts,
    parse_ascii,
    read_movingai_map,
    read_nav2_map,
)

ROOT = Path(__file__).resolve().parents[1]


def test_unknown_key_and_bad_value_are_named():
    with pytest.raises(ConfigError) as exc:
        load_config({"n_robot": 3, "robot": {"v_max": -1}})
    msg = str(exc.value)
    assert "n_robot" in msg and "unknown key" in msg and "robot.v_max" in msg


def test_literal_error_lists_allowed():
    with pytest.raises(ConfigError, match="observation"):
        load_config(overrides=["observation=pixels"])


def test_dotted_overrides_and_yaml(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("n_robots: 3\nrobot:\n  v_max: 1.5\n")
    cfg = load_config(p, ["lidar.n_rays=64", "robot.w_max=2.0"])
    assert (cfg.n_robots, cfg.robot.v_max, cfg.robot.w_max, cfg.lidar.n_rays) == (3, 1.5, 2.0, 64)
    with pytest.raises(ConfigError, match="key=value"):
        load_config(overrides=["n_robots"])
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")


def test_shipped_env_configs_load():
    for path in sorted((ROOT / "configs" / "env").glob("*.yaml")):
        cfg = load_config(path)
        env = acodwa_env.parallel_env(cfg)
        env.reset(seed=0)


def test_config_is_frozen():
    cfg = load_config()
    with pytest.raises(Exception):  # noqa: B017 -- pydantic raises its own ValidationError
        cfg.n_robots = 5


@pytest.mark.parametrize("name", packaged_layouts())
def test_packaged_layouts_roundtrip_grid_world(name):
    lay = load_layout(name)
    g = lay.grid
    for ix, iy in g.free_cells()[:50]:
        x, y = g.cell_to_world((int(ix), int(iy)))
        assert g.world_to_cell(x, y) == (ix, iy)
        assert g.world_to_cell(x + 0.49 * g.resolution, y - 0.49 * g.resolution) == (ix, iy)


def test_paper_layout_is_30_by_30_metres():
    lay = load_layout("paper_30x30")
    assert lay.grid.extent == (0.0, 0.0, 30.0, 30.0)
    assert lay.grid.occupied.sum() == 280
    assert len(lay.stations) == 8


def test_ascii_orientation_first_line_is_top():
    lay = parse_ascii("#..\n...\n..S")
    assert lay.grid.occupied[2, 0] and not lay.grid.occupied[0, 0]
    assert lay.stations.tolist() == [[2, 0]]


@pytest.mark.parametrize(
    ("text", "match"), [("...\n..", "not rectangular"), ("..x", "unknown cell"), ("", "empty"),
                        ("###", "no free cell")],
)  # fmt: skip
def test_bad_ascii(text, match):
    with pytest.raises(LayoutError, match=match):
        parse_ascii(text)


def test_movingai_map_and_scen():
    lay = read_movingai_map(packaged_file("warehouse-10-20-10-2-1.map"))
    assert (lay.grid.width, lay.grid.height) == (161, 63)
    assert (~lay.grid.occupied).sum() == 5699
    tasks = load_movingai_scen(packaged_file("warehouse-10-20-10-2-1-even-1.scen"), lay)
    assert all(lay.grid.is_free(t.start) and lay.grid.is_free(t.goal) for t in tasks[:100])


def test_movingai_scenario_rows_drive_the_env():
    env = acodwa_env.parallel_env(
        layout=str(packaged_file("warehouse-10-20-10-2-1.map")), n_robots=3,
        tasks={"scenario": str(packaged_file("warehouse-10-20-10-2-1-random-1.scen"))},
    )  # fmt: skip
    env.reset(seed=0)
    rows = load_movingai_scen(packaged_file("warehouse-10-20-10-2-1-random-1.scen"), env.layout)
    for i in range(3):
        ctx = env.episode_context(f"robot_{i}")
        assert env.layout.grid.world_to_cell(*ctx.start[:2]) == rows[i].start
        assert env.layout.grid.world_to_cell(*ctx.goal) == rows[i].goal


def test_damaged_movingai_header(tmp_path):
    src = (packaged_file("warehouse-10-20-10-2-1.map")).read_text().splitlines()
    bad = tmp_path / "bad.map"
    bad.write_text("\n".join(["type octile", "height 70", *src[2:]]))
    with pytest.raises(LayoutError, match="height 70"):
        read_movingai_map(bad)


def _write_nav2(tmp_path, occ, res=0.5, origin=(-1.0, 2.0, 0.0)):
    h, w = occ.shape
    img = np.where(occ, 0, 254).astype(np.uint8)  # black = occupied
    (tmp_path / "m.pgm").write_bytes(b"P5\n# made by a test\n%d %d\n255\n" % (w, h) + img.tobytes())
    (tmp_path / "m.yaml").write_text(
        f"image: m.pgm\nresolution: {res}\norigin: [{origin[0]}, {origin[1]}, {origin[2]}]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return tmp_path / "m.yaml"


def test_nav2_map_roundtrip(tmp_path):
    occ = np.zeros((6, 8), bool)
    occ[0, :] = True  # top row of the image
    occ[3, 2:5] = True
    lay = read_nav2_map(_write_nav2(tmp_path, occ))
    g = lay.grid
    assert g.resolution == 0.5 and g.origin == (-1.0, 2.0)
    np.testing.assert_array_equal(g.occupied, occ[::-1])
    x, y = g.cell_to_world((3, 2))
    assert g.world_to_cell(x, y) == (3, 2)
    assert math.isclose(x, -1.0 + 3.5 * 0.5)
    env = acodwa_env.parallel_env(
        layout=str(tmp_path / "m.yaml"), n_robots=1, tasks={"min_distance": 0.5}
    )
    env.reset(seed=0)


def test_nav2_bad_inputs(tmp_path):
    path = _write_nav2(tmp_path, np.zeros((4, 4), bool))
    path.write_text(path.read_text().replace("origin: [-1.0, 2.0, 0.0]", "origin: [0, 0, 0.5]"))
    with pytest.raises(LayoutError, match="rotated"):
        read_nav2_map(path)
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n\x00")
    path.write_text(path.read_text().replace("origin: [0, 0, 0.5]", "origin: [0, 0, 0]"))
    with pytest.raises(LayoutError, match="pixels"):
        read_nav2_map(path)


def test_unknown_layout_name():
    with pytest.raises(LayoutError, match="packaged layout"):
        load_layout("no_such_layout")


def test_bad_tasks(tmp_path):
    with pytest.raises(TaskError, match="shelf"):
        acodwa_env.parallel_env(n_robots=1, tasks={"starts": [(3.5, 3.5, 0.0)]}).reset(seed=0)
    split = tmp_path / "split.txt"
    split.write_text("...#...\n...#...\n...#...\n")
    with pytest.raises(TaskError, match="enclosed"):
        env = acodwa_env.parallel_env(
            layout=str(split), n_robots=1,
            tasks={"starts": [(0.5, 0.5, 0)], "goals": [(6.5, 0.5)], "min_distance": 0},
        )  # fmt: skip
        env.reset(seed=0)
    with pytest.raises(TaskError, match="free cells"):
        acodwa_env.parallel_env(layout="corridor_12x5", n_robots=40).reset(seed=0)
    with pytest.raises(ConfigError, match="one per robot"):
        load_config({"n_robots": 2, "tasks": {"goals": [(1, 1)]}})


def test_bad_actions_raise_and_leave_state_unchanged():
    env = acodwa_env.parallel_env(n_robots=2)
    env.reset(seed=0)
    before = env.world.poses().copy()
    t = env.world.time
    good = np.zeros(2, np.float32)
    bad_inputs = [
        {"robot_0": np.array([np.nan, 0.0]), "robot_1": good},
        {"robot_0": np.array([np.inf, 0.0]), "robot_1": good},
        {"robot_0": np.zeros(3), "robot_1": good},
        {"robot_0": "fast", "robot_1": good},
        {"robot_0": good},
        {"robot_0": good, "robot_1": good, "robot_9": good},
        [good, good],
    ]
    for acts in bad_inputs:
        with pytest.raises(ActionError):
            env.step(acts)
    np.testing.assert_array_equal(env.world.poses(), before)
    assert env.world.time == t and env.num_cycles == 0
    env.step({"robot_0": np.array([5.0, -7.0]), "robot_1": good})  # finite: clipped


def test_import_rules():
    code = (
        "import sys, acodwa_env, acodwa_env.env, acodwa_env.sim; "
        "bad = [m for m in ('cv2', 'pygame', 'torch', 'stable_baselines3', 'baselines', 'agents') "
        "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize(
    "name", ["paper_30x30", "trap_12x10", "generated:3", "warehouse-10-20-10-2-1"]
)
def test_the_goal_distance_graph_is_the_grid_of_neighbours(name: str) -> None:
    """The reward's shortest-path graph, built from the neighbour table, is the one that
    :meth:`OccupancyGrid.neighbours` gives cell by cell: the same edges in the same order."""
    from scipy.sparse import coo_matrix

    from acodwa_env.env.rewards import GoalDistance

    grid = load_layout(name).grid
    h, w = grid.occupied.shape
    rows, cols, vals = [], [], []
    for c in grid.free_cells():
        for n, cost in grid.neighbours((int(c[0]), int(c[1]))):
            rows.append(int(c[1]) * w + int(c[0]))
            cols.append(n[1] * w + n[0])
            vals.append(cost)
    cell_by_cell = coo_matrix((vals, (rows, cols)), shape=(h * w, h * w)).tocsr()
    graph = GoalDistance(grid).graph
    assert np.array_equal(graph.indptr, cell_by_cell.indptr)
    assert np.array_equal(graph.indices, cell_by_cell.indices)
    assert np.array_equal(graph.data, cell_by_cell.data)


def test_with_blocked_blocks_the_cells_of_seen_points_but_keeps_start_and_goal():
    from acodwa_env.grid import OccupancyGrid

    grid = OccupancyGrid(np.zeros((3, 4), bool), 1.0, (0.0, 0.0))
    pts = [(1.5, 0.5), (2.2, 1.9), (0.5, 0.5), (9.0, 9.0)]  # the third is kept, the last outside
    out = grid.with_blocked(pts, keep=((0, 0),))
    assert sorted(zip(*np.nonzero(out.occupied.T), strict=True)) == [(1, 0), (2, 1)]
    assert not grid.occupied.any()  # the original is unchanged
    assert out.resolution == grid.resolution and out.origin == grid.origin
    assert not grid.with_blocked(np.zeros((0, 2))).occupied.any()


def test_the_aisle_grid_tuning_maps_are_the_scripts_output(tmp_path):
    # configs/maps/aisles_<k>m is what scripts/aisle_grid_maps.py writes; each map loads as one
    # connected free region
    from conftest import ROOT, load_script

    maps = load_script("aisle_grid_maps")
    maps.main(["--out", str(tmp_path)])
    shipped = ROOT / "configs" / "maps"
    names = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.glob("*/*.map"))
    assert names == sorted(str(p.relative_to(shipped)) for p in shipped.glob("*/*.map"))
    assert len(names) == len(maps.MAPS) == 7
    for name in names:
        assert (tmp_path / name).read_text() == (shipped / name).read_text()
        layout = load_layout(str(shipped / name))
        free = layout.grid.free_cells()
        start = (int(free[0][0]), int(free[0][1]))
        assert layout.grid.reachable_from(start).sum() == len(free)
