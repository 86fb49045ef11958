"""The coordinated fleet planner: conflict-free plans, bottlenecks, determinism, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acodwa_env.errors import ConfigError, TaskError
from acodwa_env.layouts import load_layout, parse_ascii
from baselines.fleet import FleetTask, PrioritizedPlanner, find_conflicts

# a 1-cell corridor with one passing bay in the middle
BAY = parse_ascii("#######\n#.....#\n###.###\n#######").grid


def test_head_on_swap_in_a_corridor_with_a_passing_bay_resolves():
    tasks = {0: FleetTask((1, 2), (5, 2)), 1: FleetTask((5, 2), (1, 2))}
    plans = PrioritizedPlanner(BAY, window=30, priority="robot_id").plan(tasks)
    assert plans[0][-1] == (5, 2) and plans[1][-1] == (1, 2)
    assert not find_conflicts(plans, 40)
    assert (3, 1) in plans[0] + plans[1]  # one of them waits in the bay


def test_without_a_bay_the_swap_is_impossible_and_said():
    grid = parse_ascii("#######\n#.....#\n#######").grid
    planner = PrioritizedPlanner(grid, window=10, priority="robot_id")
    plans = planner.plan({0: FleetTask((1, 1), (5, 1)), 1: FleetTask((5, 1), (1, 1))})
    assert planner.fallbacks == [1]
    assert plans[1] == [(5, 1)] * 11  # it waits, and the caller is told


def _random_tasks(grid, n, rng):
    free = grid.free_cells()
    picks = rng.choice(len(free), size=2 * n, replace=False)
    cells = [tuple(int(v) for v in free[i]) for i in picks]
    return {
        r: FleetTask(cells[r], cells[n + r], task_start=int(rng.integers(0, 50))) for r in range(n)
    }


@pytest.mark.parametrize("priority", ["robot_id", "task_age"])
def test_sixteen_robots_on_the_paper_site_get_conflict_free_windows(priority):
    grid = load_layout("paper_30x30").grid
    planner = PrioritizedPlanner(grid, window=20, priority=priority)
    for seed in range(5):
        plans = planner.plan(_random_tasks(grid, 16, np.random.default_rng(seed)))
        assert not find_conflicts(plans, 20), seed
        assert not planner.fallbacks


def test_the_same_tasks_give_the_same_plans():
    grid = load_layout("paper_30x30").grid
    tasks = _random_tasks(grid, 16, np.random.default_rng(3))
    assert PrioritizedPlanner(grid).plan(tasks) == PrioritizedPlanner(grid).plan(tasks)


def test_task_age_puts_the_older_task_first():
    tasks = {0: FleetTask((1, 1), (2, 2), task_start=9), 1: FleetTask((3, 3), (4, 4), task_start=2)}
    assert PrioritizedPlanner(BAY, priority="task_age").order(tasks) == [1, 0]


def test_bad_input_is_a_clear_error():
    from baselines.fleet.policy import FleetPolicy

    with pytest.raises(ConfigError, match="window"):
        PrioritizedPlanner(BAY, window=0)
    with pytest.raises(ConfigError, match="window"):
        FleetPolicy(window=0)
    with pytest.raises(TaskError, match="both on cell"):
        PrioritizedPlanner(BAY).plan({0: FleetTask((1, 2), (5, 2)), 1: FleetTask((1, 2), (2, 2))})
    with pytest.raises(TaskError, match="blocked"):
        PrioritizedPlanner(BAY).plan({0: FleetTask((1, 2), (0, 0))})
    sealed = parse_ascii("#####\n#.#.#\n#####").grid
    with pytest.raises(TaskError, match="unreachable"):
        PrioritizedPlanner(sealed).plan({0: FleetTask((1, 1), (3, 1))})


def test_the_plain_python_reference_gives_the_same_plans():
    from baselines.fleet.space_time_reference import plan_fleet_reference

    grid = load_layout("paper_30x30").grid
    for seed in range(6):
        tasks = _random_tasks(grid, 16, np.random.default_rng(100 + seed))
        planner = PrioritizedPlanner(grid, window=20)
        plans = planner.plan(tasks)
        assert not planner.fallbacks  # the reference has no joint retries
        assert plan_fleet_reference(grid, tasks, window=20) == plans, seed
    # committed cells ahead and a robot parked on its goal
    room = parse_ascii("#######\n#.....#\n#.....#\n#.....#\n#######").grid
    tasks = {
        0: FleetTask((1, 1), (5, 3), committed=((2, 1), (3, 1))),
        1: FleetTask((4, 2), (4, 2)),
        2: FleetTask((5, 1), (1, 3), task_start=3),
    }
    assert plan_fleet_reference(room, tasks, window=10) == PrioritizedPlanner(room, window=10).plan(
        tasks
    )


def test_a_goal_on_a_parked_robot_is_approached_and_waited_for():
    """A robot standing on its goal holds it; the robot sent there waits outside, no hang."""
    room = parse_ascii("#######\n#.....#\n#.....#\n#.....#\n#######").grid
    tasks = {0: FleetTask((1, 2), (4, 2)), 1: FleetTask((4, 2), (4, 2))}
    for priority in ("robot_id", "task_age"):
        planner = PrioritizedPlanner(room, window=12, priority=priority)
        plans = planner.plan(tasks)
        assert planner.blocked_goals == [0]
        assert plans[1] == [(4, 2)]  # it stays parked
        assert (4, 2) not in plans[0][:13]  # nobody is planned into it within the window
        assert plans[0][12] in {(3, 2), (4, 1), (4, 3), (5, 2)}  # next to the goal, waiting
        assert not find_conflicts(plans, 12)


def test_cells_blocked_by_a_worker_are_planned_around():
    room = parse_ascii("#######\n#.....#\n#.....#\n#.....#\n#######").grid
    plans = PrioritizedPlanner(room, window=10).plan(
        {0: FleetTask((1, 2), (5, 2))}, blocked=[(3, 2)]
    )
    assert plans[0][-1] == (5, 2) and (3, 2) not in plans[0]


def test_the_fleet_plans_on_cells_that_hold_a_robot():
    from acodwa_env.grid import OccupancyGrid
    from baselines.fleet.planning_grid import nearest_free, planning_grid

    paper = load_layout("paper_30x30").grid
    assert planning_grid(paper, 0.86) is paper  # 1 m cells hold the robot already
    occ = np.zeros((6, 7), dtype=bool)
    occ[:, 0] = True  # a wall one 0.5 m column wide: blocks aligned at column 1 keep 3 free
    fine = OccupancyGrid(occ, resolution=0.5)
    coarse = planning_grid(fine, 0.86)
    assert coarse.resolution == 1.0 and coarse.origin == (0.5, 0.0)
    assert coarse.occupied.shape == (3, 3) and not coarse.occupied.any()
    assert nearest_free(coarse, 0.2, 0.2) == (0, 0)  # a point on the wall: the nearest block


# ---------------------------------------------------------------- the fleet policy in physics
def _run_fleet(n, seed, steps, *, hold=None, workers=0):
    """Runs ``fleet_prioritized``; ``hold=(agent, first, last)`` stops that robot in between."""
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "paper_multi", n_robots=n, fleet_channel=True, max_cycles=steps,
        obstacles={"n_workers": workers},
    )  # fmt: skip
    obs, _ = env.reset(seed=seed)
    pols = {a: make_policy("fleet_prioritized") for a in env.agents}
    for i, a in enumerate(env.agents):
        pols[a].reset(env.unwrapped.episode_context(a), seed=i)
    robot_events, tasks, poses, step = 0, 0, [], 0
    while env.agents:
        actions = {a: pols[a].act(obs[a]) for a in env.agents}
        if hold is not None and hold[1] <= step < hold[2]:
            actions[hold[0]] = np.array([-1.0, 0.0], np.float32)  # v = v_min = 0: held
        obs, _, _, _, infos = env.step(actions)
        step += 1
        robot_events += sum(int(i["collisions_robot"]) for i in infos.values())
        tasks = max(tasks, sum(int(i["tasks_completed"]) for i in infos.values()))
        poses.append(np.array([infos[a]["pose"] for a in sorted(infos)]))
    return robot_events, tasks, np.array(poses), pols


def test_fleet_policy_needs_the_channel():
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env("paper_multi", n_robots=2)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="fleet_channel"):
        make_policy("fleet_prioritized").reset(env.unwrapped.episode_context("robot_0"))


def test_fleet_of_eight_handles_tasks_without_robot_contacts():
    events, tasks, _, pols = _run_fleet(8, 1, 400)
    assert events == 0
    assert tasks >= 4
    assert pols["robot_0"].server.version >= 2  # it replanned as tasks changed


def test_a_robot_held_for_three_seconds_causes_no_collision():
    events, _, poses, pols = _run_fleet(8, 1, 300, hold=("robot_3", 60, 90))
    assert events == 0
    held = poses[76:90, 3, :2]  # braking from 1.5 m/s at 1 m/s² takes 1.5 s
    assert np.ptp(held, axis=0).max() < 0.05  # it really stood still
    assert sum(p.waiting_steps for p in pols.values()) > 0


def test_the_same_seed_gives_the_same_fleet_trajectories():
    a = _run_fleet(4, 2, 120)[2]
    b = _run_fleet(4, 2, 120)[2]
    np.testing.assert_array_equal(a, b)


def test_priority_variants_wrap_the_stack_and_need_the_channel():
    import acodwa_env
    from baselines.fleet.yielding import PriorityYield
    from baselines.navigation_policy import NavigationPolicy
    from baselines.registry import make_policy

    pol = make_policy("astar_dwa+priority")
    assert isinstance(pol, PriorityYield) and isinstance(pol.inner, NavigationPolicy)
    env = acodwa_env.parallel_env("paper_multi", n_robots=2)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="fleet_channel"):
        pol.reset(env.unwrapped.episode_context("robot_0"))


def test_the_lower_priority_robot_yields_where_paths_cross():
    """Two trackers whose straight paths cross: the later task waits, the older one drives."""
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "small_open", n_robots=2, fleet_channel=True, max_cycles=80,
        tasks={"starts": [(1.5, 5.5, 0.0), (5.5, 1.5, math.pi / 2)],
               "goals": [(9.5, 5.5), (5.5, 9.5)]},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    pols = {a: make_policy("aco+priority") for a in env.agents}
    for i, a in enumerate(env.agents):
        pols[a].reset(env.unwrapped.episode_context(a), seed=i)
    events = 0
    while env.agents:
        obs, _, _, _, infos = env.step({a: pols[a].act(obs[a]) for a in env.agents})
        events += sum(int(i["collisions_robot"]) for i in infos.values())
    assert pols["robot_1"].yield_steps > 0  # equal task age: the higher id yields
    assert pols["robot_0"].yield_steps == 0
    assert events == 0


def test_a_robot_without_a_plan_is_not_planned_through():
    """Two robots sent to one cell, the younger task in front: it finds no plan and waits.

    The older task is planned first; it must go around the robot that waits, not through it
    (a plan through a waiting robot is a dependency wait for the rest of the window).
    """
    grid = parse_ascii("......\n......").grid
    tasks = {0: FleetTask((2, 1), (3, 1), task_start=5), 1: FleetTask((1, 1), (3, 1), task_start=0)}
    planner = PrioritizedPlanner(grid, window=10, priority="task_age")
    plans = planner.plan(tasks)
    assert planner.fallbacks == [0] and plans[0] == [(2, 1)] * 11
    assert plans[1][-1] == (3, 1) and (2, 1) not in plans[1]
    assert not find_conflicts(plans, 10)


def test_a_standing_robot_is_not_planned_into_its_own_bodys_cells():
    """Two robots placed off their cells' centres, both bodies reaching into cell (3, 5).

    Robot 3's plan runs through (3, 5) and robot 9's stood still beside it: robot 3 waited for
    robot 9's body to leave (3, 5), robot 9 for robot 3 to pass, and both stood for the whole
    episode (a tuning episode of the generated warehouses). A standing robot's plan may wait in
    its cell only while nobody enters the cells its body covers, so robot 9 drives off first.
    """
    from baselines.fleet.space_time_reference import plan_fleet_reference

    grid = parse_ascii("\n".join(["." * 32] * 10)).grid
    tasks = {
        3: FleetTask((3, 6), (12, 1), also=((2, 6), (3, 5))),
        9: FleetTask((2, 5), (29, 7), also=((2, 4), (3, 5))),
    }
    plans = PrioritizedPlanner(grid, window=20).plan(tasks)
    for r, task in tasks.items():
        t = 1
        while plans[r][t] == task.cell:  # standing where it started
            for other, cells in plans.items():
                assert other == r or cells[min(t, len(cells) - 1)] not in task.also, (r, t)
            t += 1
    assert not find_conflicts(plans, 20)
    assert plan_fleet_reference(grid, tasks, window=20) == plans


def test_a_robot_still_driving_into_a_bay_waits_there():
    """Robots 0 and 12 meet in a 1-cell corridor; robot 12 drives into a side bay, its body
    still in the corridor cell at the replan. Counted as standing, it could not wait in the bay
    while robot 0 passed and was sent across the corridor into the other bay and back, replan
    after replan (a 19.8 s livelock in a tuning episode). Still moving, it waits in the bay."""
    from baselines.fleet.space_time_reference import plan_fleet_reference

    grid = parse_ascii("#.#\n#.#\n#.#\n...\n#.#\n#.#\n#.#").grid
    # rows from the top: y = 6 .. 0; the bays are (0, 3) and (2, 3)
    for standing, crosses in ((False, False), (True, True)):
        tasks = {
            0: FleetTask((1, 4), (1, 0), task_start=0),
            12: FleetTask((0, 3), (1, 6), task_start=1, also=((1, 3),), standing=standing),
        }
        plans = PrioritizedPlanner(grid, window=12).plan(tasks)
        assert ((2, 3) in plans[12]) == crosses, plans[12]
        assert plans[12][-1] == (1, 6) and plans[0][-1] == (1, 0)
        assert not find_conflicts(plans, 12)
        assert plan_fleet_reference(grid, tasks, window=12) == plans


def test_a_report_of_a_worker_lapses_while_the_robot_waits_for_its_cell(tmp_path):
    """A robot that reported its next cell blocked by a worker waits for it at its stop point.

    The report lapsed only while the robot drove, so a robot standing before the reported cell
    (the only way on, here) waited for the rest of the episode.
    """
    import acodwa_env
    from baselines.registry import make_policy

    corridor = tmp_path / "corridor.txt"
    corridor.write_text("############\n#..........#\n############\n")
    env = acodwa_env.parallel_env(
        "default", layout=str(corridor), n_robots=1, fleet_channel=True, max_cycles=200,
        tasks={"starts": [(1.5, 1.5, 0.0)], "goals": [(9.5, 1.5)]},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    pol = make_policy("fleet_prioritized")
    pol.reset(env.unwrapped.episode_context("robot_0"), seed=0)
    pol.blocked, pol._blocked_at = [(2, 1)], 0  # its next cell, as a standoff leaves it
    reached = None
    for step in range(200):
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({"robot_0": pol.act(obs["robot_0"])})
        if reached is None and infos["robot_0"]["tasks_completed"] >= 1:
            reached = step
    assert reached is not None and reached < 150, reached


def test_no_robot_claims_a_cell_another_robot_stands_in():
    """At the first step robot_0 acted before robot_1 had published its cell and claimed the
    cells of its plan up to robot_1's: later its front stood in that cell while robot_1 drove
    out of it (two robot-robot events in a tuning episode). The first step only publishes."""

    def no_claim_on_others(pols) -> None:
        board = pols["robot_0"].channel.read()
        for a, pol in pols.items():
            claims = {cell for cell, _ in pol.route[1:]}
            for other, m in board.items():
                if other != a:
                    assert not claims & {tuple(c) for c in m["cells"]}, (a, other)

    _placed_pair(
        "open_10x10", [(1.5, 1.5, 0.0), (3.5, 1.5, math.pi / 2)], [(8.5, 1.5), (3.5, 8.5)],
        steps=60, each_step=no_claim_on_others,
    )  # fmt: skip


def _worker_standoff(steps):
    """One robot short of its cell's centre, a worker in that cell walking towards it."""
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "small_open", n_robots=1, fleet_channel=True, max_cycles=steps,
        obstacles={"n_workers": 1, "worker_speed": 0.8, "patience": None},
        tasks={"starts": [(2.15, 5.5, 0.0)], "goals": [(8.5, 5.5)]},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    worker = env.unwrapped.world.obstacles[0]
    worker.body.position = (2.85, 5.5)  # in the robot's cell (2, 5), 0.7 m ahead of it
    worker.waypoints = [(0.5, 5.5)]  # walking towards the robot: it waits while it is ahead
    pol = make_policy("fleet_prioritized")
    pol.reset(env.unwrapped.episode_context("robot_0"), seed=0)
    events, reached = 0, None
    for step in range(steps):
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({"robot_0": pol.act(obs["robot_0"])})
        info = infos["robot_0"]
        events += int(info["collisions_robot"]) + int(info["collisions_static"])
        if reached is None and info["tasks_completed"] >= 1:
            reached = step
    return pol, events, reached


