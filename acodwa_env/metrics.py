"""Evaluation metrics as pure functions of recorded trajectories (docs/algorithms.md §4).

Every function takes plain arrays (poses, per-step flags, a cost trace) and returns numbers; none
touches the simulator. The definitions, with the numbers of docs/algorithms.md §4:

* collisions (§4.1): the env's debounced contact-begin events, by type (robot, static, obstacle);
  contact time = Σ in_contact·dt; near misses = debounced intervals with clearance < 0.1 m and
  no contact.
* path length (§4.2): L = Σ‖p_{k+1} − p_k‖ over control-rate samples, and L / L* with L* the
  octile A* length on the inflated grid.
* turns (§4.3): grid turns = interior nodes where (dx, dy) changes; trajectory turns by the
  robust pipeline (drop < 1 cm moves, resample 0.1 m, RDP ε = 0.15 m, merge < 0.5 m same-sign,
  count |Δψ| ≥ 30°), in-place rotations, Σ|Δψ| and heading reversals.
* success, collision-free success, timeouts (§4.4); time to goal censored at T_max (§4.5);
  planning time mean and p95 (§4.6); convergence and stagnation iterations (§4.7); lifelong
  throughput in tasks per minute (§4.8).
* normalised metrics (docs/evaluation.md): contact events per task completed, per 100 m driven
  and per robot-hour; SPL (Anderson et al. 2018); the BARN score (success x OT / clip(T, 2 OT,
  8 OT), OT = L*/v_max); deadlock time (goal unreached and < 0.2 m progress over 5 s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acodwa_env.errors import PlanningError
from acodwa_env.geometry import as_points, resample_polyline, wrap_angles
from acodwa_env.grid import OccupancyGrid

#: Defaults of docs/algorithms.md §4.3 (metres and degrees).
MIN_MOVE = 0.01
RESAMPLE_STEP = 0.1
RDP_EPSILON = 0.15
MERGE_LENGTH = 0.5
TURN_THRESHOLD_DEG = 30.0
IN_PLACE_TRANSLATION = 0.1
#: §4.1: clearance below which a close approach is a near miss, and the debounce time.
NEAR_MISS_DISTANCE = 0.1
DEBOUNCE_TIME = 0.2
#: §4.7: plateau length of the stagnation iteration and the convergence tolerance.
STAGNATION_WINDOW = 50
CONVERGENCE_TOL = 1e-9
#: Deadlock: less than DEADLOCK_PROGRESS metres gained toward the goal over DEADLOCK_WINDOW s.
DEADLOCK_WINDOW = 5.0
DEADLOCK_PROGRESS = 0.2
#: BARN score: the traversal time is clipped to [low, high] x the optimal time OT = L*/v_max.
BARN_CLIP = (2.0, 8.0)


# ---------------------------------------------------------------------------- collisions (§4.1)
def count_events(per_step_counts: ArrayLike) -> int:
    """Total debounced collision events from the per-step ``collisions[type]`` counts."""
    return int(np.sum(np.asarray(per_step_counts, dtype=np.int64)))


def contact_time(in_contact: ArrayLike, dt: float) -> float:
    """Seconds spent in contact: Σ in_contact_k · dt."""
    return float(np.count_nonzero(np.asarray(in_contact, dtype=bool)) * dt)


def near_misses(
    min_clearance: ArrayLike,
    in_contact: ArrayLike,
    dt: float,
    *,
    threshold: float = NEAR_MISS_DISTANCE,
    debounce: float = DEBOUNCE_TIME,
) -> int:
    """Number of debounced close approaches that did not end in contact.

    A close interval is a run of steps with clearance < ``threshold``; runs separated by less
    than ``debounce`` seconds of clearance ≥ ``threshold`` are one interval. An interval counts
    as a near miss when the robot touched nothing during it.

    Args:
        min_clearance: footprint clearance per step, m.
        in_contact: whether the robot touched anything at each step (any type).
        dt: control period, s.
        threshold: d_safe, m.
        debounce: separation needed between two intervals, s.

    Returns:
        The number of near misses.
    """
    clear = np.asarray(min_clearance, dtype=np.float64)
    contact = np.asarray(in_contact, dtype=bool)
    if clear.shape != contact.shape:
        raise ValueError(f"min_clearance {clear.shape} and in_contact {contact.shape} differ")
    close = (clear < threshold) | contact
    gap_steps = max(1, math.ceil(debounce / dt - 1e-9))
    count, in_interval, touched, gap = 0, False, False, 0
    for k in range(close.size):
        if close[k]:
            if not in_interval:
                in_interval, touched = True, False
            touched |= bool(contact[k])
            gap = 0
        elif in_interval:
            gap += 1
            if gap >= gap_steps:
                count += not touched
                in_interval = False
    if in_interval:
        count += not touched
    return count


# ---------------------------------------------------------------------------- path length (§4.2)
def optimal_length(
    grid: OccupancyGrid,
    start: Sequence[float],
    goal: Sequence[float],
    *,
    inflation: float = 0.0,
) -> float:
    """L*: the octile A* length between the start and goal cells on the inflated grid, m.

    Falls back to the plain grid when the inflation blocks the start or goal cell; returns NaN
    when no path exists.
    """
    s = grid.world_to_cell(float(start[0]), float(start[1]))
    g = grid.world_to_cell(float(goal[0]), float(goal[1]))
    for candidate in (grid.inflated(inflation), grid):
        if candidate.is_free(s) and candidate.is_free(g):
            try:
                return float(candidate.astar(s, g)[1])
            except PlanningError:
                return math.nan
    return math.nan


# ---------------------------------------------------------------------------- turns (§4.3)
def grid_turns(cells: ArrayLike) -> int:
    """Interior nodes of a grid path where the move direction (dx, dy) changes.

    Any change counts, 45° included; a U-turn counts once; repeated cells (waits) are skipped.
    """
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    d = np.diff(c, axis=0)
    d = d[np.any(d != 0, axis=1)]
    if len(d) < 2:
        return 0
    # normalise so that a straight run of 2-cell jumps is not a turn
    g = np.gcd(np.abs(d[:, 0]), np.abs(d[:, 1]))[:, None]
    d = d // g
    return int(np.count_nonzero(np.any(d[1:] != d[:-1], axis=1)))


def _segment_distance(p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]):
    ab = b - a
    denom = float(ab @ ab)
    if denom == 0.0:
        return np.linalg.norm(p - a, axis=1)
    t = np.clip((p - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def rdp(xy: ArrayLike, epsilon: float = RDP_EPSILON) -> NDArray[np.float64]:
    """Ramer–Douglas–Peucker simplification (point-to-segment distance, iterative)."""
    p = as_points(xy)
    n = len(p)
    if n < 3:
        return p.copy()
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        d = _segment_distance(p[i + 1 : j], p[i], p[j])
        k = int(np.argmax(d))
        if d[k] > epsilon:
            m = i + 1 + k
            keep[m] = True
            stack.extend([(i, m), (m, j)])
    return p[keep]


@dataclass(frozen=True)
class TurnStats:
    """Turn metrics of a continuous trajectory (§4.3).

    Attributes:
        turns: vertices with |Δψ| ≥ the threshold after merging.
        in_place_rotations: heading changes ≥ the threshold while translating < 0.1 m.
        heading_change: Σ|Δψ| over the simplified path, rad.
        reversals: sign changes between consecutive merged heading changes.
    """

    turns: int
    in_place_rotations: int
    heading_change: float
    reversals: int


def polyline_heading_changes(
    vertices: ArrayLike, merge_length: float = MERGE_LENGTH
) -> NDArray[np.float64]:
    """Δψ at the interior vertices of a polyline, merged per step 5 of §4.3.

    Consecutive vertices joined by a segment shorter than ``merge_length`` whose Δψ have the same
    sign are summed into one change.
    """
    v = as_points(vertices)
    seg = np.diff(v, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    nz = lengths > 1e-12
    seg, lengths = seg[nz], lengths[nz]
    if len(seg) < 2:
        return np.zeros(0)
    psi = np.arctan2(seg[:, 1], seg[:, 0])
    dpsi = wrap_angles(np.diff(psi))
    arc = np.cumsum(lengths)[:-1]  # arc-length position of each interior vertex
    real = np.abs(dpsi) > 1e-9  # collinear vertices are no vertices
    dpsi, arc = dpsi[real], arc[real]
    if dpsi.size == 0:
        return dpsi
    merged: list[float] = [float(dpsi[0])]
    for k in range(1, len(dpsi)):
        same_sign = np.sign(dpsi[k]) == np.sign(merged[-1])
        if arc[k] - arc[k - 1] < merge_length and same_sign:
            merged[-1] += float(dpsi[k])
        else:
            merged.append(float(dpsi[k]))
    return np.asarray(merged)


def in_place_rotations(
    poses: ArrayLike,
    *,
    threshold_deg: float = TURN_THRESHOLD_DEG,
    max_translation: float = IN_PLACE_TRANSLATION,
) -> int:
    """Heading changes of at least ``threshold_deg`` made while translating < ``max_translation``.

    Scans the raw poses: from each sample i, within the samples reachable by less than
    ``max_translation`` of arc length, the first where the unwrapped heading differs from ψ_i by
    the threshold starts a rotation; it extends while the heading keeps turning the same way,
    and the scan resumes after it.
    """
    q = np.asarray(poses, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] < 3:
        raise ValueError(f"in_place_rotations needs (n, 3) poses, got shape {q.shape}")
    if len(q) < 2:
        return 0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1))])
    h = np.concatenate([[0.0], np.cumsum(wrap_angles(np.diff(q[:, 2])))])
    thr = math.radians(threshold_deg)
    count, i, n = 0, 0, len(q)
    while i < n - 1:
        j = int(np.searchsorted(s, s[i] + max_translation, side="left"))
        window = np.abs(h[i:j] - h[i])
        hit = np.nonzero(window >= thr - 1e-12)[0]
        if hit.size == 0:
            i += 1
            continue
        e = i + int(hit[0])
        sign = np.sign(h[e] - h[i])
        while e + 1 < j and np.sign(h[e + 1] - h[e]) in (0.0, sign):
            e += 1
        count += 1
        i = e + 1
    return count


def trajectory_turns(
    poses: ArrayLike,
    *,
    min_move: float = MIN_MOVE,
    resample_step: float = RESAMPLE_STEP,
    epsilon: float = RDP_EPSILON,
    merge_length: float = MERGE_LENGTH,
    threshold_deg: float = TURN_THRESHOLD_DEG,
) -> TurnStats:
    """Turn metrics of a continuous trajectory by the robust definition of §4.3.

    Args:
        poses: (n, 3) poses (x, y, θ), or (n, 2) points (then no in-place rotations).
        min_move: step 1, samples that moved less than this from the last kept one drop, m.
        resample_step: step 2, arc-length spacing, m.
        epsilon: step 3, RDP tolerance, m.
        merge_length: step 5, merge length, m.
        threshold_deg: step 6, turn threshold, degrees.

    Returns:
        The :class:`TurnStats`.
    """
    q = np.asarray(poses, dtype=np.float64)
    p = as_points(q)
    rotations = in_place_rotations(q, threshold_deg=threshold_deg) if q.shape[1] >= 3 else 0
    if len(p) == 0:
        return TurnStats(0, rotations, 0.0, 0)
    kept = [p[0]]
    for pt in p[1:]:
        if np.linalg.norm(pt - kept[-1]) >= min_move:
            kept.append(pt)
    vertices = rdp(resample_polyline(np.asarray(kept), resample_step), epsilon)
    dpsi = polyline_heading_changes(vertices, merge_length)
    thr = math.radians(threshold_deg)
    turns = int(np.count_nonzero(np.abs(dpsi) >= thr - 1e-12))
    signs = np.sign(dpsi[dpsi != 0])
    reversals = int(np.count_nonzero(signs[1:] != signs[:-1]))
    return TurnStats(turns, rotations, float(np.sum(np.abs(dpsi))), reversals)


# ---------------------------------------------------------------------------- success and time
def first_arrival_index(reached: ArrayLike) -> int | None:
    """Index of the first step whose ``reached_goal`` flag is set, or None."""
    r = np.nonzero(np.asarray(reached, dtype=bool))[0]
    return int(r[0]) if r.size else None


def within_tolerance(position: Sequence[float], goal: Sequence[float], tolerance: float) -> bool:
    """Whether ‖p − goal‖ ≤ tolerance (§4.4)."""
    return math.hypot(position[0] - goal[0], position[1] - goal[1]) <= tolerance + 1e-12


def censored_time(arrival_time: float | None, t_max: float) -> float:
    """Time to goal, censored at T_max for failures (§4.5): never dropped."""
    if arrival_time is None or not math.isfinite(arrival_time):
        return float(t_max)
    return float(min(arrival_time, t_max))


def throughput_per_minute(tasks_completed: int, duration: float) -> float:
    """Lifelong throughput: tasks completed per simulated minute (§4.8)."""
    if duration <= 0:
        return math.nan
    return 60.0 * tasks_completed / duration


# ---------------------------------------------------------------------------- planning time (§4.6)
def timing_ms(step_times: ArrayLike) -> tuple[float, float]:
    """Mean and 95th percentile of per-step planning times given in seconds, in ms."""
    t = np.asarray(step_times, dtype=np.float64).ravel()
    t = t[np.isfinite(t)]
    if t.size == 0:
        return math.nan, math.nan
    return float(np.mean(t) * 1e3), float(np.percentile(t, 95) * 1e3)


# ---------------------------------------------------------------------------- convergence (§4.7)
def convergence_iteration(trace: ArrayLike, tol: float = CONVERGENCE_TOL) -> int | None:
    """k_conv = min{k : C*(k) ≤ C*(K) + tol}, 1-based; None for an empty or infeasible trace."""
    c = np.asarray(trace, dtype=np.float64).ravel()
    if c.size == 0 or not np.isfinite(c[-1]):
        return None
    return int(np.argmax(c <= c[-1] + tol)) + 1


def stagnation_iteration(
    trace: ArrayLike, window: int = STAGNATION_WINDOW, tol: float = CONVERGENCE_TOL
) -> int | None:
    """First 1-based k after which the finite C*(k) stays unchanged for ``window`` iterations.

    Returns None when no such plateau fits in the trace.
    """
    c = np.asarray(trace, dtype=np.float64).ravel()
    run_start, n = 0, c.size
    for k in range(1, n + 1):
        if k == n or not abs(c[k] - c[run_start]) <= tol:
            if np.isfinite(c[run_start]) and (k - 1 - run_start) >= window:
                return run_start + 1
            run_start = k
    return None


def best_so_far(costs: ArrayLike) -> NDArray[np.float64]:
    """Running minimum of per-iteration costs (NaN treated as infeasible)."""
    c = np.asarray(costs, dtype=np.float64).ravel()
    return np.minimum.accumulate(np.where(np.isnan(c), np.inf, c))


# ---------------------------------------------------------------------------- normalised metrics
def _rate(count: float, exposure: float, unit: float) -> float:
    if not (math.isfinite(exposure) and exposure > 0):
        return math.nan
    return float(count) * unit / float(exposure)


def events_per_task(events: float, tasks_completed: float) -> float:
    """Contact events per task completed (NaN when no task was completed)."""
    return _rate(events, tasks_completed, 1.0)


def events_per_100m(events: float, distance: float) -> float:
    """Contact events per 100 m driven (NaN when the robot did not move)."""
    return _rate(events, distance, 100.0)


def events_per_robot_hour(events: float, robot_time: float) -> float:
    """Contact events per robot-hour of driving; ``robot_time`` in seconds."""
    return _rate(events, robot_time, 3600.0)


def spl(success: bool, optimal_length: float, path_length: float) -> float:
    """Success weighted by path length (Anderson et al. 2018): S · L* / max(L, L*).

    Returns 0 for a failure, and NaN for a success without a finite positive L*.
    """
    if not success:
        return 0.0
    if not (math.isfinite(optimal_length) and optimal_length > 0):
        return math.nan
    return float(optimal_length / max(path_length, optimal_length))


def barn_score(
    success: bool,
    time_to_goal: float,
    optimal_length: float,
    v_max: float,
    clip: tuple[float, float] = BARN_CLIP,
) -> float:
    """The BARN-style score S · OT / clip(T, low·OT, high·OT), with OT = L* / v_max.

    A success at or below ``low`` times the optimal time scores 1/low (0.5 by default); one at
    ``high`` times it or slower scores 1/high; a failure scores 0.

    Args:
        success: whether the robot reached its goal.
        time_to_goal: its traversal time T, s.
        optimal_length: L*, m.
        v_max: the robot's top speed, m/s.
        clip: (low, high) multiples of OT.

    Returns:
        The score in [0, 1/low]; NaN for a success without a finite positive L*.
    """
    if not success:
        return 0.0
    if not (math.isfinite(optimal_length) and optimal_length > 0) or v_max <= 0:
        return math.nan
    ot = optimal_length / v_max
    return float(ot / min(max(time_to_goal, clip[0] * ot), clip[1] * ot))


def goal_distances(positions: ArrayLike, goals: ArrayLike) -> NDArray[np.float64]:
    """‖p_k − g_k‖ per sample, for (n, 2|3) positions and (n, 2) or (2,) goals."""
    p = as_points(positions)
    g = np.broadcast_to(np.asarray(goals, dtype=np.float64)[..., :2], p.shape)
    return np.hypot(p[:, 0] - g[:, 0], p[:, 1] - g[:, 1])


def deadlock_time(
    distance_to_goal: ArrayLike,
    active: ArrayLike,
    dt: float,
    *,
    window: float = DEADLOCK_WINDOW,
    min_progress: float = DEADLOCK_PROGRESS,
) -> float:
    """Seconds spent stuck: goal unreached and under ``min_progress`` m gained in ``window`` s.

    Samples k = 0..n are ``dt`` apart. The window ending at sample k (k ≥ w = round(window/dt))
    is stuck when every sample in it is active (goal unreached, not finished) and
    d_{k−w} − d_k < ``min_progress``. The deadlock time is dt times the number of sample
    intervals covered by at least one stuck window (:func:`stuck_intervals`): a robot that stands
    still for 12 s scores 12 s (plus the stretches of less than ``min_progress`` driving before
    and after it that the stuck windows reach into), one that pauses for 4 s scores 0.

    Args:
        distance_to_goal: d_k, the distance to the goal in force at sample k, m.
        active: whether the robot is still heading for that goal at sample k.
        dt: sample period, s.
        window: the window length, s.
        min_progress: the least progress over a window that is not a deadlock, m.

    Returns:
        The deadlock time, s.
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    stuck = stuck_intervals(distance_to_goal, active, max(1, round(window / dt)), min_progress)
    return float(np.count_nonzero(stuck) * dt)


