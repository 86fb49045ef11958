"""Regression tests at the edges of the inputs: scenario files, handling goals, the API's types.

Each test feeds an input a hostile user could give (a scenario row off the map, a room without
a drop-off station, ``n_robots=True``, an action array of strings, ...) and asserts the clean
error or the documented behaviour (docs/reliability.md, "Scenario-file edges" and after).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import acodwa_env
from acodwa_env.config import load_config
from acodwa_env.errors import ActionError, ConfigError, LayoutError, TaskError

# ----------------------------------------------------------------------------- scenario files
MAP_ROWS = ["..@.", "....", ".@.."]  # MovingAI rows, (0, 0) the upper-left cell


def _scenario(folder: Path, rows: list[tuple[int, int, int, int]]) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    mp = folder / "tiny.map"
    mp.write_text("type octile\nheight 3\nwidth 4\nmap\n" + "\n".join(MAP_ROWS) + "\n")
    lines = ["version 1"] + [
        f"0\ttiny.map\t4\t3\t{sx}\t{sy}\t{gx}\t{gy}\t1.0" for sx, sy, gx, gy in rows
    ]
    scen = folder / "tiny.scen"
    scen.write_text("\n".join(lines) + "\n")
    return mp, scen


_OFF = st.sampled_from([-1000, -2, -1, 3, 4, 30])
_POINT = st.one_of(
    st.tuples(st.integers(0, 3), st.integers(0, 2)),  # on the map
    st.sampled_from([(2, 0), (1, 2)]),  # the blocked cells
    st.tuples(_OFF, st.integers(0, 2)),
    st.tuples(st.integers(0, 3), _OFF),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(row=st.tuples(_POINT, _POINT).map(lambda p: (*p[0], *p[1])), tmp=st.uuids())
def test_scenario_rows_off_the_map_or_blocked_are_named(
    row: tuple[int, int, int, int], tmp: object, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """A row whose start or goal is off the map is a LayoutError, one on a blocked cell a
    TaskError; both name the file, the line and the value. Any other row drives the robot."""
    mp, scen = _scenario(tmp_path_factory.getbasetemp() / f"scen-{tmp}", [(0, 0, 3, 2), row])
    env = acodwa_env.parallel_env(
        layout=str(mp), n_robots=1, tasks={"scenario": str(scen), "scenario_offset": 1}
    )
    sx, sy, gx, gy = row
    off = [(x, y) for x, y in ((sx, sy), (gx, gy)) if not (0 <= x < 4 and 0 <= y < 3)]
    blocked = [(x, y) for x, y in ((sx, sy), (gx, gy)) if not off and MAP_ROWS[y][x] == "@"]
    if off:
        event("off the map")
        with pytest.raises(LayoutError) as info:
            env.reset(seed=0)
        assert f"{scen} line 3" in str(info.value) and str(off[0]) in str(info.value)
    elif blocked:
        event("blocked")
        with pytest.raises(TaskError) as info:
            env.reset(seed=0)
        assert f"{scen} line 3" in str(info.value) and str(blocked[0]) in str(info.value)
    else:
        event("valid")
        env.reset(seed=0)
        x, y = env.unwrapped.world.poses()[0, :2]
        assert (int(x), 2 - int(y)) == (sx, sy)  # 1 m cells; the file counts y from the top
        assert tuple(env.unwrapped._goals[0]) == (gx + 0.5, 2 - gy + 0.5)


def test_regression_scenario_goal_one_cell_off_the_map(tmp_path: Path) -> None:
    """Goal y=-1 wrapped to the last row (goal (0.5, -0.5) on a 3 x 3 m site was accepted);
    y=30 raised IndexError from inside the task code."""
    for goal_y in (-1, 30):
        mp, scen = _scenario(tmp_path / str(goal_y), [(0, 0, 1, goal_y)])
        env = acodwa_env.parallel_env(layout=str(mp), n_robots=1, tasks={"scenario": str(scen)})
        with pytest.raises(LayoutError, match=rf"line 2: goal \(1, {goal_y}\) is off the 4x3"):
            env.reset(seed=0)


# ----------------------------------------------------------------------------- handling goals
TWO_ROOMS = ["....#....", "....#....", "S...#...."]  # sealed by the shelf column; one station
TWO_ROOMS_BOTH = ["....#....", "....#....", "S...#...S"]


def _two_rooms(folder: Path, rows: list[str]) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "two_rooms.txt"
    path.write_text("\n".join(rows) + "\n")
    return str(path)


def test_regression_room_without_station_is_refused(tmp_path: Path) -> None:
    """A robot in the room without a station was sent to the other, sealed room (8 of 12
    seeds), with a finite 2.13 m 'shortest path'; a robot that never moved got 2 tasks."""
    layout = _two_rooms(tmp_path, TWO_ROOMS)
    env = acodwa_env.parallel_env(
        layout=layout, n_robots=1,
        tasks={"mode": "handling", "starts": [[6.5, 1.5, 0.0]], "min_distance": 0},
    )  # fmt: skip
    with pytest.raises(TaskError, match=r"robot_0 starts in cell \(6, 1\).*no reachable drop-off"):
        env.reset(seed=0)


@pytest.mark.parametrize("seed", range(6))
def test_handling_goals_stay_in_the_room_and_progress_is_geodesic(
    seed: int, tmp_path: Path
) -> None:
    """Both rooms have a station: every goal handed out lies in the robot's room, is never its
    current cell, and its distance is finite; a robot that stands still earns no task."""
    layout = _two_rooms(tmp_path, TWO_ROOMS_BOTH)
    env = acodwa_env.parallel_env(
        layout=layout, n_robots=2, max_cycles=300, tasks={"mode": "handling", "min_distance": 0},
    )  # fmt: skip
    env.reset(seed=seed)
    u = env.unwrapped
    grid = u.layout.grid
    rng = np.random.default_rng(seed)
    rooms = [u._sampler._reachable(grid.world_to_cell(*p[:2])) for p in u.world.poses()]
    still = int(rng.integers(2))  # this robot never moves
    tasks = np.zeros(2, dtype=int)
    for _ in range(300):
        acts = {a: rng.uniform(-1, 1, 2) for a in env.agents}
        acts[f"robot_{still}"] = np.zeros(2)
        _, _, _, _, infos = env.step(acts)
        for a, info in infos.items():
            i = u.agent_name_mapping[a]
            gx, gy = grid.world_to_cell(*info["goal"])
            assert rooms[i][gy, gx], f"{a} was sent to the other room"
            if info["reached_goal"]:
                here = grid.world_to_cell(*info["pose"][:2])
                assert (gx, gy) != here, f"{a} was given its own cell as the next goal"
            tasks[i] = info["tasks_completed"]
        assert np.isfinite(u._dist).all()
        if not env.agents:
            break
    start_still = u._starts[still, :2]
    first_goal = u.episode_context(f"robot_{still}").goal
    if np.hypot(*(start_still - first_goal)) > u.config.tasks.goal_tolerance:
        assert tasks[still] == 0, "a robot that never moved was credited a task"


@settings(max_examples=60, deadline=None)
@given(task_index=st.integers(0, 9), cell=st.sampled_from([(0, 0), (3, 2), (5, 1), (8, 0)]))
def test_next_handling_goal_is_another_cell_of_the_room(
    task_index: int, cell: tuple[int, int], tmp_path_factory: pytest.TempPathFactory
) -> None:
    """Directly: the next goal is in the room of the goal reached and is neither that cell nor
    the robot's; a drop-off turn gives a station when the room has one."""
    layout = _two_rooms(tmp_path_factory.getbasetemp() / "rooms", TWO_ROOMS_BOTH)
    env = acodwa_env.parallel_env(
        layout=layout, n_robots=1, tasks={"mode": "handling", "min_distance": 0}
    )
    env.reset(seed=task_index)
    u = env.unwrapped
    grid = u.layout.grid
    g = u._sampler.next_handling_goal(task_index, cell, cell)
    gc = grid.world_to_cell(*g)
    assert gc != cell and u._sampler._reachable(cell)[gc[1], gc[0]]
    if task_index % 2 == 1:
        stations = {tuple(int(v) for v in c) for c in u.layout.stations}
        assert gc in stations or cell in stations