def test_a_robot_that_a_worker_holds_in_its_own_cell_backs_off():
    pol, events, reached = _worker_standoff(400)
    assert pol.backoffs >= 1  # it gave up its cell, turned where it stood and drove away
    assert events == 0
    assert reached is not None and reached < 300  # 30 s: the standoff did not last


def test_a_robot_that_has_waited_long_is_planned_first():
    tasks = {
        0: FleetTask((1, 1), (2, 2), task_start=0),
        1: FleetTask((3, 3), (4, 4), task_start=5, waited=150),
        2: FleetTask((4, 1), (5, 1), task_start=9, waited=120),
        3: FleetTask((2, 3), (5, 3), task_start=1, waited=99),
    }
    planner = PrioritizedPlanner(BAY, priority="task_age", promote_after=100)
    assert planner.order(tasks) == [1, 2, 0, 3]  # the longest wait first, then by task age
    assert PrioritizedPlanner(BAY, priority="robot_id", promote_after=100).order(tasks) == [
        1, 2, 0, 3,
    ]  # fmt: skip


def test_two_robots_reporting_one_cell_are_both_planned():
    """Of two robots in one planning cell the later takes a cell of its footprint.

    Left out of the plan, it was planned through and never got a plan of its own while the
    other could not turn away from it: both stood for the whole episode.
    """
    from baselines.fleet.policy import _distinct_cells

    grid = parse_ascii("......\n......\n......").grid
    tasks = {
        0: FleetTask((1, 1), (5, 1), also=((2, 1),)),
        1: FleetTask((1, 1), (5, 2), also=((1, 2), (0, 1))),
        2: FleetTask((1, 0), (5, 0)),
    }
    out = _distinct_cells(tasks, grid, blocked=[(0, 1)])
    assert out[0] == tasks[0] and out[2] == tasks[2]
    assert out[1].cell == (1, 2) and set(out[1].also) == {(1, 1), (0, 1)}
    plans = PrioritizedPlanner(grid, window=10).plan(out)
    assert sorted(plans) == [0, 1, 2] and not find_conflicts(plans, 10)
    # with nothing of its own to take, it is left out as before
    crowded = {**tasks, 3: FleetTask((1, 2), (0, 2))}
    assert 1 not in _distinct_cells(crowded, grid, blocked=[(0, 1)])