def path_goal_distances(
    grid: OccupancyGrid, positions: ArrayLike, goals: ArrayLike
) -> NDArray[np.float64]:
    """The distance along the floor plan to the goal in force, per sample, m.

    The geodesic of :class:`acodwa_env.env.rewards.GoalDistance` (8-connected cells, then the
    straight line from the nearest of the 3 x 3 cells around the point), one Dijkstra field per
    distinct goal; the straight-line distance where the goal cannot be reached from the point.

    Args:
        grid: the floor plan.
        positions: (n, 2|3) positions.
        goals: (n, 2) goals, or one (2,) goal.
    """
    from acodwa_env.env.rewards import GoalDistance

    p = as_points(positions)
    g = np.broadcast_to(np.asarray(goals, dtype=np.float64)[..., :2], p.shape)
    straight = np.hypot(p[:, 0] - g[:, 0], p[:, 1] - g[:, 1])
    if not len(p):
        return straight
    along = GoalDistance(grid).along(p, g)
    return np.where(np.isfinite(along), along, straight)


def longest_stall(
    distance_to_goal: ArrayLike,
    active: ArrayLike,
    dt: float,
    *,
    window: float = DEADLOCK_WINDOW,
    min_progress: float = DEADLOCK_PROGRESS,
) -> float:
    """The longest single stuck stretch, s: the longest run of :func:`stuck_intervals`.

    Where :func:`deadlock_time` sums every stuck stretch of an episode, this is the longest one
    alone: the "no robot waits more than 20 s" figure of ``docs/algorithms.md`` §4. It counts a
    robot that stands for any reason (waiting for another robot, for a worker, with no plan,
    turning on the spot) and is measured the same way for every policy. The evaluation gives it
    the distances along the floor plan (:func:`path_goal_distances`), so that a robot driving
    round a shelf block, which gains nothing on the straight line for a while, is not stuck.

    Args: as :func:`deadlock_time`.

    Returns:
        The longest stuck stretch, s (0 if none).
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    stuck = stuck_intervals(distance_to_goal, active, max(1, round(window / dt)), min_progress)
    if not stuck.any():
        return 0.0
    edges = np.diff(np.concatenate([[0], stuck.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return float(np.max(ends - starts) * dt)


def stuck_intervals(
    distance_to_goal: ArrayLike, active: ArrayLike, window: int, min_progress: float
) -> NDArray[np.bool_]:
    """Per sample interval k -> k+1 (n of them), whether a stuck window covers it.

    The windows are those of :func:`deadlock_time`, ``window`` samples long.
    """
    d = np.asarray(distance_to_goal, dtype=np.float64).ravel()
    a = np.asarray(active, dtype=bool).ravel()
    if d.shape != a.shape:
        raise ValueError(f"distance_to_goal {d.shape} and active {a.shape} differ")
    w = window
    n = d.size - 1  # sample intervals
    if n < w:
        return np.zeros(max(n, 0), dtype=bool)
    end = np.arange(w, n + 1)
    inactive = np.concatenate([[0], np.cumsum(~a)])
    all_active = inactive[end + 1] - inactive[end - w] == 0
    stuck = end[all_active & (d[end - w] - d[end] < min_progress)]
    cover = np.zeros(n + 1, dtype=np.int64)
    np.add.at(cover, stuck - w, 1)
    np.add.at(cover, stuck, -1)
    return np.cumsum(cover)[:n] > 0


def turn_definition() -> str:
    """One sentence that states how trajectory turns are counted (printed beside turn tables)."""
    return (
        f"Trajectory turns: moves under {MIN_MOVE * 100:g} cm dropped, resampled every "
        f"{RESAMPLE_STEP:g} m, Ramer-Douglas-Peucker with tolerance {RDP_EPSILON:g} m, same-sign "
        f"bends closer than {MERGE_LENGTH:g} m merged, heading changes of at least "
        f"{TURN_THRESHOLD_DEG:g} degrees counted; plan grid turns: every direction change of the "
        "grid path, 45 degrees included."
    )
