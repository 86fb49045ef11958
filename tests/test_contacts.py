"""Closed-loop contact regressions of the DWA stacks (docs/planners_local.md, contact forensics).

A one-cell kink narrows a 3 m aisle to a 1 m passage (``tests/layouts/kink_trap_8x10.txt``);
robots start beside it, off the passage's axis, and must not touch a shelf. Before the contact
fixes they stopped with the front against the kink, could not turn without touching, and the
forced stall turn ground the corners along the shelf (7-11 shelf events per run, then they
passed). Now they keep off the shelves, but a robot off the axis does not find its way into the
1 m passage within 40 s (open; see docs/planners_local.md); on the axis it passes.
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


@pytest.mark.parametrize("start", [STARTS[0], STARTS[3]])
def test_astar_dwa_at_a_one_cell_kink_never_touches_a_shelf(start):
    events, reached = _kink_run("astar_dwa", start)
    assert events == 0
    if start == STARTS[3]:  # on the passage's axis: it passes
        assert reached, "the robot did not pass the kink within 40 s"


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["aco_dwa", "aco_dwa_fixed", "astar_dwa"])
@pytest.mark.parametrize("start", STARTS)
def test_dwa_stacks_at_a_one_cell_kink_never_touch_a_shelf(policy, start):
    events, reached = _kink_run(policy, start)
    print(f"{policy} from {start}: shelf events {events}, passed {reached}")
    assert events == 0