def _placed_pair(layout, starts, goals, steps=400, each_step=None):
    """Two fleet robots placed at ``starts`` (x, y, heading) with ``goals``, no workers.

    ``each_step(policies)`` runs after the robots decide, before the env steps.
    """
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "default", layout=layout, n_robots=2, fleet_channel=True, max_cycles=steps,
        tasks={"starts": starts, "goals": goals},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    pols = {a: make_policy("fleet_prioritized") for a in env.agents}
    for i, a in enumerate(env.agents):
        pols[a].reset(env.unwrapped.episode_context(a), seed=i)
    events, reached = 0, {}
    while env.agents:
        actions = {a: pols[a].act(obs[a]) for a in env.agents}
        if each_step is not None:
            each_step({a: pols[a] for a in env.agents})
        obs, _, _, _, infos = env.step(actions)
        for a, info in infos.items():
            events += int(info["collisions_robot"]) + int(info["collisions_static"])
            reached[a] = int(info["tasks_completed"])
    return pols, events, reached


def test_two_robots_placed_side_by_side_in_one_block_both_leave():
    """Robots on neighbouring 0.5 m cells of a generated warehouse (one 1 m block, 0.7 m apart).

    Each reaches into the other's turning circle, so neither turned by the circle alone; the
    later one had no plan (one cell each), and both stood for the whole episode.
    """
    pols, events, reached = _placed_pair(
        "generated:1", [(1.75, 25.25, 0.856), (1.25, 25.75, 0.773)], [(9.25, 5.75), (9.25, 11.75)]
    )
    assert events == 0
    assert reached == {"robot_0": 1, "robot_1": 1}
    assert max(p.longest_wait for p in pols.values()) < 100  # 10 s


