"""The PettingZoo parallel environment of the paper's multi-robot warehouse."""

from __future__ import annotations

import numbers
from array import array
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from acodwa_env.config import EnvConfig, load_config, substep_motion_problem
from acodwa_env.env.infos import step_infos
from acodwa_env.env.observations import ObservationBuilder
from acodwa_env.env.rendering import Overlay, Renderer
from acodwa_env.env.rewards import TERMS, GoalDistance, reward_term_array, term_sums
from acodwa_env.env.tasks import TaskSampler
from acodwa_env.errors import ActionError, ConfigError, TaskError
from acodwa_env.fleet import FleetChannel
from acodwa_env.kinematics import decode_actions
from acodwa_env.layouts import Layout, load_layout
from acodwa_env.policy import EpisodeContext
from acodwa_env.sim.layout import WALL_THICKNESS
from acodwa_env.sim.world import World

#: random start draws before an episode whose starts keep overlapping is refused
START_DRAWS = 50
#: overlap of a given start's footprint (m) accepted as within the physics' collision slop
GIVEN_START_OVERLAP = 0.01


def goal_progress(
    goal_distance: GoalDistance,
    poses: NDArray[np.float64],
    goals: NDArray[np.float64],
    dist_before: NDArray[np.float64],
    alive: NDArray[np.bool_],
    tolerance: float,
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Arrivals and geodesic progress of robots after a step, elementwise per robot.

    Args:
        goal_distance: the floor plan's geodesic distance.
        poses: (m, 3) poses after the step.
        goals: (m, 2) goals.
        dist_before: (m,) geodesic distance to the goal before the step.
        alive: (m,) robots still driving.
        tolerance: arrival radius, m.

    Returns:
        Goals reached (m,), progress (m,) in metres (0 where either distance is infinite: no
        progress is credited towards a goal that cannot be reached) and the distance now (m,).
    """
    d_goal = np.hypot(poses[:, 0] - goals[:, 0], poses[:, 1] - goals[:, 1])
    reached = alive & (d_goal <= tolerance)
    dist_now = goal_distance.distance(poses[:, :2], goals)
    both = np.isfinite(dist_before) & np.isfinite(dist_now)
    progress = np.where(both, dist_before - np.where(both, dist_now, 0.0), 0.0)
    return reached, progress, dist_now


def end_flags(
    config: EnvConfig,
    reached: NDArray[np.bool_],
    events: NDArray[np.int64],
    alive: NDArray[np.bool_],
    truncate: bool | NDArray[np.bool_],
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Terminated and truncated flags (m,) of a step, False for robots not alive before it.

    A robot terminates on arrival (single mode) or on a new collision with
    ``terminate_on_collision``; it is truncated where ``truncate`` (``max_cycles`` reached)
    unless it terminated.
    """
    term = reached & alive if config.tasks.mode != "handling" else np.zeros_like(alive)
    if config.terminate_on_collision:
        term = term | (alive & events.any(axis=1))
    trunc = alive & ~term & truncate
    return term, trunc


class WarehouseEnv(ParallelEnv):
    """Multi-robot warehouse with shelves, moving workers and differential-drive robots.

    ## Description
    The site of "Obstacle avoidance path of wheeled agricultural handling robots in warehouse
    based on improved ACO-DWA algorithm": a grid of shelves (packaged ``paper_30x30``: 30 m x
    30 m, 1 m cells, 2 m aisles) simulated with pymunk. Robots are 0.7 x 0.5 m, 100 kg dynamic
    bodies pulled by a kinematic control body through force-bounded joints (pymunk's tank
    pattern), so they stop at shelves and can be pushed. Workers (circles) and carts (boxes)
    walk scripted routes along the aisles. Each robot drives to its goal; in handling mode it
    then receives the next task (pick-up shelf face <-> drop-off station).

    ## Agents
    ``robot_0 ... robot_{n-1}``. A robot leaves ``agents`` when it reaches its goal (single mode),
    when it collides with ``terminate_on_collision``, or at ``max_cycles``. A finished robot
    stays parked as an obstacle (``finished_robots="obstacle"``) or vanishes (``"remove"``).

    ## Action space
    ``Box(-1, 1, (2,), float32)`` per robot, decoded by
    :func:`acodwa_env.kinematics.decode_action` into a (v, w) target with
    ``v = v_min + (a0 + 1)/2 (v_max - v_min)``, ``w = a1 w_max`` (defaults v in [0, 2] m/s,
    w in [-2.5, 2.5] rad/s). The drive then applies the acceleration window
    (a_lin = a_brake = 1 m/s², alpha = 3 rad/s²). Finite values outside [-1, 1] are clipped;
    NaN/inf, a wrong shape or an unknown agent raise :class:`acodwa_env.errors.ActionError`
    and leave the state unchanged. Actions for robots that already finished are ignored.

    ## Observation space
    ``Dict(lidar, goal, velocity, pose)`` (see :mod:`acodwa_env.env.observations`), or one flat
    normalised ``Box`` with ``observation="flat"``. :meth:`state` gives a global vector for
    centralised critics.

    ## Rewards
    A weighted sum of named terms, each reported in ``infos[agent]["reward_<term>"]``:

    ==================  ======  ===============================================
    term                weight  per step
    ==================  ======  ===============================================
    progress            1.0     shortest-path metres gained towards the goal
    goal                10.0    on reaching a goal
    collision_robot     -5.0    per new robot-robot event
    collision_static    -2.0    per new robot-shelf/wall event
    collision_obstacle  -5.0    per new robot-worker/cart event
    time                -0.01   every step
    ==================  ======  ===============================================

    ## Starting state
    Starts and goals are explicit (``tasks.starts``/``tasks.goals``), rows of a MovingAI
    ``.scen`` file, or distinct random free cells with goals at least ``tasks.min_distance``
    away and reachable. Random headings. All randomness comes from ``reset(seed)`` through
    independent streams (tasks, obstacles, sensor noise), so enabling noise does not move
    the spawn points.

    ## Infos
    One flat mapping per agent with the same keys every step, reset included
    (:data:`acodwa_env.env.infos.INFO_KEYS`: pose, velocity, goal, collision and contact flags
    by kind, clearance, reward terms, time), each a number or a fixed-shape array
    (``infos="numeric"``, default). ``infos="full"`` adds the nested ``collisions``,
    ``in_contact`` and ``reward_terms`` dicts and, at reset, the ``context``. The
    :class:`~acodwa_env.policy.EpisodeContext` is :meth:`episode_context` in either mode.

    ## Episode end
    Per robot: terminated on arrival (``|p - goal| <= tasks.goal_tolerance``) in single mode,
    truncated after ``max_cycles`` control steps (0.1 s each by default).

    ## Arguments
    ``WarehouseEnv(config=None, render_mode=None, **overrides)``: ``config`` is an
    :class:`acodwa_env.config.EnvConfig`, a dict or a YAML path; keyword overrides are config
    fields (``n_robots=8``, ``max_cycles=300``, ``robot={"v_max": 1.5}``); ``overrides=[...]``
    takes dotted strings (``"lidar.n_rays=64"``).

    ## Version history
    * v0: first release.
    """

    metadata = {  # noqa: RUF012 -- PettingZoo reads a class attribute
        "name": "warehouse_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | Mapping[str, Any] | str | None = None,
        render_mode: str | None = None,
        overrides: list[str] | None = None,
        **kwargs: Any,
    ) -> None:
        cfg = load_config(config, overrides)
        if kwargs:
            cfg = load_config(cfg, kwargs)
        modes: list[str] = list(self.metadata["render_modes"])  # type: ignore[call-overload]
        if render_mode is not None and render_mode not in modes:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        self.config = cfg
        self.render_mode = render_mode
        self.layout: Layout = load_layout(cfg.layout, resolution=cfg.cell_size)
        statics = {
            "half the thinnest shelf of the map": self.layout.grid.thinnest_obstacle() / 2,
            "half the wall thickness": WALL_THICKNESS / 2,
        }
        problem = substep_motion_problem(cfg, statics)
        if problem:
            raise ConfigError(f"layout {self.layout.name!r}: {problem}")
        self.max_cycles = cfg.max_cycles
        self.possible_agents = [f"robot_{i}" for i in range(cfg.n_robots)]
        self.agent_name_mapping = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._obs = ObservationBuilder(cfg, self.layout.grid)
        self._action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs.space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._action_space)
        n_obs = cfg.obstacles.n_workers + cfg.obstacles.n_carts
        self._state_space = spaces.Box(-np.inf, np.inf, (cfg.n_robots * 9 + n_obs * 4,), np.float32)
        self._goal_distance = GoalDistance(self.layout.grid)
        self._field = self.layout.grid.signed_distance_field(0.05)
        self._reach_cache: dict[str, Any] = {}
        self._perception: Any = None
        if cfg.perception.enabled:
            from acodwa_env.perception import Perception

            pc = cfg.perception
            self._perception = Perception(self.layout, pc.camera or None, pc.pipeline or None)
        self._detections: NDArray[np.float32] | None = None
        self._renderer: Renderer | None = None
        self._window: Any = None
        self._overlays: dict[int, Overlay] = {}
        self._root: np.random.SeedSequence | None = None
        self.world: World | None = None
        self.num_cycles = 0

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Space:
        """The (shared) observation space of ``agent``."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """The (shared) action space of ``agent``."""
        return self.action_spaces[agent]

    @property
    def state_space(self) -> spaces.Box:
        """Space of :meth:`state`."""
        return self._state_space

    # ------------------------------------------------------------------ reset
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Starts a new episode.

        Args:
            seed: seeds the episode's random streams; later resets without a seed continue the
                sequence deterministically.
            options: unused; accepted for API compatibility.

        Returns:
            Observations and infos (with ``infos="full"``, ``infos[agent]["context"]`` holds
            the EpisodeContext; in either mode :meth:`episode_context` returns it).
        """
        if seed is not None and (
            isinstance(seed, (bool, np.bool_))
            or not isinstance(seed, (int, np.integer))
            or seed < 0
        ):
            raise ConfigError(
                f"reset(seed={seed!r}): a seed is an int >= 0 or None; got "
                f"{type(seed).__name__} {seed!r}"
            )
        if seed is not None or self._root is None:
            self._root = np.random.SeedSequence(int(seed) if seed is not None else None)
        return self._start_episode(self._root.spawn(1)[0])

    def _start_episode(
        self, episode: np.random.SeedSequence
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        """Builds the episode of ``episode``'s random streams (reset, and unpickling)."""
        # keep an unspawned copy: spawning advances a SeedSequence's child counter
        self._episode = np.random.SeedSequence(
            episode.entropy, spawn_key=episode.spawn_key, pool_size=episode.pool_size
        )
        # the validated (v, w) targets of every step, packed: 16 bytes per robot and step
        self._targets_log = array("d")
        task_ss, obstacle_ss, noise_ss = episode.spawn(3)
        self._task_rng = np.random.default_rng(task_ss)
        self._noise_rng = np.random.default_rng(noise_ss)
        cfg = self.config
        sampler = TaskSampler(self.layout, cfg, self._task_rng, self._reach_cache)
        # random starts (cells and headings) are drawn again while a footprint touches a shelf,
        # a wall or another robot (on floor plans with cells smaller than the robot: a touch
        # would count a contact event before any action); given starts are the user's, and an
        # overlap deeper than the physics' slop there is an error
        drawn = cfg.tasks.starts is None and cfg.tasks.scenario is None
        allowed = 0.0 if drawn else GIVEN_START_OVERLAP
        for attempt in range(1, START_DRAWS + 1):
            starts, goals, start_cells = sampler.starts_and_goals()
            ob = cfg.obstacles
            cells = sampler.obstacle_cells(ob.n_workers + ob.n_carts, start_cells)
            world = World(
                self.layout, cfg, starts, cells, np.random.default_rng(obstacle_ss), self._field
            )
            poses0, _ = world.state()
            overlap = world.clearance(poses0, world.bodies(poses0), np.ones(cfg.n_robots, bool))
            bad = np.flatnonzero(overlap < -allowed)
            if not len(bad):
                break
            if drawn and attempt < START_DRAWS:
                continue
            i = int(bad[0])
            tries = f" in each of {START_DRAWS} random draws" if drawn else ""
            raise TaskError(
                f"the footprint of robot_{i} at start {tuple(np.round(starts[i], 3))} overlaps a "
                f"shelf, wall or robot by {-overlap[i]:.3f} m{tries}; move the start or turn "
                "it, or use fewer robots"
            )
        self._sampler = sampler
        self.world = world
        n = cfg.n_robots
        self.agents = list(self.possible_agents)
        self.num_cycles = 0
        self._goals = goals.astype(np.float64)
        self._alive = np.ones(n, dtype=bool)
        self._present = np.ones(n, dtype=bool)
        self._tasks_done = np.zeros(n, dtype=np.int64)
        self._overlays = {}
        self._detections = None
        self._starts = starts
        poses, _ = self.world.state()
        self._dist = self._goal_distance.distance(poses[:, :2], self._goals)
        fleet = FleetChannel() if cfg.fleet_channel else None
        self._contexts = {
            a: EpisodeContext(
                agent=a,
                layout=self.layout,
                start=(float(starts[i, 0]), float(starts[i, 1]), float(starts[i, 2])),
                goal=(float(goals[i, 0]), float(goals[i, 1])),
                robot=cfg.robot,
                lidar=cfg.lidar,
                ray_angles=self.world.angles.copy(),
                dt=cfg.physics.dt,
                goal_tolerance=cfg.tasks.goal_tolerance,
                fleet=fleet,
            )
            for i, a in enumerate(self.possible_agents)
        }
        obs, infos, _ = self._observe(poses, np.zeros(n, bool), None, None)
        if cfg.infos == "full":
            for a in self.agents:
                infos[a]["context"] = self._contexts[a]
        return obs, infos

    def episode_context(self, agent: str) -> EpisodeContext:
        """What ``agent`` knows at the start of the episode (floor plan, start, goal, specs)."""
        if self.world is None:
            raise RuntimeError("call reset() before episode_context()")
        return self._contexts[agent]

    # ------------------------------------------------------------------ step
    def _decode(self, actions: Mapping[str, Any]) -> NDArray[np.float64]:
        """Validates every action first, then decodes them all (state untouched on error)."""
        if not isinstance(actions, Mapping):
            raise ActionError(
                f"actions must be a dict agent -> array, got {type(actions).__name__}"
            )
        agents = self.agents
        if len(actions) == len(agents) and all(
            type(actions.get(a)) is np.ndarray
            and actions[a].shape == (2,)
            and actions[a].dtype.kind == "f"
            for a in agents
        ):  # the common case, one float array per live agent: validated in one go
            acts = np.array([actions[a] for a in agents], dtype=np.float64)
            if np.isfinite(acts).all():
                targets = np.zeros((self.config.n_robots, 2))
                targets[self._alive] = decode_actions(acts, self.config.robot.limits)
                return targets
        mapping = self.agent_name_mapping
        for name in actions:
            if name not in mapping:
                raise ActionError(
                    f"action for unknown agent {name!r}; agents are {self.possible_agents}"
                )
        rows = []
        for name in self.agents:
            if name not in actions:
                missing = [a for a in self.agents if a not in actions]
                raise ActionError(f"no action for live agents {missing}; give one per agent")
            raw = actions[name]
            try:
                arr = np.asarray(raw)
                if arr.dtype.kind not in "biufO":  # bool and Python objects cast below
                    raise TypeError(f"dtype {arr.dtype}")
                if arr.dtype.kind == "O" and not all(
                    isinstance(v, (numbers.Real, np.bool_)) for v in arr.ravel()
                ):  # astype would parse strings ("0.5") and call __float__ on anything
                    raise TypeError("elements that are not real numbers")
                a = arr.astype(np.float64)
            except (TypeError, ValueError, OverflowError) as exc:
                raise ActionError(
                    f"action of {name} is not a real number array ({raw!r}: {exc}); give a "
                    "float array of shape (2,)"
                ) from exc
            if a.shape != (2,):
                raise ActionError(
                    f"action of {name} has shape {a.shape}, expected (2,) = (linear, angular) "
                    "in [-1, 1]"
                )
            rows.append(a)
        targets = np.zeros((self.config.n_robots, 2))
        if not rows:
            return targets
        acts = np.stack(rows)
        if not np.isfinite(acts).all():
            bad = [n for n, r in zip(self.agents, rows, strict=True) if not np.isfinite(r).all()]
            raise ActionError(
                f"actions of {bad} are not finite; NaN/inf are never clipped, send finite values"
            )
        idx = [mapping[a] for a in self.agents]
        targets[idx] = decode_actions(acts, self.config.robot.limits)
        return targets

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advances all robots by one control period.

        Args:
            actions: one action per live agent.

        Returns:
            observations, rewards, terminations, truncations, infos of the agents that were
            live before the step. Once every agent is done the episode is over: ``step`` then
            returns five empty dicts and does not advance time (``num_cycles`` stays at most
            ``max_cycles``); call ``reset()`` for the next episode.
        """
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            return {}, {}, {}, {}, {}
        targets = self._decode(actions)
        self._targets_log.frombytes(np.ascontiguousarray(targets, dtype=np.float64).tobytes())
        return self._advance(targets)

    def _advance(self, targets: NDArray[np.float64]) -> tuple[dict, dict, dict, dict, dict]:
        """The step after validation: physics, tasks, rewards, observations."""
        poses, reached, progress, events = self._physics(targets)
        agents = self.agents
        live = self._live_indices()
        obs, infos, terms = self._observe(poses, reached, progress, events)
        rew = term_sums(terms).tolist()
        term, trunc = self._finish(reached, events)
        rewards = dict(zip(agents, rew, strict=True))
        terminations = dict(zip(agents, term[live].tolist(), strict=True))
        truncations = dict(zip(agents, trunc[live].tolist(), strict=True))
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _physics(
        self, targets: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.int64]]:
        """Physics and task bookkeeping of one step (the vector env does the same over copies).

        Returns:
            Poses (n, 3) after the step, goals reached (n,), geodesic progress (n,) and new
            collision events (n, 3).
        """
        world = self.world
        if world is None:
            raise RuntimeError("call reset() before step()")
        world.step(targets, self._alive)
        self.num_cycles += 1
        poses, _ = world.state()
        reached, progress, dist_now = goal_progress(
            self._goal_distance, poses, self._goals, self._dist, self._alive,
            self.config.tasks.goal_tolerance,
        )  # fmt: skip
        self._dist = self._next_tasks(poses, reached, dist_now)
        return poses, reached, progress, world.contacts.new_events

    def _next_tasks(
        self,
        poses: NDArray[np.float64],
        reached: NDArray[np.bool_],
        dist_now: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Counts the goals reached; in handling mode gives those robots their next goal.

        Returns:
            The geodesic distance (n,) of every robot to its (possibly new) goal.
        """
        if not reached.any():
            return dist_now
        if self.config.tasks.mode != "handling":
            self._tasks_done[reached] += 1
            return dist_now
        grid = self.layout.grid
        for i in np.flatnonzero(reached):
            self._tasks_done[i] += 1
            here = grid.world_to_cell(poses[i, 0], poses[i, 1])
            goal = grid.world_to_cell(self._goals[i, 0], self._goals[i, 1])
            self._goals[i] = self._sampler.next_handling_goal(int(self._tasks_done[i]), here, goal)
        return self._goal_distance.distance(poses[:, :2], self._goals)

    def _finish(
        self, reached: NDArray[np.bool_], events: NDArray[np.int64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Ends the robots that finished this step; terminated and truncated flags (n,).

        Flags of robots that were not live before the step are False.
        """
        term, trunc = end_flags(
            self.config, reached, events, self._alive, self.num_cycles >= self.max_cycles
        )
        done = term | trunc
        if done.any():
            self._retire(done)
        return term, trunc

    def _retire(self, done: NDArray[np.bool_]) -> None:
        """Takes the robots ``done`` (n,) out of ``agents`` (and of the world with ``remove``)."""
        for k in np.flatnonzero(done):
            self._alive[k] = False
            if self.config.finished_robots == "remove":
                self.world.remove_robot(int(k))  # type: ignore[union-attr]
                self._present[k] = False
        names = self.possible_agents
        self.agents = [names[k] for k in np.flatnonzero(self._alive)]

    def _live_indices(self) -> NDArray[np.int64]:
        """Robot indices of ``self.agents``, in order."""
        return np.flatnonzero(self._alive)

    def _observe(
        self,
        poses: NDArray[np.float64],
        reached: NDArray[np.bool_],
        progress: NDArray[np.float64] | None,
        events: NDArray[np.int64] | None,
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]], NDArray[np.float64]]:
        """Observations, infos and reward terms (m, 6) of the live agents."""
        world = self.world
        assert world is not None
        live = self._live_indices()
        active = self._alive
        bodies = world.bodies(poses)
        scans = self._noisy(world.scan(poses, bodies, active))
        _, vel = world.state()
        clearance = world.clearance(poses, bodies, active)
        dets = self._camera(poses, bodies, live) if self._perception is not None else None
        built = self._obs.build(scans, poses, vel, self._goals, live, dets)
        obs: dict[str, Any] = dict(zip(self.agents, built, strict=True))
        n = self.config.n_robots
        ev = np.zeros((n, 3), dtype=np.int64) if events is None else events
        gained = np.zeros(n) if progress is None else progress
        terms = reward_term_array(self.config.rewards, gained[live], reached[live], ev[live])
        infos = step_infos(
            self.agents,
            poses=poses[live],
            velocities=vel[live],
            goals=self._goals[live],
            reached=reached[live],
            tasks_completed=self._tasks_done[live],
            events=ev[live],
            touching=world.contacts.touching[live] > 0,
            clearance=clearance[live],
            terms=terms,
            time=world.time,
            full=self.config.infos == "full",
        )
        return obs, infos, terms

    def _noisy(self, scans: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lidar ranges (n, n_rays) with the configured sensor noise (drawn for every row)."""
        lid = self.config.lidar
        if lid.noise_std > 0:
            noise = self._noise_rng.normal(0.0, lid.noise_std, size=scans.shape)
            return np.clip(scans + noise, 0.0, lid.range)
        return scans

    def _camera(
        self, poses: NDArray[np.float64], bodies: NDArray[np.float64], live: NDArray[np.int64]
    ) -> NDArray[np.float32]:
        """Encoded camera detections (n, n_slots, 6) of the live robots (eqs 1-8)."""
        from acodwa_env.perception import encode_detections

        pc = self.config.perception
        n = self.config.n_robots
        if self._detections is None:
            self._detections = np.zeros((n, pc.n_slots, 6), dtype=np.float32)
        if (self.num_cycles - 1) % pc.every != 0 and self.num_cycles > 0:
            return self._detections
        heights = {"robot": 0.4, "worker": 1.7, "cart": 1.0}
        rows = []
        for b in bodies:
            owner = int(b[6])
            cls = "robot" if owner >= 0 else ("worker" if b[5] == 1.0 else "cart")
            rows.append((b[0], b[1], b[2], 2 * b[3], 2 * b[4], heights[cls], cls, owner))
        rng = self._noise_rng if pc.noise else None
        max_range = ObservationBuilder.det_range(self.config)
        for i in live:
            objs = [r[:7] for r in rows if r[7] != i]
            dets = self._perception.observe(poses[i], objs, rng, pc.lighting or None)
            self._detections[i] = encode_detections(dets, pc.n_slots, max_range)
        return self._detections

    # ------------------------------------------------------------------ extras
    def state(self) -> NDArray[np.float32]:
        """Global state for centralised critics.

        Per robot (9 values): x, y normalised to [-1, 1], cos, sin, v / v_max, w / w_max, goal x,
        goal y normalised, and 1 if the robot is still driving; then per moving obstacle x, y,
        vx, vy (normalised by the site size and obstacle speed).
        """
        if self.world is None:
            raise RuntimeError("call reset() before state()")
        x0, y0, x1, y1 = self.layout.grid.extent
        sx, sy = (x1 - x0) / 2, (y1 - y0) / 2
        poses = self.world.poses()
        vel = self.world.velocities(poses)
        r = self.config.robot
        rob = np.column_stack(
            [
                (poses[:, 0] - x0) / sx - 1, (poses[:, 1] - y0) / sy - 1,
                np.cos(poses[:, 2]), np.sin(poses[:, 2]),
                vel[:, 0] / r.v_max, vel[:, 1] / r.w_max,
                (self._goals[:, 0] - x0) / sx - 1, (self._goals[:, 1] - y0) / sy - 1,
                self._alive.astype(np.float64),
            ]
        )  # fmt: skip
        parts = [rob.ravel()]
        for o in self.world.obstacles:
            px, py = o.body.position
            vx, vy = o.body.velocity
            s = max(o.speed, 1e-6)
            parts.append(np.array([(px - x0) / sx - 1, (py - y0) / sy - 1, vx / s, vy / s]))
        return np.concatenate(parts).astype(np.float32)

    def set_overlay(
        self,
        agent: str,
        polylines: list[tuple[NDArray[np.float64], tuple[int, int, int]]] | None = None,
        markers: list[tuple[float, float, float, tuple[int, int, int]]] | None = None,
    ) -> None:
        """Asks the renderer to draw a planner's paths and markers for ``agent``."""
        if agent not in self.agent_name_mapping:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        self._overlays[self.agent_name_mapping[agent]] = Overlay(
            list(polylines or []), list(markers or [])
        )

    def render(self) -> NDArray[np.uint8] | None:
        """Renders the current frame (``rgb_array``) or shows it in a window (``human``)."""
        if self.render_mode is None:
            return None
        if self.world is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            self._renderer = Renderer(
                self.layout.grid, self.layout.stations, self.config.render_size
            )
        poses = self.world.poses()
        bodies = self.world.bodies(poses)
        obstacles = bodies[bodies[:, 6] < 0] if len(bodies) else bodies
        rays = None
        if self.config.render_lidar:
            active = self._alive.copy()
            scans = self.world.scan(poses, bodies, active)
            org, end = [], []
            for i in np.flatnonzero(active):
                ang = poses[i, 2] + self.world.angles
                org.append(np.repeat(poses[i : i + 1, :2], len(ang), axis=0))
                end.append(
                    poses[i, :2] + scans[i][:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
                )
            if org:
                rays = (np.concatenate(org), np.concatenate(end))
        r = self.config.robot
        frame = self._renderer.frame(
            poses, self._present, self._goals, (r.length / 2, r.width / 2), obstacles,
            self._overlays, rays,
        )  # fmt: skip
        if self.render_mode == "rgb_array":
            return frame
        self._show(frame)
        return None

    def _show(self, frame: NDArray[np.uint8]) -> None:
        import pygame  # lazy: only the human mode needs a window

        if self._window is None:
            pygame.init()
            self._window = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
            pygame.display.set_caption("acodwa_env warehouse")
        surf = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._window.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()

    def close(self) -> None:
        """Closes the window, if any."""
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None

    def __getstate__(self) -> dict[str, Any]:
        """Pickles the configuration, the random streams and the episode's validated actions.

        pymunk does not pickle its contact cache and joint impulses, so a pickled space would
        continue a touching episode slightly differently. Instead, unpickling rebuilds the
        episode from its seed and replays the actions (deterministic, about 5,000 steps/s),
        which continues bit for bit as the original would.
        """
        return {
            "config": self.config,
            "render_mode": self.render_mode,
            "root": self._root,
            "episode": getattr(self, "_episode", None) if self.world is not None else None,
            "targets": array("d", getattr(self, "_targets_log", array("d"))),
            "max_cycles": self.max_cycles,
            "overlays": self._overlays,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["config"], render_mode=None)  # type: ignore[misc]
        self._root = state["root"]
        self.max_cycles = state["max_cycles"]
        if state["episode"] is not None:
            self._start_episode(state["episode"])
            log = np.frombuffer(state["targets"], dtype=np.float64)
            for targets in log.reshape(-1, self.config.n_robots, 2):
                self._targets_log.frombytes(targets.tobytes())
                self._advance(targets.copy())
        self._overlays = state["overlays"]
        self.render_mode = state["render_mode"]


__all__ = ["TERMS", "WarehouseEnv"]
