"""K warehouse copies stepped as one batch: the learners' vector environment.

Every robot of every copy is one *slot*: slot ``copy * n_robots + robot``. Observations,
rewards and done flags are numpy arrays over the slots, in the Gymnasium vector layout
(``gymnasium.vector.VectorEnv``, autoreset in the same step). Each copy is a
:class:`~acodwa_env.env.warehouse_env.WarehouseEnv` (its tasks, world, random streams and step
bookkeeping), but the step is driven here: the physics of every copy, then the lidar of all
robots of all copies in one kernel call (:func:`~acodwa_env.sim.lidar.raycast_batch`), one
observation build and one reward sum over all slots. Slot values equal those of K independent
:func:`acodwa_env.parallel_env` copies bit for bit (``tests/test_vector_env.py``).

Finished robots (the rule, ``docs/environment.md``):

- A robot that terminates or is truncated reports it in its slot at that step, with its reward
  and its last real observation in ``infos["final_obs"]``; the slot's returned observation is
  then all zeros (black death).
- While the rest of its copy drives on, the slot returns a zero observation, reward 0 and
  ``terminated = truncated = False``; its action is ignored.
- When the copy's last robot finishes, the copy resets (no seed: it continues its own seed
  sequence) in the same step: every slot of the copy returns the first observation of the next
  episode, and the slots that were already zero report ``terminated = True`` with a zero
  ``final_obs`` (the end of a zero-reward stretch, whose value is 0).

Seeding: ``reset(seed=s)`` resets copy ``i`` with ``seed = s + i`` (exactly what
``parallel_env().reset(seed=s + i)`` does); a list of K seeds seeds copy ``i`` with the i-th.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from acodwa_env.config import EnvConfig, load_config
from acodwa_env.env.infos import step_infos
from acodwa_env.env.rewards import GoalDistance, reward_term_array, term_sums
from acodwa_env.env.warehouse_env import WarehouseEnv, end_flags, goal_progress
from acodwa_env.errors import ActionError, ConfigError
from acodwa_env.kinematics import decode_actions
from acodwa_env.sim.lidar import footprint_clearance_batch, raycast_batch

#: Info modes of the vector env: ``lean`` (final observations only) or ``full`` (per-slot infos).
VECTOR_INFO_MODES = ("lean", "full")


def check_num_envs(num_envs: Any) -> int:
    """The number of copies as an int, or a :class:`ConfigError` naming the value and the fix."""
    if (
        isinstance(num_envs, (bool, np.bool_))
        or not isinstance(num_envs, (numbers.Integral, np.integer))
        or num_envs < 1
    ):
        raise ConfigError(
            f"num_envs={num_envs!r}: the number of warehouse copies is an int >= 1; got "
            f"{type(num_envs).__name__} {num_envs!r} (e.g. vector_env(num_envs=8))"
        )
    return int(num_envs)


class VectorWarehouse(gymnasium.vector.VectorEnv):
    """K warehouse copies in one process, one slot per robot per copy (module docstring).

    Args:
        num_envs: number of copies K (an int >= 1).
        config: the copies' configuration (as for :func:`acodwa_env.parallel_env`).
        infos: ``"lean"`` (default): ``infos`` holds only ``final_obs``/``_final_obs`` on steps
            where a slot finished; ``"full"``: also ``infos["agents"]``, the per-slot info
            mappings of :func:`acodwa_env.parallel_env` (``{}`` for zero slots).
        overrides: dotted config overrides.
        **kwargs: config overrides (``n_robots=4``).

    Attributes:
        num_envs: the number of slots (K x n_robots), as Gymnasium vector envs count them.
        num_copies: K.
        n_robots: robots per copy.
        envs: the copies (read their ``episode_context`` or ``state`` freely; do not step them).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012 -- Gymnasium reads it

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | Mapping[str, Any] | str | None = None,
        infos: Literal["lean", "full"] = "lean",
        overrides: list[str] | None = None,
        **kwargs: Any,
    ) -> None:
        k = check_num_envs(num_envs)
        if infos not in VECTOR_INFO_MODES:
            raise ConfigError(f"infos={infos!r}: use one of {VECTOR_INFO_MODES}")
        cfg = load_config(config, overrides)
        if kwargs:
            cfg = load_config(cfg, kwargs)
        if cfg.infos == "full":  # the copies' own infos are built only on full request
            cfg = load_config(cfg, {"infos": "numeric"})
        self.config = cfg
        self.infos_mode = infos
        self.envs = [WarehouseEnv(cfg) for _ in range(k)]
        self.num_copies = k
        self.n_robots = cfg.n_robots
        self.num_envs = k * cfg.n_robots
        first = self.envs[0]
        self._builder = first._obs
        self._field = first._field
        self.single_observation_space = first._obs.space
        self.single_action_space = first._action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        s = self.num_envs
        # slot-wide episode state; each copy's own arrays are views of its rows (see _bind)
        self._goals = np.zeros((s, 2))
        self._dist = np.zeros(s)
        self._alive = np.zeros(s, dtype=bool)
        self._tasks_done = np.zeros(s, dtype=np.int64)
        self._goal_distance = GoalDistance(first.layout.grid)
        for env in self.envs:  # one cache of Dijkstra fields for every copy
            env._goal_distance._cache = self._goal_distance._cache
        # robot rows of the lidar's body table (x, y, theta, half sizes, box, owner in copy)
        self._robot_bodies = np.zeros((s, 7))
        self._robot_bodies[:, 3] = cfg.robot.length / 2
        self._robot_bodies[:, 4] = cfg.robot.width / 2
        self._robot_bodies[:, 6] = np.tile(np.arange(cfg.n_robots), k)
        self._robot_starts = np.arange(0, s + 1, cfg.n_robots, dtype=np.int64)
        self._bare = (
            cfg.obstacles.n_workers + cfg.obstacles.n_carts == 0
            and cfg.finished_robots == "obstacle"
        )
        self._started = False

    # ------------------------------------------------------------------ helpers
    def _empty_obs(self) -> NDArray[np.float32] | dict[str, NDArray[np.float32]]:
        space = self.single_observation_space
        if isinstance(space, spaces.Dict):
            return {
                key: np.zeros((self.num_envs, *(sub.shape or ())), dtype=np.float32)
                for key, sub in space.spaces.items()
            }
        return np.zeros((self.num_envs, *(space.shape or ())), dtype=np.float32)

    def _put_copy_obs(self, obs: Any, c: int, per_agent: Mapping[str, Any]) -> None:
        """Writes a copy's per-agent observations (a reset's) into rows of ``obs``."""
        n = self.n_robots
        names = self.envs[c].possible_agents
        if isinstance(obs, dict):
            for key, arr in obs.items():
                arr[c * n : (c + 1) * n] = np.stack([per_agent[a][key] for a in names])
        else:
            obs[c * n : (c + 1) * n] = np.stack([per_agent[a] for a in names])

    def _bind(self, c: int) -> None:
        """Makes copy ``c``'s episode arrays views of its rows of the slot-wide arrays."""
        env = self.envs[c]
        rows = slice(c * self.n_robots, (c + 1) * self.n_robots)
        for name in ("_goals", "_dist", "_alive", "_tasks_done"):
            big = getattr(self, name)
            big[rows] = getattr(env, name)
            setattr(env, name, big[rows])

    @staticmethod
    def _rows(obs: Any, mask: NDArray[np.bool_], value: Any = 0.0) -> None:
        if isinstance(obs, dict):
            for arr in obs.values():
                arr[mask] = value
        else:
            obs[mask] = value

    @staticmethod
    def _copy_obs(obs: Any) -> Any:
        return {k: v.copy() for k, v in obs.items()} if isinstance(obs, dict) else obs.copy()

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Resets every copy.

        Args:
            seed: an int ``s`` (copy ``i`` gets ``s + i``), a sequence of K ints, or None (each
                copy continues its own seed sequence; fresh entropy on the very first reset).
            options: unused; accepted for API compatibility.

        Returns:
            Observations of all slots and the infos (``{}``; with ``infos="full"``,
            ``infos["agents"]`` holds the copies' reset infos per slot).
        """
        k = self.num_copies
        if seed is None:
            seeds: list[int | None] = [None] * k
        elif isinstance(seed, (numbers.Integral, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(k)]
        elif isinstance(seed, Sequence) and len(seed) == k:
            seeds = list(seed)
        else:
            raise ConfigError(
                f"reset(seed={seed!r}): give an int s (copy i is seeded s + i), {k} ints "
                "(one per copy) or None"
            )
        obs = self._empty_obs()
        slot_infos: list[dict[str, Any]] = []
        for c, env in enumerate(self.envs):
            per_agent, infos = env.reset(seed=seeds[c])
            self._bind(c)
            self._put_copy_obs(obs, c, per_agent)
            slot_infos.extend(infos[a] for a in env.possible_agents)
        self._started = True
        out: dict[str, Any] = {}
        if self.infos_mode == "full":
            out["agents"] = slot_infos
        return obs, out

    def _targets(self, actions: Any) -> NDArray[np.float64]:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ActionError(
                f"actions must be a float array of shape ({self.num_envs}, 2); got "
                f"{type(actions).__name__} ({exc})"
            ) from exc
        if a.shape != (self.num_envs, 2):
            raise ActionError(
                f"actions have shape {a.shape}, expected ({self.num_envs}, 2): one (linear, "
                f"angular) row per slot ({self.num_copies} copies x {self.n_robots} robots)"
            )
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1)).tolist()
            raise ActionError(f"actions of slots {bad} are not finite; send finite values")
        return decode_actions(a, self.config.robot.limits)

    def step(self, actions: Any) -> tuple[Any, NDArray, NDArray, NDArray, dict[str, Any]]:
        """Advances every copy by one control period.

        Args:
            actions: (num_envs, 2) actions in [-1, 1] (finite; clipped), one row per slot;
                rows of zero slots are ignored.

        Returns:
            observations, rewards (float64), terminated, truncated (bool) per slot, and the
            infos: ``final_obs`` and its mask ``_final_obs`` on steps where a slot finished;
            ``agents`` (per-slot infos) with ``infos="full"``.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        targets = self._targets(actions)
        n, k, s = self.n_robots, self.num_copies, self.num_envs
        cfg = self.config
        envs = self.envs
        active = self._alive.copy()  # live before the step
        goals = self._goals
        # the acceleration window of every robot of every copy at once (elementwise)
        before = np.concatenate([env.world.state()[1] for env in envs])  # type: ignore[union-attr]
        commands = cfg.robot.limits.clamp_commands(before, targets, cfg.physics.dt)
        commands[~active] = 0.0
        poses = np.empty((s, 3))
        vel = np.empty((s, 2))
        events = np.empty((s, 3), dtype=np.int64)
        cycles = np.empty(k, dtype=np.int64)
        for c, env in enumerate(envs):
            world = env.world
            assert world is not None
            rows = slice(c * n, (c + 1) * n)
            world.advance(commands[rows])
            env.num_cycles += 1
            cycles[c] = env.num_cycles
            poses[rows], vel[rows] = world.state()
            events[rows] = world.contacts.new_events
        reached, progress, dist_now = goal_progress(
            self._goal_distance, poses, goals, self._dist, active, cfg.tasks.goal_tolerance
        )
        if reached.any():
            for c in np.flatnonzero(reached.reshape(k, n).any(axis=1)).tolist():
                rows = slice(c * n, (c + 1) * n)
                dist_now[rows] = envs[c]._next_tasks(poses[rows], reached[rows], dist_now[rows])
        self._dist[:] = dist_now
        world = envs[0].world
        assert world is not None
        if self._bare:  # the robots are the only bodies: their rows, copy after copy
            bodies = self._robot_bodies
            bodies[:, :3] = poses
            body_start = self._robot_starts
        else:
            parts = [env.world.bodies(poses[c * n : (c + 1) * n]) for c, env in enumerate(envs)]  # type: ignore[union-attr]
            bodies = np.concatenate(parts)
            body_start = np.zeros(k + 1, dtype=np.int64)
            np.cumsum([len(b) for b in parts], out=body_start[1:])
        grid = world.layout.grid
        scans = raycast_batch(
            poses, active, n, world.angles, float(cfg.lidar.range), world._occ,
            float(grid.resolution), grid.origin[0], grid.origin[1], bodies, body_start,
        )  # fmt: skip
        dets = None
        if cfg.lidar.noise_std > 0 or envs[0]._perception is not None:
            det_parts = []
            for c, env in enumerate(envs):
                rows = slice(c * n, (c + 1) * n)
                scans[rows] = env._noisy(scans[rows])
                if env._perception is not None:
                    own = bodies[body_start[c] : body_start[c + 1]]
                    live = np.flatnonzero(active[rows])
                    det_parts.append(env._camera(poses[rows], own, live).copy())
            dets = np.concatenate(det_parts) if det_parts else None
        every = np.arange(s)
        obs = self._builder.arrays(scans, poses, vel, goals, every, dets)
        terms = reward_term_array(cfg.rewards, progress, reached, events)
        rewards = term_sums(terms)
        dead = ~active
        rewards[dead] = 0.0
        full = self.infos_mode == "full"
        slot_infos: list[dict[str, Any]] = []
        if full:
            slot_infos = self._full_infos(
                active, poses, vel, goals, reached, events, terms, bodies, body_start
            )
        terminated, truncated = end_flags(
            cfg, reached, events, active, np.repeat(cycles >= envs[0].max_cycles, n)
        )
        done = terminated | truncated
        ended = []
        if done.any():
            for c in np.flatnonzero(done.reshape(k, n).any(axis=1)).tolist():
                envs[c]._retire(done[c * n : (c + 1) * n])
                if not envs[c].agents:
                    ended.append(int(c))
        self._rows(obs, dead)
        finished = terminated | truncated
        info: dict[str, Any] = {}
        if ended or finished.any():
            info["final_obs"] = self._copy_obs(obs)
            for c in ended:
                rows = slice(c * n, (c + 1) * n)
                terminated[rows] |= dead[rows]  # the zero stretch ends with the copy
                per_agent, _ = self.envs[c].reset()
                self._bind(c)
                self._put_copy_obs(obs, c, per_agent)
            ending = terminated | truncated
            info["_final_obs"] = ending
            self._rows(obs, ending & ~np.repeat(np.isin(np.arange(k), ended), n))
        if full:
            info["agents"] = slot_infos
        return obs, rewards, terminated, truncated, info

    def _full_infos(
        self,
        active: NDArray[np.bool_],
        poses: NDArray[np.float64],
        vel: NDArray[np.float64],
        goals: NDArray[np.float64],
        reached: NDArray[np.bool_],
        events: NDArray[np.int64],
        terms: NDArray[np.float64],
        bodies: NDArray[np.float64],
        body_start: NDArray[np.int64],
    ) -> list[dict[str, Any]]:
        """The per-slot infos of :func:`acodwa_env.parallel_env` (``{}`` for zero slots)."""
        n = self.n_robots
        spec = self.config.robot
        field = self._field
        clearance = footprint_clearance_batch(
            poses, active, n, spec.length / 2, spec.width / 2, field.values, field.resolution,
            field.origin[0], field.origin[1], bodies, body_start,
        )  # fmt: skip
        out: list[dict[str, Any]] = []
        for c, env in enumerate(self.envs):
            world = env.world
            assert world is not None
            rows = np.arange(c * n, (c + 1) * n)
            live = rows[active[rows]]
            local = live - c * n
            per = step_infos(
                [env.possible_agents[i] for i in local],
                poses=poses[live], velocities=vel[live], goals=goals[live],
                reached=reached[live], tasks_completed=env._tasks_done[local],
                events=events[live], touching=world.contacts.touching[local] > 0,
                clearance=clearance[live], terms=terms[live], time=world.time, full=False,
            )  # fmt: skip
            out.extend(per.get(a, {}) for a in env.possible_agents)
        return out

    def close(self, **kwargs: Any) -> None:
        """Closes the copies."""
        for env in self.envs:
            env.close()


__all__ = ["VECTOR_INFO_MODES", "VectorWarehouse", "check_num_envs"]