def test_robots_placed_nearly_touching_creep_out_of_each_others_way():
    """Placed 2 cm apart in one block, each robot's turn towards its plan sweeps into the other.

    The one whose next cell lies ahead creeps straight on until it can turn; before, both held
    their turns for the whole episode.
    """
    pols, events, reached = _placed_pair(
        "generated:8", [(17.75, 1.75, -0.999), (17.25, 1.25, 3.136)], [(31.25, 12.25), (2.75, 5.75)]
    )
    assert events == 0
    assert reached == {"robot_0": 1, "robot_1": 1}
    assert sum(p.phase_steps.get("creep", 0) for p in pols.values()) > 0


def test_a_turn_in_place_checks_the_headings_it_passes():
    """Side by side 0.7 m apart: the turning circles overlap, the turns themselves are clear."""
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "default", layout="generated:1", n_robots=2, fleet_channel=True, max_cycles=10,
        tasks={"starts": [(1.75, 25.25, 0.856), (1.25, 25.75, 0.773)],
               "goals": [(9.25, 5.75), (9.25, 11.75)]},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    pols = {a: make_policy("fleet_prioritized") for a in env.agents}
    for i, a in enumerate(env.agents):
        pols[a].reset(env.unwrapped.episode_context(a), seed=i)
        pols[a].act(obs[a])  # publishes its pose
    pol, pose = pols["robot_0"], np.array([1.75, 25.25, 0.856])
    assert not pol._free_to_turn(pose)  # the other reaches into the circle
    assert pol._free_to_turn(pose, -2.43)  # the turn to -90° keeps 2 cm from it
    pol.channel.publish("robot_1", pose=(1.25, 25.75, 0.773), turning=True)
    assert not pol._free_to_turn(pose, -2.43)  # not while the other turns
    pol.channel.publish("robot_1", pose=(1.25, 25.5, 0.0), turning=False)  # 0.56 m away
    assert not pol._free_to_turn(pose, -2.43)  # that turn would sweep into it


