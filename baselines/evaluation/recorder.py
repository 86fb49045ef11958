"""Per-episode trajectory recording, and the append-only results file of a run folder.

:class:`TrajectoryRecorder` keeps, per agent, what the step infos report (the environment
contract of ``docs/architecture.md``): poses, collision events by type, contact flags, clearance,
goal flags and time. :class:`ResultsStore` appends each finished episode's metric rows to
``results.csv`` in one write and records the byte range, row count and SHA-256 of that chunk in
``results.index.jsonl``, so that an interrupted run loses nothing and a damaged file is detected
instead of merged.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from acodwa_env import metrics as m
from acodwa_env.geometry import path_length
from baselines.evaluation.experiment import ResultsCorruptError

COLLISION_TYPES = ("robot", "static", "obstacle")
EpisodeKey = tuple[str, str, int]


@dataclass
class AgentTrack:
    """Everything recorded for one agent during one episode."""

    poses: list[np.ndarray] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    collisions: dict[str, list[int]] = field(
        default_factory=lambda: {t: [] for t in COLLISION_TYPES}
    )
    in_contact: dict[str, list[bool]] = field(
        default_factory=lambda: {t: [] for t in COLLISION_TYPES}
    )
    min_clearance: list[float] = field(default_factory=list)
    reached: list[bool] = field(default_factory=list)
    tasks_completed: int = 0
    goals: list[np.ndarray] = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False


class TrajectoryRecorder:
    """Collects the per-agent step infos of one episode.

    Args:
        agents: agent names.
        start_poses: start pose per agent (recorded as sample 0 at time 0).
    """

    def __init__(self, agents: Sequence[str], start_poses: Mapping[str, Sequence[float]]) -> None:
        self.tracks: dict[str, AgentTrack] = {a: AgentTrack() for a in agents}
        for a in agents:
            self.tracks[a].poses.append(np.asarray(start_poses[a], dtype=np.float64)[:3])
            self.tracks[a].times.append(0.0)
        self.steps = 0

    def record(
        self,
        infos: Mapping[str, Mapping[str, Any]],
        terminations: Mapping[str, bool],
        truncations: Mapping[str, bool],
    ) -> None:
        """Stores one step's infos for every agent that reported this step."""
        self.steps += 1
        for agent, info in infos.items():
            tr = self.tracks.get(agent)
            if tr is None or "pose" not in info:
                continue
            tr.poses.append(np.asarray(info["pose"], dtype=np.float64)[:3])
            tr.times.append(float(info.get("time", math.nan)))
            for t in COLLISION_TYPES:
                tr.collisions[t].append(int(info.get(f"collisions_{t}", 0)))
                tr.in_contact[t].append(bool(info.get(f"in_contact_{t}", False)))
            tr.min_clearance.append(float(info.get("min_clearance", math.inf)))
            tr.reached.append(bool(info.get("reached_goal", False)))
            tr.tasks_completed = int(info.get("tasks_completed", tr.tasks_completed))
            if "goal" in info:
                tr.goals.append(np.asarray(info["goal"], dtype=np.float64)[:2])
            tr.terminated |= bool(terminations.get(agent, False))
            tr.truncated |= bool(truncations.get(agent, False))

    def poses(self, agent: str) -> np.ndarray:
        """(n, 3) pose array of ``agent`` (start pose first)."""
        return np.stack(self.tracks[agent].poses)


# ---------------------------------------------------------------------------- results file
def _format_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return "1" if v else "0"
    if isinstance(v, float | np.floating):
        return "" if math.isnan(v) else repr(float(v))
    return str(v)


