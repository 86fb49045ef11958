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

from collections.abc import Mapping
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
#: Info modes: ``numeric`` (flat, fixed keys) and ``full`` (numeric plus nested views, context).
INFO_MODES = ("numeric", "full")


def step_info(
    *,
    pose: NDArray[np.float64],
    velocity: NDArray[np.float64],
    goal: NDArray[np.float64],
    reached: bool,
    tasks_completed: int,
    events: NDArray[np.int64],
    touching: NDArray[np.bool_],
    clearance: float,
    terms: Mapping[str, float],
    time: float,
    full: bool,
) -> dict[str, Any]:
    """One agent's info for one step.

    Args:
        pose: true pose (x, y, theta) after the step.
        velocity: measured (v, w).
        goal: current goal, world frame.
        reached: whether the robot reached a goal during this step.
        tasks_completed: goals reached so far this episode.
        events: new collision events per kind of :data:`~acodwa_env.sim.contacts.KINDS`.
        touching: whether the robot touches each kind now.
        clearance: footprint clearance to the nearest body, m.
        terms: the named reward terms of this step (:data:`~acodwa_env.env.rewards.TERMS`).
        time: simulated seconds since reset.
        full: add the nested ``collisions``, ``in_contact`` and ``reward_terms`` dicts.

    Returns:
        The info mapping (keys :data:`INFO_KEYS`, plus the nested views when ``full``).
    """
    ev = [int(e) for e in events]
    touch = [bool(t) for t in touching]
    info: dict[str, Any] = {
        "pose": np.array(pose, dtype=np.float64),
        "velocity": np.array(velocity, dtype=np.float64),
        "goal": np.array(goal, dtype=np.float64),
        "reached_goal": bool(reached),
        "tasks_completed": int(tasks_completed),
    }
    info |= {f"collisions_{k}": e for k, e in zip(KINDS, ev, strict=True)}
    info |= {f"in_contact_{k}": t for k, t in zip(KINDS, touch, strict=True)}
    info["min_clearance"] = float(clearance)
    info |= {f"reward_{t}": float(terms[t]) for t in TERMS}
    info["time"] = float(time)
    if full:
        info["collisions"] = dict(zip(KINDS, ev, strict=True))
        info["in_contact"] = dict(zip(KINDS, touch, strict=True))
        info["reward_terms"] = {t: float(terms[t]) for t in TERMS}
    return info


def step_reward(info: Mapping[str, Any]) -> float:
    """The step reward: the sum of the info's ``reward_<term>`` values, in :data:`TERMS` order."""
    return float(sum(info[f"reward_{t}"] for t in TERMS))


__all__ = ["INFO_KEYS", "INFO_MODES", "step_info", "step_reward"]