def test_a_reversal_costs_a_wait():
    """Driving straight back into the cell a robot came from: it stops and turns there first.

    A plan that reversed in one step ran ahead of the robot (which turns in place for it), and
    the robots timed after it waited.
    """
    from baselines.fleet.space_time import (
        ReservationTable,
        distances_to,
        neighbour_table_4,
        space_time_astar,
    )

    corridor = parse_ascii("#######\n#.....#\n#######").grid
    planner = PrioritizedPlanner(corridor, window=10)
    plans = planner.plan({0: FleetTask((2, 1), (1, 1), committed=((3, 1),))})
    assert plans[0] == [(2, 1), (3, 1), (3, 1), (2, 1), (1, 1)]  # the wait before going back
    w = corridor.width
    table = neighbour_table_4(corridor)
    start, goal = 1 * w + 3, 1 * w + 1
    dist = distances_to(table, goal)
    res = ReservationTable()
    assert space_time_astar(table, dist, res, 0, start, goal, 0, 10) == [start, start - 1, goal]
    back = space_time_astar(table, dist, res, 0, start, goal, 0, 10, previous=start - 1)
    assert back == [start, start, start - 1, goal]  # it came from the goal's side


def _one_robot(start, goal):
    """One fleet robot on the open 10 x 10 m floor (its edge is the wall), after two decisions
    (the first only publishes)."""
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "small_open", n_robots=1, fleet_channel=True, max_cycles=20,
        tasks={"starts": [start], "goals": [goal]},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    pol = make_policy("fleet_prioritized")
    pol.reset(env.unwrapped.episode_context("robot_0"), seed=0)
    pol.act(obs["robot_0"])
    pol.act(obs["robot_0"])
    return pol