def rows_to_csv(rows: Iterable[Mapping[str, Any]], columns: Sequence[str]) -> bytes:
    """Serialises rows (missing keys empty, NaN empty, bools 0/1) to CSV bytes."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for r in rows:
        w.writerow([_format_value(r.get(c)) for c in columns])
    return buf.getvalue().encode()


def read_csv_rows(path: str | Path) -> list[dict[str, str]]:
    """Reads a results CSV into a list of dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class ResultsStore:
    """The append-only ``results.csv`` plus its ``results.index.jsonl`` of verified episodes.

    Args:
        folder: the run folder.
        columns: the CSV columns, in order.
        code: the source digest of the code that appends (stored with every episode's index
            record, so a resumed run can tell which code made each episode).
    """

    CSV = "results.csv"
    INDEX = "results.index.jsonl"

    def __init__(self, folder: str | Path, columns: Sequence[str], code: str | None = None) -> None:
        self.folder = Path(folder)
        self.columns = list(columns)
        self.code = code
        self.csv_path = self.folder / self.CSV
        self.index_path = self.folder / self.INDEX
        self._header = rows_to_csv(
            [dict(zip(self.columns, self.columns, strict=True))], self.columns
        )

    def exists(self) -> bool:
        """Whether the folder already holds a results file."""
        return self.csv_path.exists() or self.index_path.exists()

    def reset(self) -> None:
        """Starts empty files (header only)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        self.csv_path.write_bytes(self._header)
        self.index_path.write_bytes(b"")

    def _fail(self, what: str) -> ResultsCorruptError:
        return ResultsCorruptError(
            f"{self.csv_path} is damaged: {what}. Rerun with --resume --repair to cut it back to "
            "the last verified episode (the cut episodes run again), or --overwrite to start over"
        )

    def verify(self, *, repair: bool = False) -> list[dict[str, Any]]:
        """Checks the CSV against the index and returns the index entries of verified episodes.

        Args:
            repair: cut both files back to the last verified episode instead of raising.

        Returns:
            The verified index entries (``key``, ``rows``, ``offset``, ``end``, ``sha256``).

        Raises:
            ResultsCorruptError: on a wrong header, a truncated or extra tail, a checksum or
                row-count mismatch, or a damaged index line (unless ``repair``).
        """
        lines = self.index_path.read_bytes().split(b"\n") if self.index_path.exists() else []
        listed = sum(1 for raw in lines if raw.strip())
        lost = (
            f"its index lists {listed} episodes, which are lost: restore the file from a "
            "backup, or pass --overwrite to start over (--repair cannot recreate them)"
        )
        if not self.csv_path.exists():
            raise ResultsCorruptError(f"{self.csv_path} is missing; {lost}")
        data = self.csv_path.read_bytes()
        if not data.strip():
            raise ResultsCorruptError(f"{self.csv_path} is empty ({len(data)} bytes); {lost}")
        if not data.startswith(self._header):
            raise ResultsCorruptError(
                f"{self.csv_path} does not start with this version's header (written by another "
                "version, or its first line was edited): restore it, or pass --overwrite to start "
                "over (--repair keeps only rows it can verify, and it cannot verify any here)"
            )
        entries: list[dict[str, Any]] = []
        pos = len(self._header)
        problem = None
        for n, raw in enumerate(lines):
            if not raw.strip():
                if n != len(lines) - 1:
                    problem = f"index line {n + 1} is empty"
                    break
                continue
            try:
                e = json.loads(raw)
                start, end, rows, digest = e["offset"], e["end"], e["rows"], e["sha256"]
            except (ValueError, KeyError, TypeError):
                problem = f"index line {n + 1} is not a complete record (an interrupted write)"
                break
            chunk = data[start:end]
            if start != pos or end > len(data):
                problem = f"episode {e.get('key')} is truncated or out of place"
                break
            if hashlib.sha256(chunk).hexdigest() != digest:
                problem = f"episode {e.get('key')} fails its checksum"
                break
            if len(list(csv.reader(io.StringIO(chunk.decode())))) != rows:
                problem = f"episode {e.get('key')} has a row-count mismatch"
                break
            entries.append(e)
            pos = end
        if problem is None and pos != len(data):
            problem = (
                f"{len(data) - pos} bytes after the last recorded episode "
                "(a truncated last line or an interrupted write)"
            )
        if problem is not None:
            if not repair:
                raise self._fail(problem)
            self._truncate(data[:pos], entries)
        return entries

    def _truncate(self, data: bytes, entries: list[dict[str, Any]]) -> None:
        self.csv_path.write_bytes(data)
        self.index_path.write_bytes(b"".join(json.dumps(e).encode() + b"\n" for e in entries))

    def append(self, key: EpisodeKey, rows: Sequence[Mapping[str, Any]]) -> None:
        """Appends one episode's rows in one write, then its index record (both fsynced)."""
        chunk = rows_to_csv(rows, self.columns)
        with open(self.csv_path, "ab") as f:
            start = f.tell()
            f.write(chunk)
            f.flush()
            os.fsync(f.fileno())
        entry = {
            "key": list(key),
            "rows": len(rows),
            "offset": start,
            "end": start + len(chunk),
            "sha256": hashlib.sha256(chunk).hexdigest(),
        }
        if self.code is not None:
            entry["code"] = self.code
        with open(self.index_path, "ab") as f:
            f.write(json.dumps(entry).encode() + b"\n")
            f.flush()
            os.fsync(f.fileno())

    def done_keys(self, entries: Iterable[Mapping[str, Any]]) -> set[EpisodeKey]:
        """The (scenario, policy, seed) keys of verified entries."""
        return {(str(e["key"][0]), str(e["key"][1]), int(e["key"][2])) for e in entries}


