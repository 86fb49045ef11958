"""Regression tests at the edges of the inputs: scenario files, handling goals, the API's types.

Each test feeds an input a hostile user could give (a scenario row off the map, a room without
a drop-off station, ``n_robots=True``, an action array of strings, ...) and asserts the clean
error or the documented behaviour (docs/reliability.md, "Scenario-file edges" and after).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import acodwa_env
from acodwa_env.errors import LayoutError, TaskError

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