def test_a_turn_in_place_off_the_centre_keeps_clear_of_the_shelves():
    pol = _one_robot((2.5, 5.5, 0.0), (8.5, 5.5))
    edge = np.array([1.0, 0.4, 0.0])  # stopped on a cell's edge, 0.4 m from the wall
    assert not pol._turn_misses_shelves(edge, math.pi / 2)  # a corner would sweep the wall
    assert pol._turn_misses_shelves(edge, 0.1)  # a small turn keeps clear of it
    assert pol._turn_misses_shelves(np.array([0.5, 0.5, 0.0]), math.pi)  # on a centre: any turn


def test_a_worker_in_the_robots_own_cell_blocks_the_lane_to_its_next_cell():
    """The worker's body in the robot's cell and beside it: the next plan must leave another way.

    Reported were only the cells beside it, and the next plan went on into the worker's lane.
    """
    pol = _one_robot((2.5, 5.5, 0.0), (8.5, 5.5))
    plan = pol.server.plans[pol.robot]
    here, ahead = plan[0], plan[1]
    pol._standoff(np.array([2.5, 5.5, 0.0]), [here, (2, 6)], plan)
    assert set(pol.blocked) == {(2, 6), ahead}
    assert pol.backoffs == 0  # on its cell's centre it does not back off: it turns there
    # the worker's body within the turning circle: turning would sweep it, so the lane stays
    beside = np.argmin(np.abs(np.arctan2(pol._sin, pol._cos) - math.pi / 2))  # the left ray
    pol._lidar[beside] = 0.3
    pol._standoff(np.array([2.5, 5.5, 0.0]), [here, (2, 6)], plan)
    assert pol.blocked == [(2, 6)]