def test_regression_no_straight_line_distance_across_sealed_rooms(tmp_path: Path) -> None:
    """The goal distance fell back to the straight line (2.13 m through the shelf column) when
    the goal was in another room; now it is inf, and the env credits no progress towards it."""
    from acodwa_env.env.rewards import GoalDistance
    from acodwa_env.layouts import load_layout

    grid = load_layout(_two_rooms(tmp_path, TWO_ROOMS)).grid
    gd = GoalDistance(grid)
    d = gd.distance(np.array([[3.5, 1.5], [5.5, 1.5]]), np.array([[0.5, 0.5], [0.5, 0.5]]))
    assert d[0] == pytest.approx(2 + 2**0.5)  # two straight cells and a diagonal
    assert d[1] == np.inf


# ----------------------------------------------------------------------------- API types
@pytest.mark.parametrize(
    ("key", "value"), [("n_robots", True), ("max_cycles", False), ("robot.v_max", True)]
)
def test_regression_booleans_are_not_numbers(key: str, value: bool) -> None:
    """n_robots=True built one robot (pydantic's lax mode reads True as 1)."""
    with pytest.raises(ConfigError, match=rf"{key}: .*not the boolean {value}"):
        load_config(None, {key: value})


@pytest.mark.parametrize("source", [42, 3.5, [1, 2], b"default.yaml"])
def test_regression_config_source_of_the_wrong_type(source: object) -> None:
    """parallel_env(42) raised an unclear TypeError from pathlib."""
    with pytest.raises(ConfigError, match=r"expected a YAML path, a mapping, a config"):
        acodwa_env.parallel_env(source)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.one_of(
        st.integers(max_value=-1), st.floats(), st.text(max_size=3), st.booleans(),
        st.just(np.float64(2.0)), st.lists(st.integers(0, 3), max_size=2),
    )
)  # fmt: skip
def test_bad_seeds_are_config_errors(seed: object) -> None:
    """Seeds -1, 1.5 and "abc" gave bare numpy errors; ints >= 0 (numpy ones too) work."""
    env = _small_env()
    with pytest.raises(ConfigError, match=r"reset\(seed=.*a seed is an int >= 0 or None"):
        env.reset(seed=seed)
    env.reset(seed=np.int64(3))
    env.reset(seed=2**70)


