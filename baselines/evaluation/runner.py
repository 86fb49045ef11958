"""Runs episodes (one scenario x policy x seed each) and whole sweeps into a run folder.

One episode: build the env from its config, ``reset(seed)``, build one policy per agent and reset
it with ``env.unwrapped.episode_context(agent)`` and a per-agent seed derived from the episode seed
(``SeedSequence([seed, agent_index])``, so every policy sees the same seeds), then loop
``act``/``step`` handing each policy only its own observation. The recorder keeps the step infos;
the metric rows are computed at the end. A crash becomes failure rows carrying the traceback.

A sweep runs the missing episodes sequentially, on local processes
(:class:`~concurrent.futures.ProcessPoolExecutor`) or on Ray, and appends each finished episode
to the :class:`~baselines.evaluation.recorder.ResultsStore` in completion order.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing as mp
import re
import sys
import tempfile
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from filelock import FileLock

from acodwa_env.config import load_config
from acodwa_env.policy import DrawsOverlay, ReportsStats, agent_seed
from baselines import registry
from baselines.evaluation import report as rep
from baselines.evaluation.experiment import (
    EvaluationError,
    ExperimentConfig,
    PolicySpec,
    build_policy,
    digest,
    scenario_configs,
)
from baselines.evaluation.recorder import (
    COLUMNS,
    ResultsStore,
    TrajectoryRecorder,
    first_plan,
    robot_row,
)


@dataclass(frozen=True)
class EpisodeTask:
    """Everything one worker needs to run one episode (picklable)."""

    scenario: str
    env_config: dict[str, Any]
    policy: PolicySpec
    seed: int
    env_entry_point: str = "acodwa_env.env:WarehouseEnv"
    keep_poses: bool = False

    @property
    def key(self) -> tuple[str, str, int]:
        """The (scenario, policy label, seed) key of the episode."""
        return (self.scenario, self.policy.name, self.seed)


@dataclass
class EpisodeResult:
    """Rows and arrays of one finished (or crashed) episode."""

    key: tuple[str, str, int]
    rows: list[dict[str, Any]]
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    error: str | None = None
    frames: list[np.ndarray] = field(default_factory=list)
    warm_up_s: float = 0.0


#: Policy labels already warmed up in this process, with the seconds the warm-up took.
_WARMED: dict[str, float] = {}
#: This checkout's key in the name of the warm-up lock (numba caches next to the sources).
_ROOT_KEY = zlib.crc32(str(Path(__file__).resolve().parents[2]).encode())


def warm_up_policy(task: EpisodeTask) -> float:
    """Runs the task's policy once, untimed, so no timed episode pays for compilation.

    The numba kernels of the planners compile (or load from numba's on-disk cache) on their
    first call in a process. This runs one robot of the task's own scenario for a few steps the
    first time a policy label is met in this process, so that ``plan_time_ms`` and
    ``step_time_mean_ms`` of the episodes measure planning, not compilation. Warm-ups of the
    workers run one at a time (a file lock in the temporary folder), so that only one process
    writes a kernel's cache and the others load it.

    Returns:
        The warm-up's wall seconds (0.0 if the label was already warm here). A failing warm-up
        is not an error here: the episode itself will report it.
    """
    if task.policy.name in _WARMED:
        return 0.0
    t0 = time.perf_counter()
    env = None
    # one process at a time: numba writes its on-disk cache without a lock, and two workers
    # compiling the same kernels at once can leave a cache that crashes the next process to
    # load it (a caller's cached code linked against another process's callee)
    lock = FileLock(Path(tempfile.gettempdir()) / f"acodwa-numba-{_ROOT_KEY}.lock")
    try:
        lock.acquire()
        cfg = load_config(task.env_config, {"n_robots": 1, "max_cycles": 3})
        env = make_env(task.env_entry_point, cfg)
        obs, _ = env.reset(seed=task.seed)
        policy = build_policy(task.policy.spec, task.policy.params)
        policy.reset(env.unwrapped.episode_context("robot_0"), seed=0)
        while env.agents:
            obs, *_ = env.step({a: policy.act(obs[a]) for a in env.agents})
    except Exception:  # the real episode reports what went wrong
        pass
    finally:
        if env is not None:
            with contextlib.suppress(Exception):
                env.close()
        if lock.is_locked:
            lock.release()
    _WARMED[task.policy.name] = time.perf_counter() - t0
    return _WARMED[task.policy.name]


def make_env(entry_point: str, config: Any, render_mode: str | None = None) -> Any:
    """Builds an env from a ``"module:attr"`` class or factory and a validated config."""
    factory = registry.resolve(entry_point)
    if render_mode is None:
        return factory(config)
    return factory(config, render_mode=render_mode)


def _forward_overlays(env: Any, policies: dict[str, Any]) -> None:
    setter = getattr(getattr(env, "unwrapped", env), "set_overlay", None)
    if setter is None:
        return
    for agent, pol in policies.items():
        if isinstance(pol, DrawsOverlay):
            data = pol.overlay() or {}
            setter(agent, polylines=data.get("polylines", []), markers=data.get("markers", []))


def run_episode(
    task: EpisodeTask, *, render: bool = False, max_frames: int = 10_000
) -> EpisodeResult:
    """Runs one episode and returns its metric rows (one per robot).

    Args:
        task: the episode.
        render: collect ``rgb_array`` frames (for the video), forwarding policy overlays.
        max_frames: frame limit when rendering.

    Returns:
        The :class:`EpisodeResult`; a crash yields failure rows with ``status="error"``.
    """
    warm_up_s = warm_up_policy(task)
    wall0 = time.perf_counter()
    cfg = load_config(task.env_config)
    dt, t_max = cfg.physics.dt, cfg.max_cycles * cfg.physics.dt
    agents = [f"robot_{i}" for i in range(cfg.n_robots)]
    base = {"scenario": task.scenario, "policy": task.policy.name, "seed": task.seed}
    base |= {"n_robots": cfg.n_robots, "mode": cfg.tasks.mode}
    result = EpisodeResult(task.key, [], warm_up_s=warm_up_s)
    env = None
    try:
        env = make_env(task.env_entry_point, cfg, "rgb_array" if render else None)
        obs, _ = env.reset(seed=task.seed)
        agents = list(env.agents)
        contexts = {a: env.unwrapped.episode_context(a) for a in agents}
        policies = {a: build_policy(task.policy.spec, task.policy.params) for a in agents}
        for i, a in enumerate(agents):
            policies[a].reset(contexts[a], seed=agent_seed(task.seed, i))
        rec = TrajectoryRecorder(agents, {a: contexts[a].start for a in agents})
        if render:
            _forward_overlays(env, policies)
            result.frames.append(np.asarray(env.render()))
        for _ in range(cfg.max_cycles + 1):
            if not env.agents:
                break
            actions = {a: policies[a].act(obs[a]) for a in env.agents}
            obs, _, terms, truncs, infos = env.step(actions)
            rec.record(infos, terms, truncs)
            if render and len(result.frames) < max_frames:
                _forward_overlays(env, policies)
                result.frames.append(np.asarray(env.render()))
        fleet_tasks = sum(rec.tracks[a].tasks_completed for a in agents)
        for a in agents:
            ctx = contexts[a]
            pol = policies[a]
            stats = pol.stats() if isinstance(pol, ReportsStats) else None
            row = robot_row(
                rec.tracks[a],
                start=ctx.start,
                goal=ctx.goal,
                grid=ctx.layout.grid,
                dt=dt,
                t_max=t_max,
                inflation=0.5 * ctx.robot.width,
                v_max=ctx.robot.v_max,
                stats=stats,
                near_miss_distance=cfg.physics.near_miss_distance,
                debounce=cfg.physics.debounce,
            )
            row |= base | {"robot": a, "episode_time": rec.steps * dt}
            row["fleet_throughput_per_min"] = 60.0 * fleet_tasks / t_max
            result.rows.append(row)
            result.arrays |= _episode_arrays(a, rec, stats, task.keep_poses, ctx)
        if task.keep_poses:
            g = contexts[agents[0]].layout.grid
            result.arrays |= {
                "grid_occupied": np.asarray(g.occupied),
                "grid_resolution": np.asarray(g.resolution),
                "grid_origin": np.asarray(g.origin),
            }
    except Exception:  # a crashing episode must not stop the sweep
        result.error = traceback.format_exc()
        result.rows = [
            base
            | {"robot": a, "status": "error", "success": False, "collision_free_success": False}
            | {"timeout": False, "time_to_goal": t_max, "censored": True, "t_max": t_max}
            | {"error": result.error}
            for a in agents
        ]
        result.arrays = {}
    finally:
        if env is not None:
            with contextlib.suppress(Exception):  # closing must not hide the cause
                env.close()
    wall = time.perf_counter() - wall0
    for r in result.rows:
        r["episode_wall_s"] = wall
    return result


def _episode_arrays(
    agent: str, rec: TrajectoryRecorder, stats: Any, keep_poses: bool, ctx: Any
) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    if keep_poses:
        out[f"{agent}/poses"] = rec.poses(agent).astype(np.float32)
        out[f"{agent}/start"] = np.asarray(ctx.start, dtype=np.float64)
        out[f"{agent}/goal"] = np.asarray(ctx.goal, dtype=np.float64)
    if stats:
        plan = first_plan(stats)
        for key in ("trace", "mean_trace", "points", "cells"):
            v = stats.get(key)
            if v is None and plan is not None:
                v = plan.get(key) if isinstance(plan, dict) else getattr(plan, key, None)
            if v is None or len(v) == 0:
                continue
            if key == "cells":
                if keep_poses and f"{agent}/points" not in out:
                    out[f"{agent}/points"] = ctx.layout.grid.cells_to_world(v)
            elif key != "points" or keep_poses:
                out[f"{agent}/{key}"] = np.asarray(v, dtype=np.float64)
    return out


def safe_name(*parts: Any) -> str:
    """A file-name-safe join of key parts."""
    return "__".join(re.sub(r"[^A-Za-z0-9_.-]+", "-", str(p)) for p in parts)


# ---------------------------------------------------------------------------- backends
def _local(tasks: Sequence[EpisodeTask], workers: int) -> Iterator[EpisodeResult]:
    if workers <= 1:
        for t in tasks:
            yield run_episode(t)
        return
    # "spawn", not fork: a forked child of a parent that has started torch's (OpenMP) thread pool
    # -- the parent builds every policy once to validate it, PPO ones included -- can deadlock.
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        todo = iter(tasks)
        pending = {pool.submit(run_episode, t) for t in _take(todo, 2 * workers)}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                pending |= {pool.submit(run_episode, t) for t in _take(todo, len(done))}
                for f in sorted(done, key=lambda f: f.result().key):
                    yield f.result()
        finally:
            for f in pending:
                f.cancel()


def _take(it: Iterator[EpisodeTask], n: int) -> list[EpisodeTask]:
    out = []
    for _ in range(n):
        try:
            out.append(next(it))
        except StopIteration:
            break
    return out


def _ray(tasks: Sequence[EpisodeTask], address: str | None) -> Iterator[EpisodeResult]:
    try:
        ray = importlib.import_module("ray")
    except ImportError as exc:
        raise EvaluationError(
            "--backend ray needs Ray: pip install 'acodwa_env[ray]' (or use --backend local)"
        ) from exc
    ray.init(address=address, ignore_reinit_error=True)
    remote = ray.remote(run_episode)
    pending = [remote.remote(t) for t in tasks]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


def execute(
    tasks: Sequence[EpisodeTask],
    store: ResultsStore,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    limit: int | None = None,
    on_result: Callable[[EpisodeResult], None] | None = None,
    progress: bool = True,
) -> int:
    """Runs ``tasks`` and appends each result to ``store`` as it finishes.

    Args:
        tasks: episodes to run.
        store: the results file.
        workers: local processes (1 = in this process).
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``None`` starts a local Ray).
        limit: stop after this many episodes (an interrupted run, for tests and budgets).
        on_result: called with each result after it is stored (saves arrays).
        progress: show a tqdm progress bar.

    Returns:
        The number of episodes stored.
    """
    from tqdm import tqdm

    if backend not in ("local", "ray"):
        raise EvaluationError(f"unknown backend {backend!r}; use 'local' or 'ray'")
    if limit is not None:
        tasks = list(tasks)[: max(limit, 0)]
    source: Iterable[EpisodeResult] = (
        _ray(tasks, address) if backend == "ray" else _local(tasks, workers)
    )
    n = 0
    with tqdm(total=len(tasks), disable=not progress, desc="episodes", unit="ep") as bar:
        for res in source:
            store.append(res.key, res.rows)
            if on_result is not None:
                on_result(res)
            n += 1
            bar.update(1)
            if res.error:
                bar.write(f"episode {res.key} crashed: {res.error.strip().splitlines()[-1]}")
    return n


def save_arrays(folder: Path, res: EpisodeResult) -> None:
    """Writes an episode's arrays to ``trajectories/<scenario>__<policy>__<seed>.npz``."""
    if not res.arrays:
        return
    out = folder / "trajectories"
    out.mkdir(parents=True, exist_ok=True)
    path = out / (safe_name(*res.key) + ".npz")
    np.savez_compressed(path, **res.arrays)  # type: ignore[arg-type]
    rep.record_outputs(folder, path)