def test_robots_placed_diagonally_close_manoeuvre_out_of_each_others_way():
    """Placed 0.7 m apart diagonally in one block, both about east-west (a generated warehouse).

    The first one's plan leaves towards its side; its turn sweeps into the other whichever way
    it turns, and it cannot creep (its next cell is not ahead); the other's plan runs through
    its cell. Before the manoeuvre neither moved for the whole episode.
    """
    pols, events, reached = _placed_pair(
        "generated:13", [(2.25, 27.25, -0.129), (2.75, 27.75, 2.907)], [(7.75, 4.25), (0.75, 3.75)],
        steps=600,
    )  # fmt: skip
    assert events == 0
    assert reached == {"robot_0": 1, "robot_1": 1}
    assert pols["robot_0"].manoeuvres >= 1
    assert max(p.longest_wait for p in pols.values()) < 200  # 20 s


def test_a_robot_beside_a_waiting_worker_manoeuvres_past_it():
    """A worker stands against the robot's side, in its lane, and waits for the robot ahead of it.

    The robot stands on its cell's centre (too close to back off) and the worker inside its
    turning circle (so the lane is not reported blocked): before the manoeuvre the robot stood
    in ``worker_stop`` for the whole episode. It turns away from the worker, drives past it and
    reaches its goal, without touching it.
    """
    import acodwa_env
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "small_open", n_robots=1, fleet_channel=True, max_cycles=400,
        obstacles={"n_workers": 1, "worker_speed": 0.8, "patience": None},
        tasks={"starts": [(2.5, 5.5, 0.0)], "goals": [(8.5, 5.5)]},
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    worker = env.unwrapped.world.obstacles[0]
    worker.body.position = (2.6, 4.99)  # 1 cm from the robot's right side, a little ahead
    worker.waypoints = [(2.6, 9.5)]  # walking across the robot: it waits while the robot is there
    pol = make_policy("fleet_prioritized")
    pol.reset(env.unwrapped.episode_context("robot_0"), seed=0)
    events, touched, reached = _drive_alone(env, pol, obs, 400)
    assert pol.manoeuvres >= 1
    assert events == 0 and touched == 0
    assert reached is not None and reached < 300  # 30 s


def test_a_robot_whose_corner_nearly_touches_a_waiting_worker_manoeuvres_away():
    """A worker stands 3 mm off the robot's front corner, in its lane, waiting for the robot.

    The worker walks across the robot's front, so it waits while the robot stands there (as on
    tuning layouts ``generated:6`` and ``generated:10``). The lidar hits the worker every 9 cm;
    the nearest hit lay just ahead of the corner, so every turn, even the one that moves the
    corner away from the worker, came closer to that hit and was refused, no manoeuvre was
    found, and the robot stood in ``worker_stop`` for the whole episode. With the chords
    between neighbouring hits it turns away, drives past the worker and reaches its goal.
    """
    import acodwa_env
    from acodwa_env.kinematics import encode_action
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        "small_open", n_robots=1, fleet_channel=True, max_cycles=400,
        obstacles={"n_workers": 1, "worker_speed": 0.8, "patience": None},
        tasks={"starts": [(2.5, 5.5, 0.0)], "goals": [(8.5, 5.5)]},
    )  # fmt: skip
    env.reset(seed=0)
    worker = env.unwrapped.world.obstacles[0]
    worker.body.position = (2.9521, 5.0185)  # 3 mm off the front right corner
    worker.waypoints = [(2.71, 5.24), (2.71, 5.74), (2.71, 6.24)]  # across the robot's front
    context = env.unwrapped.episode_context("robot_0")
    obs, *_ = env.step({"robot_0": encode_action(0.0, 0.0, context.robot.limits)})  # it sees it
    pol = make_policy("fleet_prioritized")
    pol.reset(context, seed=0)
    events, touched, reached = _drive_alone(env, pol, obs, 300)
    assert pol.manoeuvres >= 1
    assert events == 0 and touched == 0
    assert reached is not None and reached < 200  # 20 s


