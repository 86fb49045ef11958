"""The per-agent step infos: one flat mapping with fixed keys, tensor-friendly.

Every info of every step (reset included) has the same keys (:data:`INFO_KEYS`), each holding a
Python bool, int or float or a fixed-shape float64 array, so learning libraries that stack infos
into tensors (TorchRL, BenchMARL, RLlib) take them as they are. Nested groups are flattened with
an underscore: ``collisions_static``, ``in_contact_robot``, ``reward_progress``.

``infos="full"`` adds the nested views of the same numbers (``collisions``, ``in_contact``,
``reward_terms`` dicts) and, at reset, the agent's
:class:`~acodwa_env.policy.EpisodeContext` under ``context``; in either mode the context is
``env.unwrapped.episode_context(agent)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acodwa_env.env.rewards import TERMS
from acodwa_env.sim.contacts import KINDS

#: Keys of every numeric info, in order.
INFO_KEYS: tuple[str, ...] = (
    "pose",
    "velocity",
    "goal",
    "reached_goal",
    "tasks_completed",
    *(f"collisions_{k}" for k in KINDS),
    *(f"in_contact_{k}" for k in KINDS),
    "min_clearance",
    *(f"reward_{t}" for t in TERMS),
    "time",
)
_COLLISION_KEYS = tuple(f"collisions_{k}" for k in KINDS)
_CONTACT_KEYS = tuple(f"in_contact_{k}" for k in KINDS)
_REWARD_KEYS = tuple(f"reward_{t}" for t in TERMS)
#: Info modes: ``numeric`` (flat, fixed keys) and ``full`` (numeric plus nested views, context).
INFO_MODES = ("numeric", "full")


def step_infos(
    agents: Sequence[str],
    *,
    poses: NDArray[np.float64],
    velocities: NDArray[np.float64],
    goals: NDArray[np.float64],
    reached: NDArray[np.bool_],
    tasks_completed: NDArray[np.int64],
    events: NDArray[np.int64],
    touching: NDArray[np.bool_],
    clearance: NDArray[np.float64],
    terms: NDArray[np.float64],
    time: float,
    full: bool,
) -> dict[str, dict[str, Any]]:
    """The infos of one step, one per agent; row k of every array belongs to ``agents[k]``.

    Args:
        agents: the agents to describe.
        poses: (m, 3) true poses (x, y, theta) after the step.
        velocities: (m, 2) measured (v, w).
        goals: (m, 2) current goals, world frame.
        reached: (m,) whether each robot reached a goal during this step.
        tasks_completed: (m,) goals reached so far this episode.
        events: (m, 3) new collision events per kind of :data:`~acodwa_env.sim.contacts.KINDS`.
        touching: (m, 3) whether each robot touches each kind now.
        clearance: (m,) footprint clearance to the nearest body, m.
        terms: (m, 6) reward terms of this step (columns :data:`~acodwa_env.env.rewards.TERMS`).
        time: simulated seconds since reset.
        full: add the nested ``collisions``, ``in_contact`` and ``reward_terms`` dicts.

    Returns:
        Agent -> info mapping (keys :data:`INFO_KEYS`, plus the nested views when ``full``).
    """
    # Python scalars via tolist(): one conversion per array instead of one per value
    rows = zip(
        agents, reached.tolist(), tasks_completed.tolist(), events.tolist(),
        touching.astype(bool).tolist(), clearance.tolist(), terms.tolist(), strict=True,
    )  # fmt: skip
    t = float(time)
    infos: dict[str, dict[str, Any]] = {}
    for k, (agent, hit, done, ev, touch, clear, vals) in enumerate(rows):
        info: dict[str, Any] = {
            "pose": poses[k].copy(),
            "velocity": velocities[k].copy(),
            "goal": goals[k].copy(),
            "reached_goal": hit,
            "tasks_completed": done,
        }
        info.update(zip(_COLLISION_KEYS, ev, strict=True))
        info.update(zip(_CONTACT_KEYS, touch, strict=True))
        info["min_clearance"] = clear
        info.update(zip(_REWARD_KEYS, vals, strict=True))
        info["time"] = t
        if full:
            info["collisions"] = dict(zip(KINDS, ev, strict=True))
            info["in_contact"] = dict(zip(KINDS, touch, strict=True))
            info["reward_terms"] = dict(zip(TERMS, vals, strict=True))
        infos[agent] = info
    return infos


def step_reward(info: Mapping[str, Any]) -> float:
    """The step reward: the sum of the info's ``reward_<term>`` values, in :data:`TERMS` order."""
    return float(sum(info[f"reward_{t}"] for t in TERMS))


__all__ = ["INFO_KEYS", "INFO_MODES", "step_infos", "step_reward"]