def _small_env(max_cycles: int = 100) -> object:
    return acodwa_env.parallel_env(layout="open_10x10", n_robots=2, max_cycles=max_cycles)


@pytest.mark.parametrize(
    ("action", "ok"),
    [
        (np.array(["0.5", "0.1"], dtype=object), False),
        (np.array([0.5, "x"], dtype=object), False),
        (np.array([0.5, None], dtype=object), False),
        (np.array([b"1", 0.0], dtype=object), False),
        (np.array([0.5, 1], dtype=object), True),
        (np.array([True, np.float32(0.5)], dtype=object), True),
    ],
)
def test_regression_object_arrays_of_strings_are_action_errors(action: object, ok: bool) -> None:
    """Object arrays of strings were parsed ("0.5" -> 0.5); the docs say they are errors."""
    env = _small_env()
    env.reset(seed=0)
    acts = {"robot_0": action, "robot_1": np.zeros(2)}
    if ok:
        env.step(acts)
        assert env.unwrapped.num_cycles == 1
    else:
        with pytest.raises(ActionError, match="robot_0 is not a real number array"):
            env.step(acts)
        assert env.unwrapped.num_cycles == 0


def test_regression_step_after_the_episode_does_not_advance_time() -> None:
    """step() with every agent done advanced time past max_cycles; now five empty dicts."""
    env = _small_env(max_cycles=3)
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.zeros(2) for a in env.agents})
    t = env.unwrapped.world.time
    for _ in range(3):
        assert env.step({}) == ({}, {}, {}, {}, {})
    assert env.unwrapped.num_cycles == 3 and env.unwrapped.world.time == t


def test_regression_action_log_is_16_bytes_per_robot_step() -> None:
    """The pickling replay log held one numpy array a step: 49-165 B per robot-step."""
    import sys

    env = acodwa_env.parallel_env(
        layout="open_10x10", n_robots=4, max_cycles=10**6, tasks={"mode": "handling"}
    )
    env.reset(seed=0)
    for _ in range(500):
        env.step({a: np.array([0.3, 0.1]) for a in env.agents})
    log = env.unwrapped._targets_log
    assert len(log) * log.itemsize == 16 * 4 * 500
    assert sys.getsizeof(log) < 17.5 * 4 * 500  # array's over-allocation only


@pytest.mark.parametrize(
    "args", [["--seeds", "5:2"], ["--seeds", "3:3"], ["--seeds", "0"], ["--seeds", "-1,2"],
             ["--workers", "0"], ["--workers", "-2"], ["--episodes", "0"], ["--limit", "0"]],
)  # fmt: skip
def test_regression_evaluation_cli_refuses_empty_seeds_and_zero_workers(
    args: list[str], capsys: pytest.CaptureFixture
) -> None:
    """--seeds 5:2 ran nothing and exited 0; --workers 0 was accepted."""
    evaluate = pytest.importorskip("baselines.evaluate")
    with pytest.raises(SystemExit) as info:
        evaluate.main(["configs/experiments/quick.yaml", *args])
    assert info.value.code == 2
    assert args[0] in capsys.readouterr().err
