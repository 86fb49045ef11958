"""Closed-loop stall regressions of the DWA stacks (docs/planners_local.md, stall forensics).

Two tight spots where a DWA robot stopped making progress without touching anything:

- rounding a shelf corner into an aisle of the generated tuning layout 0, the centre came inside
  the half diagonal of the corner; the turn-room rule then kept only the turns in place, which
  cannot give the room back, and the robot stood facing the aisle (turn, yield, drive back,
  stand again: not at the goal after 60 s). Now the candidates that lose the least room pass
  and it drives into the aisle;
- a robot spawned with its front at a shelf corner (``tests/layouts/corner_turn_12x10.txt``,
  0.5 m cells) faced its target but could not advance; the escape turned it away (yield) and
  the objective turned it back, for good. Now the escape turns it to the nearest heading from
  which a straight drive is clear and drives out ("align", "advance");
- a robot 7 cm beside a shelf face past a 1.5 m cross gap (generated tuning layout 4), its
  target behind-left: the escape aligned with a drive along the face, which moved the trap
  (and its alignment turn was checked over a whole radian, not the turn that was left), so it
  yielded by turning on the spot, for 60 s. Now a heading whose drive ends with room to turn is
  preferred, and the drive may take a gentle arc away from the face;
- on the paper site, beside a shelf end with the heading 0.05 rad off the aligned one, the
  escape counted itself aligned and drove a straight line that closed on the shelf, stood, and
  did so for good. Now alignment ends within 0.02 rad.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import acodwa_env
from baselines.registry import make_policy

CORNER = Path(__file__).parent / "layouts" / "corner_turn_12x10.txt"


def _run(
    policy: str,
    layout: str,
    start: tuple[float, float, float],
    goal: tuple[float, float],
    steps: int,
    cell_size: float = 1.0,
) -> tuple[int, bool, set[str]]:
    """Shelf events, arrival and the controller modes of one robot's run."""
    env = acodwa_env.parallel_env(
        layout=layout, cell_size=cell_size, n_robots=1, max_cycles=steps, infos="full",
        tasks={"starts": [list(start)], "goals": [list(goal)]}, obstacles={"n_workers": 0},
    )  # fmt: skip
    obs, infos = env.reset(seed=0)
    pol = make_policy(policy)
    pol.reset(infos["robot_0"]["context"], seed=0)
    events, reached, modes = 0, False, set()
    while env.agents:
        obs, _, _, _, infos = env.step({a: pol.act(obs[a]) for a in env.agents})
        assert pol.decision is not None
        modes.add(pol.decision.mode)
        for info in infos.values():
            events += info["collisions"]["static"]
            reached |= info["reached_goal"]
    env.close()
    return events, reached, modes


def test_astar_dwa_rounds_a_shelf_corner_into_an_aisle():
    """The tuning task of layout 0, seed 0: 37 s now; before, not at the goal after 60 s."""
    events, reached, _ = _run(
        "astar_dwa", "generated:0", (21.75, 0.75, 2.736), (28.75, 27.25), steps=500
    )
    assert events == 0
    assert reached, "the robot did not arrive within 50 s"


@pytest.mark.parametrize("policy", ["astar_dwa", "aco_dwa"])
def test_front_at_a_shelf_corner_aligns_and_drives_out(policy):
    events, reached, modes = _run(
        policy, str(CORNER), (8.12, 3.2, 1.2), (7.25, 9.0), steps=250, cell_size=0.5
    )
    assert events == 0
    assert reached, f"{policy} did not leave the corner within 25 s (modes {sorted(modes)})"


def test_escape_turn_slows_down_to_stop_at_the_target_bearing():
    """An escape turn towards a target 2.5 rad away hands over slow enough to stop facing it.

    The turn used to end at full rate (2.5 rad/s): stopping from there takes ω²/(2α) ≈ 1 rad at
    α = 3 rad/s², and the objective, which may brake only α·Δt per decision, spun the robot once
    round before it drove (measured near a goal on the tuning layout 0).
    """
    import math

    import numpy as np
    from test_dwa import open_context, scan_for

    from acodwa_env.kinematics import unicycle_step
    from baselines.local_controllers.dwa import DynamicWindowController

    ctx = open_context()
    d = DynamicWindowController()
    d.reset(ctx)
    x, y, th, w_c = 5.0, 5.0, 0.0, 0.0
    target = (5.0 - 4.0 * math.cos(0.6), 5.0 + 4.0 * math.sin(0.6))  # 2.54 rad to the left
    r = d.evaluate((x, y, th), np.zeros(1), np.zeros(1), scan_for(ctx, (x, y, th)))
    for _ in range(80):
        dec = d._escape((x, y, th), w_c, target, r, d.weights, 0, scan_for(ctx, (x, y, th)))
        if dec is None:
            break
        x, y, th = (float(a) for a in unicycle_step(x, y, th, 0.0, dec.w, 0.1))
        w_c = dec.w
    assert dec is None, "the escape turn never ended"
    left = abs(math.remainder(math.atan2(target[1] - y, target[0] - x) - th, 2 * math.pi))
    overshoot = w_c * w_c / (2 * d.limits.alpha)  # the turn still to come while braking
    assert overshoot < left + d.turn_done, f"hands over at {w_c:.2f} rad/s, {left:.2f} rad left"


@pytest.mark.parametrize("policy", ["astar_dwa", "aco_dwa"])
def test_beside_a_shelf_face_the_escape_drives_away_from_it(policy):
    """Generated tuning layout 4, seed 2: the stuck pose, the goal through the cross gap."""
    events, reached, modes = _run(
        policy, "generated:4", (17.305, 7.176, -0.028), (16.75, 9.25), steps=300, cell_size=0.5
    )
    assert events == 0
    assert reached, f"{policy} did not pass the cross gap within 30 s (modes {sorted(modes)})"


def test_alignment_ends_on_the_checked_heading():
    """Paper site, tuning seed 2 of the random pairs: stood for good at a shelf end, now leaves."""
    events, reached, modes = _run(
        "astar_dwa", "paper_30x30", (23.822, 9.676, 0.056), (23.0, 13.5), steps=450
    )
    assert events == 0
    assert reached, f"did not turn into the aisle within 45 s (modes {sorted(modes)})"
