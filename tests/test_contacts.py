"""Closed-loop contact regressions of the DWA stacks (docs/planners_local.md, contact forensics).

A one-cell kink narrows a 3 m aisle to a 1 m passage (``tests/layouts/kink_trap_8x10.txt``);
robots start beside it, off the passage's axis, and must pass it without touching a shelf.
Before the contact fixes they stopped with the front against the kink, could not turn without
touching, and the forced stall turn ground the corners along the shelf (7-11 shelf events per
run).
"""

from __future__ import annotations

from pathlib import Path

import pytest

import acodwa_env
from baselines.registry import make_policy

KINK = Path(__file__).parent / "layouts" / "kink_trap_8x10.txt"
#: start poses beside the passage (x in [3, 4]), off its axis, and the goal above it
STARTS = [(2.6, 3.5, 1.57), (4.4, 3.5, 1.7), (2.45, 3.5, 1.4), (3.0, 3.5, 1.57)]
GOAL = (3.5, 8.5)


def _kink_run(policy: str, start: tuple[float, float, float], steps: int = 400) -> tuple[int, bool]:
    """Shelf events and arrival of one robot through the kink within ``steps`` control steps."""
    env = acodwa_env.parallel_env(
        layout=str(KINK), n_robots=1, max_cycles=steps, infos="full",
        tasks={"starts": [list(start)], "goals": [list(GOAL)]}, obstacles={"n_workers": 0},
    )  # fmt: skip
    obs, infos = env.reset(seed=0)
    pol = make_policy(policy)
    pol.reset(infos["robot_0"]["context"], seed=0)
    events, reached = 0, False
    while env.agents:
        obs, _, _, _, infos = env.step({a: pol.act(obs[a]) for a in env.agents})
        for info in infos.values():
            events += info["collisions"]["static"]
            reached |= info["reached_goal"]
    env.close()
    return events, reached


@pytest.mark.parametrize("start", STARTS[:2])
def test_astar_dwa_passes_a_one_cell_kink_without_touching_a_shelf(start):
    events, reached = _kink_run("astar_dwa", start)
    assert events == 0
    assert reached, "the robot did not pass the kink within 40 s"


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["aco_dwa", "aco_dwa_fixed", "astar_dwa"])
@pytest.mark.parametrize("start", STARTS)
def test_dwa_stacks_pass_a_one_cell_kink_without_touching_a_shelf(policy, start):
    events, reached = _kink_run(policy, start)
    assert events == 0
    assert reached