# ---------------------------------------------------------------------------- sweeps
@dataclass
class RunOutcome:
    """What a sweep did."""

    folder: Path
    episodes_run: int
    episodes_skipped: int
    summary: dict[str, Any] | None = None


def run_experiment(
    exp: ExperimentConfig,
    experiment_file: Path | None = None,
    *,
    output: str | Path | None = None,
    workers: int | None = None,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    repair: bool = False,
    allow_code_change: bool = False,
    limit: int | None = None,
    progress: bool = True,
    report: bool = True,
    after: Callable[[Path], None] | None = None,
) -> RunOutcome:
    """Runs an experiment into its run folder (see docs/evaluation.md).

    Everything that can be checked is checked before the first episode: the scenarios' env
    configs, the env entry point, every policy (built once, so unknown names and unreadable
    checkpoints fail here), the seeds, and the output folder (results of a different config are
    refused unless ``overwrite``; existing results need ``resume``; results made by other code
    need ``allow_code_change``; a damaged results file is reported unless ``repair``).

    Args:
        exp: the experiment.
        experiment_file: the YAML it came from (relative env paths resolve against it).
        output: run folder (default ``exp.output``).
        workers: parallel local processes (default ``exp.workers``).
        backend: ``"local"`` or ``"ray"``.
        address: Ray address.
        resume: skip the (scenario, policy, seed) keys already stored.
        overwrite: delete this tool's outputs in the folder first.
        repair: cut a damaged results file back to its last verified episode.
        allow_code_change: with ``resume``, continue results that other code made (the
            source digests of ``acodwa_env``, ``baselines`` and ``agents`` differ).
        limit: run at most this many new episodes.
        progress: show a progress bar.
        report: write the summary afterwards (plots and video: ``plots.make_all``, which the
            CLI passes as ``after``).
        after: called with the folder at the end, still under the folder's lock.

    Returns:
        The :class:`RunOutcome`.

    Raises:
        EvaluationError: for the folder problems above, an unwritable folder, or a folder
            another run holds (an OS file lock, ``report.locked_run_folder``).
    """
    envs = scenario_configs(exp, experiment_file)
    registry.resolve(exp.env_entry_point)
    seeds = {sc: exp.seed_list(sc) for sc in exp.scenarios}
    for p in exp.policies:
        build_policy(p.spec, p.params)
    folder = Path(output or exp.output)
    definitions = {
        "env_entry_point": exp.env_entry_point,
        "scenarios": {n: digest(c.model_dump(mode="json")) for n, c in envs.items()},
        "policies": {p.name: digest(p.model_dump(mode="json")) for p in exp.policies},
    }
    snapshot = exp.model_dump(mode="json") | {
        "experiment_file": str(experiment_file) if experiment_file else None,
        "env_configs": {n: c.model_dump(mode="json") for n, c in envs.items()},
    }
    code = rep.source_digest()
    with rep.locked_run_folder(folder):
        store = ResultsStore(folder, COLUMNS, code=code["digest"])
        meta, done = rep.open_run_folder(
            store, definitions, snapshot, resume=resume, overwrite=overwrite, repair=repair,
            code=code, allow_code_change=allow_code_change,
        )  # fmt: skip
        meta_path = folder / "metadata.json"
        tasks = [
            EpisodeTask(sc, envs[sc].model_dump(mode="json"), p, seed, exp.env_entry_point,
                        keep_poses=i < exp.trajectory_seeds)
            for sc in exp.scenarios for p in exp.policies for i, seed in enumerate(seeds[sc])
            if (sc, p.name, seed) not in done
        ]  # fmt: skip
        skipped = len(exp.policies) * sum(len(s) for s in seeds.values()) - len(tasks)
        started, t0 = time.strftime("%Y-%m-%dT%H:%M:%S%z"), time.perf_counter()
        warm_up: dict[str, float] = {}

        def on_result(res: EpisodeResult) -> None:
            save_arrays(folder, res)
            if res.warm_up_s:
                warm_up[res.key[1]] = warm_up.get(res.key[1], 0.0) + res.warm_up_s

        n = execute(
            tasks, store, workers=workers or exp.workers, backend=backend, address=address,
            limit=limit, on_result=on_result, progress=progress,
        )  # fmt: skip
        meta["runs"].append({
            "started": started, "wall_s": time.perf_counter() - t0, "episodes_run": n,
            "episodes_skipped": skipped, "workers": workers or exp.workers, "backend": backend,
            "argv": sys.argv, "warm_up_s": warm_up, "code": code,
            "git": rep.git_state(Path(__file__).resolve().parent),
        })  # fmt: skip
        rep.write_json_atomic(meta_path, meta)
        outcome = RunOutcome(folder, n, skipped)
        if report:
            outcome.summary = rep.write_summary(
                folder, exp.baseline, f"{exp.name}: summary", list(exp.scenarios),
                [p.name for p in exp.policies],
            )  # fmt: skip
        if after is not None:
            after(folder)
        return outcome