# ---------------------------------------------------------------------------- metric rows
#: Columns whose values are wall-clock measurements: they differ between identical runs.
TIMING_COLUMNS = (
    "plan_time_ms",
    "plan_conv_time_ms",
    "step_time_mean_ms",
    "step_time_p95_ms",
    "episode_wall_s",
)
KEY_COLUMNS = ("scenario", "policy", "seed", "robot")
COLUMNS = (
    *KEY_COLUMNS,
    "n_robots", "mode", "status", "success", "collision_free_success", "timeout",
    "tasks_completed", "time_to_goal", "censored", "t_max", "episode_time",
    "collisions_robot", "collisions_static", "collisions_obstacle", "collisions_total",
    "contact_time_robot", "contact_time_static", "contact_time_obstacle", "contact_time",
    "contact_fraction", "near_misses", "min_clearance",
    "path_length", "path_length_total", "optimal_length", "path_ratio", "final_goal_distance",
    "robot_time", "events_per_task", "events_per_100m", "events_per_robot_hour", "spl",
    "barn_score", "deadlock_time", "longest_stall",
    "turns", "in_place_rotations", "heading_change", "heading_reversals",
    "plan_length", "plan_cells", "plan_turns", "plan_iterations", "convergence_iter",
    "stagnation_iter", "n_replans", "longest_dependency_wait_steps", "throughput_per_min",
    "fleet_throughput_per_min",
    *TIMING_COLUMNS, "error",
)  # fmt: skip


def first_plan(stats: Mapping[str, Any]) -> Any:
    """The first global plan of a ``stats()`` dict (``global_plan`` or ``plan``), or None."""
    plan = stats.get("global_plan")
    return stats.get("plan") if plan is None else plan


def _lookup(stats: Mapping[str, Any], *names: str) -> Any:
    for src in (first_plan(stats), stats):
        if src is None:
            continue
        for n in names:
            v = src.get(n) if isinstance(src, Mapping) else getattr(src, n, None)
            if v is not None:
                return v
    return None


def plan_fields(stats: Mapping[str, Any] | None) -> dict[str, Any]:
    """Planning metrics from a policy's ``stats()`` (keys documented in docs/evaluation.md)."""
    out: dict[str, Any] = {}
    if not stats:
        return out
    cells = _lookup(stats, "cells", "plan_cells", "path_cells")
    if cells is not None and len(cells):
        out["plan_cells"] = len(cells)
        out["plan_turns"] = m.grid_turns(cells)
    length = _lookup(stats, "length", "plan_length")
    if length is not None:
        out["plan_length"] = float(length)
    trace = _lookup(stats, "trace")
    wall = _lookup(stats, "wall_time", "plan_wall_time", "plan_time")
    iterations = _lookup(stats, "iterations")
    if trace is not None and len(trace):
        k_conv = m.convergence_iteration(trace)
        out["convergence_iter"] = k_conv
        out["stagnation_iter"] = m.stagnation_iteration(trace)
        n_iter = int(iterations) if iterations else len(trace)
        out["plan_iterations"] = n_iter
        if wall is not None and k_conv is not None:
            out["plan_conv_time_ms"] = float(wall) * 1e3 * k_conv / max(n_iter, 1)
    if wall is not None:
        out["plan_time_ms"] = float(wall) * 1e3
    steps = _lookup(stats, "step_times", "local_step_times", "step_wall_times")
    steps_ms = stats.get("local_times_ms")
    if steps is None and steps_ms is not None:
        steps = np.asarray(steps_ms, dtype=np.float64) * 1e-3
    if steps is not None and len(steps):
        out["step_time_mean_ms"], out["step_time_p95_ms"] = m.timing_ms(steps)
    for key in ("n_replans", "longest_dependency_wait_steps"):
        if stats.get(key) is not None:
            out[key] = int(stats[key])
    return out