def test_a_claimed_cell_out_of_reach_is_a_hold_even_with_the_cell_after_it_refused():
    """Held short of a cell it has claimed, the robot manoeuvres though the next one is refused.

    Two robots placed 0.7 m apart diagonally held each other's turns (tuning layout
    ``generated:15``, 16 robots): one was held from its claimed cell ahead, and the cell after it
    was the other's; that counted as a dependency wait, it never manoeuvred, and neither moved
    for the whole episode. A refused cell with nothing claimed before it stays a wait.
    """
    pol = _one_robot((2.5, 5.5, 0.0), (8.5, 5.5))
    pose = np.array([2.5, 5.5, 0.0])
    assert len(pol.route) > 1  # it has claimed cells ahead
    pol.phase, pol._held_target = "turn_guard", np.array([3.5, 5.5])
    pol._watch_hold(pose, 0.0, refused=True)
    assert pol._held_run == 1
    del pol.route[1:]  # on its stop point, waiting for the next cell
    pol._held_target = np.array([3.5, 5.5])
    pol._watch_hold(pose, 0.0, refused=True)
    assert pol._held_run == 0


def _drive_alone(env, pol, obs, steps: int) -> tuple[int, int, int | None]:
    """Runs ``robot_0`` under ``pol``: its shelf/robot events, worker events, and arrival step."""
    events, touched, reached = 0, 0, None
    for step in range(steps):
        if not env.agents:
            break
        obs, _, _, _, infos = env.step({"robot_0": pol.act(obs["robot_0"])})
        info = infos["robot_0"]
        events += int(info["collisions_robot"]) + int(info["collisions_static"])
        touched += int(info["collisions_obstacle"])
        if reached is None and info["tasks_completed"] >= 1:
            reached = step
    return events, touched, reached


def test_the_search_goes_around_a_parked_robot():
    """A robot's shortest path runs through a robot parked for good; the detour leads away first.

    Without the parked cells the distances that guide the search ran through the parked robot,
    so no plan made progress within the window, and the robot waited beside it for ever.
    """
    from acodwa_env.grid import OccupancyGrid

    occ = np.ones((5, 9), dtype=bool)  # [y, x]: two corridors joined at both ends
    occ[1, 1:8] = occ[3, 1:8] = False
    occ[2, 1] = occ[2, 7] = False
    room = OccupancyGrid(occ, resolution=1.0)
    tasks = {0: FleetTask((4, 1), (1, 1))}
    parked = [(3, 1)]
    alone = PrioritizedPlanner(room, window=4)
    alone.plan(tasks, blocked=parked)
    assert alone.fallbacks == [0]  # by the floor plan's distances every 4-step plan loses ground
    planner = PrioritizedPlanner(room, window=4)
    plans = planner.plan(tasks, blocked=parked, parked=parked)
    assert planner.fallbacks == []
    path = plans[0]
    assert (3, 1) not in path and path[1] == (5, 1)  # the way round, away from the goal first
    assert path[-1] == (1, 1) and (1, 3) in path
    assert plans == PrioritizedPlanner(room, window=4).plan(tasks, blocked=parked, parked=parked)


def test_a_goal_beside_a_parked_robot_is_reached():
    """Generated tuning layout 1, 16 robots: robot 9's goal block is covered by a parked robot.

    Planned only up to the block beside it, the robot waited 0.77 m from its goal to the end of
    the episode; it now drives the last stretch on its own and arrives, without a contact.
    """
    import acodwa_env
    from acodwa_env.policy import agent_seed
    from baselines.registry import make_policy

    env = acodwa_env.parallel_env(
        layout="generated:1", n_robots=16, fleet_channel=True, max_cycles=600,
        tasks={"min_distance": 10.0}, obstacles={"n_workers": 4},
    )  # fmt: skip
    obs, _ = env.reset(seed=2)
    pols = {a: make_policy("fleet_prioritized") for a in env.agents}
    for i, a in enumerate(env.agents):
        pols[a].reset(env.unwrapped.episode_context(a), seed=agent_seed(2, i))
    robot_events, arrived, phases = 0, set(), set()
    while env.agents:
        actions = {a: pols[a].act(obs[a]) for a in env.agents}
        phases.add(pols["robot_9"].phase)
        obs, _, term, _, infos = env.step(actions)
        robot_events += sum(int(i["collisions_robot"]) for i in infos.values())
        arrived |= {a for a, t in term.items() if t}
    assert "robot_9" in arrived and "parked_goal" in phases
    assert robot_events == 0