def robot_row(
    track: AgentTrack,
    *,
    start: Sequence[float],
    goal: Sequence[float],
    grid: Any,
    dt: float,
    t_max: float,
    inflation: float,
    v_max: float = math.nan,
    stats: Mapping[str, Any] | None = None,
    near_miss_distance: float = m.NEAR_MISS_DISTANCE,
    debounce: float = m.DEBOUNCE_TIME,
) -> dict[str, Any]:
    """Metrics of one robot-episode as one CSV row (without the keys).

    docs/algorithms.md §4 and the normalised metrics of docs/evaluation.md.

    Args:
        track: what the recorder collected for the robot.
        start: its start pose.
        goal: its first goal.
        grid: the layout's occupancy grid (for L*).
        dt: control period, s.
        t_max: episode horizon, s.
        inflation: grid inflation for L*, m (half the robot width).
        v_max: the robot's top speed, m/s (the BARN score's optimal time).
        stats: the policy's ``stats()``.
        near_miss_distance: the env's ``physics.near_miss_distance``, m.
        debounce: the env's ``physics.debounce``, s (near misses use the thresholds of the
            env's contact events).

    Returns:
        The row.
    """
    poses = np.stack(track.poses)
    arrival = m.first_arrival_index(track.reached)
    success = arrival is not None
    t_arrive = track.times[arrival + 1] if arrival is not None else None
    events = {t: m.count_events(track.collisions[t]) for t in COLLISION_TYPES}
    total_events = sum(events.values())
    contact = {t: m.contact_time(track.in_contact[t], dt) for t in COLLISION_TYPES}
    any_contact = np.zeros(len(track.min_clearance), dtype=bool)
    for t in COLLISION_TYPES:
        any_contact |= np.asarray(track.in_contact[t], dtype=bool)
    duration = float(track.times[-1]) if len(track.times) > 1 else 0.0
    upto = poses[: arrival + 2] if arrival is not None else poses
    l_exec = path_length(upto)
    l_star = m.optimal_length(grid, start, goal, inflation=inflation)
    turns = m.trajectory_turns(upto)
    clear = np.asarray(track.min_clearance, dtype=np.float64)
    l_total = path_length(poses)
    # goal in force and "still heading for it" at every sample (sample 0: the start)
    goals = np.asarray([goal[:2], *track.goals], dtype=np.float64)
    if len(goals) != len(poses):
        goals = np.asarray(goal[:2], dtype=np.float64)
    active = ~np.asarray([False, *track.reached], dtype=bool)
    if arrival is not None and track.terminated:  # a robot that finished in single mode is parked
        active[arrival + 1 :] = False
    dist = m.goal_distances(poses, goals)
    row: dict[str, Any] = {
        "status": "ok",
        "success": success,
        "collision_free_success": success and total_events == 0,
        "timeout": (not success) and not track.terminated,
        "tasks_completed": track.tasks_completed,
        "time_to_goal": m.censored_time(t_arrive, t_max),
        "censored": not success,
        "t_max": t_max,
        "collisions_total": total_events,
        "contact_time": float(np.count_nonzero(any_contact) * dt),
        "contact_fraction": float(np.count_nonzero(any_contact) * dt / duration)
        if duration > 0
        else math.nan,
        "near_misses": m.near_misses(
            clear, any_contact, dt, threshold=near_miss_distance, debounce=debounce
        ),
        "min_clearance": float(np.min(clear)) if clear.size else math.nan,
        "path_length": l_exec,
        "path_length_total": l_total,
        "optimal_length": l_star,
        "path_ratio": l_exec / l_star if success and l_star > 0 else math.nan,
        "final_goal_distance": math.hypot(poses[-1, 0] - goal[0], poses[-1, 1] - goal[1]),
        "robot_time": duration,
        "events_per_task": m.events_per_task(total_events, track.tasks_completed),
        "events_per_100m": m.events_per_100m(total_events, l_total),
        "events_per_robot_hour": m.events_per_robot_hour(total_events, duration),
        "spl": m.spl(success, l_star, l_exec),
        "barn_score": m.barn_score(
            success, t_arrive if t_arrive is not None else math.inf, l_star, v_max
        ),
        "deadlock_time": m.deadlock_time(dist, active, dt),
        "longest_stall": m.longest_stall(m.path_goal_distances(grid, poses, goals), active, dt),
        "turns": turns.turns,
        "in_place_rotations": turns.in_place_rotations,
        "heading_change": turns.heading_change,
        "heading_reversals": turns.reversals,
        "throughput_per_min": m.throughput_per_minute(track.tasks_completed, t_max),
    }
    for t in COLLISION_TYPES:
        row[f"collisions_{t}"] = events[t]
        row[f"contact_time_{t}"] = contact[t]
    row.update(plan_fields(stats))
    return row
