"""Trajectory critics: the terms of the DWA objective (eq 18 as read in docs/algorithms.md §3.1).

Every critic scores a whole batch of rollouts at once and returns one **score per candidate,
greater is better** (the paper maximises G); ``-inf`` marks a candidate as inadmissible. The DWA
removes every candidate with a non-finite score from U, normalises each finite term over U and
takes the weighted sum G = l·h̃ + m·c̃ + n·ṽ (eq 18). Critics are registered by name
(``@register_critic("heading")``) so that YAML can list them.

Footprint: the 0.7 x 0.5 m rectangle inflated by 0.05 m. Against the static distance field (the
floor plan, sampled once per episode) it is approximated by three circles on the body axis plus
eight edge probes (see :class:`Footprint`); against dynamic lidar points the exact rectangle
distance is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from acodwa_env.errors import ConfigError
from acodwa_env.geometry import wrap_angles
from acodwa_env.grid import DistanceField
from acodwa_env.kinematics import DriveLimits

#: largest spacing of the footprint's edge probes against the floor plan, m
PROBE_SPACING = 0.05


@dataclass(frozen=True)
class Footprint:
    """Oriented rectangle footprint and its cover for distance-field queries.

    Against the static distance field the inflated rectangle is covered by ``n_circles`` circles
    of radius W/2 + inflation + 0.01 m on the body axis, the end ones touching the inflated ends
    (a "stadium": exact along the axis, 1 cm wide at the sides), plus point probes at the
    corners and every ``PROBE_SPACING`` (at most 5 cm) along the inflated front and rear edges,
    where the stadium is too thin: with probes only at the corners and ±W/4 a convex shelf corner
    between two probes reached 4 cm past the edge unseen, most of the inflation; at 5 cm
    spacing at most ~2.5 cm. Against
    lidar points the exact rectangle distance is used. (A cover of equal circles that contains
    the corners bulges by 0.15 m or more beyond the ends, which puts a 0.7 m robot parked in a
    1 m cell "in contact".)

    Attributes:
        length: body length along the heading, metres.
        width: body width, metres.
        inflation: safety margin added around the rectangle, metres.
        n_circles: number of circles along the body axis.
    """

    length: float = 0.7
    width: float = 0.5
    inflation: float = 0.05
    n_circles: int = 3

    def __post_init__(self) -> None:
        if self.n_circles < 1 or self.length <= 0 or self.width <= 0 or self.inflation < 0:
            raise ConfigError(
                f"footprint needs length, width > 0, inflation >= 0 and n_circles >= 1; got "
                f"{self.length}, {self.width}, {self.inflation}, {self.n_circles}"
            )

    @property
    def half_length(self) -> float:
        """Inflated half length, metres."""
        return 0.5 * self.length + self.inflation

    @property
    def half_width(self) -> float:
        """Inflated half width, metres."""
        return 0.5 * self.width + self.inflation

    @property
    def radius(self) -> float:
        """Radius of each cover circle, metres."""
        return self.half_width + 0.01

    @property
    def offsets(self) -> NDArray[np.float64]:
        """Circle centres along the body axis, metres from the robot centre."""
        end = max(self.half_length - self.radius, 0.0)
        return np.linspace(-end, end, self.n_circles) if self.n_circles > 1 else np.zeros(1)

    @property
    def corners(self) -> NDArray[np.float64]:
        """Point probes on the inflated front and rear edges, corners included, (2k, 2)."""
        hl, hw = self.half_length, self.half_width
        k = math.ceil(2.0 * hw / PROBE_SPACING - 1e-9) + 1
        ys = np.linspace(hw, -hw, k)
        return np.concatenate(
            [np.stack([np.full(k, hl), ys], axis=1), np.stack([np.full(k, -hl), ys], axis=1)]
        )


def field_at(field: DistanceField, x: NDArray[np.float64], y: NDArray[np.float64]):
    """Clearance at world points, bilinear between the field's sample centres (0 outside).

    The nearest-sample value (:meth:`acodwa_env.grid.DistanceField.query`) is off by up to half
    a sample (2.5 cm at 0.05 m) along a shelf face, half the footprint's inflation; between
    sample centres the distance to a face is linear and the interpolation exact. This is the
    readable reference of the numba kernel's ``_field``.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    v = field.values  # gathered, then widened to float64 (exact; widening all costs ~1 ms)
    h, w = v.shape
    ox, oy, res = float(field.origin[0]), float(field.origin[1]), float(field.resolution)
    inside = (x >= ox) & (y >= oy) & (np.floor((x - ox) / res) < w) & (np.floor((y - oy) / res) < h)
    fx, fy = (x - ox) / res - 0.5, (y - oy) / res - 0.5
    ix, iy = np.floor(fx), np.floor(fy)
    tx, ty = fx - ix, fy - iy
    x0, x1 = np.clip(ix, 0, w - 1).astype(np.int64), np.clip(ix + 1, 0, w - 1).astype(np.int64)
    y0, y1 = np.clip(iy, 0, h - 1).astype(np.int64), np.clip(iy + 1, 0, h - 1).astype(np.int64)
    f64 = np.float64
    bottom = (1.0 - tx) * v[y0, x0].astype(f64) + tx * v[y0, x1].astype(f64)
    top = (1.0 - tx) * v[y1, x0].astype(f64) + tx * v[y1, x1].astype(f64)
    return np.where(inside, (1.0 - ty) * bottom + ty * top, 0.0)


def rectangle_point_distance(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    theta: NDArray[np.float64],
    points: NDArray[np.float64],
    half_length: float,
    half_width: float,
) -> NDArray[np.float64]:
    """Signed distance from oriented rectangles at poses (shape S) to the nearest of (p, 2) points.

    Returns:
        Shape S; negative when a point lies inside the rectangle.
    """
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    dx = points[:, 0] - x[..., None]
    dy = points[:, 1] - y[..., None]
    ax = np.abs(dx * c + dy * s) - half_length
    ay = np.abs(dy * c - dx * s) - half_width
    outside = np.hypot(np.maximum(ax, 0.0), np.maximum(ay, 0.0))
    return (outside + np.minimum(np.maximum(ax, ay), 0.0)).min(axis=-1)


@dataclass(frozen=True)
class Rollouts:
    """A batch of constant-(v, ω) trajectories and their clearance.

    Attributes:
        v: (n,) linear velocities, m/s.
        w: (n,) angular velocities, rad/s.
        t: (T,) sample times after the start, s (dt .. horizon).
        x: (n, T) x positions.
        y: (n, T) y positions.
        theta: (n, T) headings (unwrapped).
        start: start pose (x, y, theta).
        clearance: (n, T) footprint clearance at each sample (negative = overlap), metres;
            inf after the first contact ``t_hit`` (the trajectory ends there).
        min_clearance: (n,) minimum over the trajectory (up to its first contact), metres.
        t_hit: (n,) first time the clearance is <= 0 (inf if never), s.
        d_free: (n,) arc length travelled up to the last sample before the contact, metres
            (inf if none) (eq 15).
        t_hit_dynamic: (n,) first time the clearance to the predicted *dynamic* points alone is
            a hit (inf if never; same "deeper than now" rule as ``t_hit``), or None.
        min_dynamic_clearance: (n,) minimum clearance to the predicted dynamic points (capped:
            exact below ~0.5 m), or None.
        start_clearance: the footprint clearance at the start pose, m, or None.
    """

    v: NDArray[np.float64]
    w: NDArray[np.float64]
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    theta: NDArray[np.float64]
    start: tuple[float, float, float]
    clearance: NDArray[np.float64]
    min_clearance: NDArray[np.float64]
    t_hit: NDArray[np.float64]
    d_free: NDArray[np.float64]
    t_hit_dynamic: NDArray[np.float64] | None = None
    min_dynamic_clearance: NDArray[np.float64] | None = None
    start_clearance: float | None = None

    def __len__(self) -> int:
        return int(self.v.size)


def dynamic_clearance(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    theta: NDArray[np.float64],
    footprint: Footprint,
    dynamic_points: NDArray[np.float64],
    dynamic_inflation: float = 0.0,
    *,
    velocities: NDArray[np.float64] | None = None,
    times: NDArray[np.float64] | None = None,
    inflation_rate: float = 0.0,
) -> NDArray[np.float64]:
    """Clearance of the inflated footprint to the (predicted) dynamic points only (inf if none).

    Arguments as :func:`footprint_clearance`; the margin is
    ``dynamic_inflation + inflation_rate·t``.
    """
    if not dynamic_points.size:
        return np.full(np.shape(x), np.inf)
    hl, hw = footprint.half_length, footprint.half_width
    if times is None:
        d = rectangle_point_distance(x, y, theta, dynamic_points, hl, hw)
        return d - dynamic_inflation
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    tt = np.broadcast_to(np.asarray(times, dtype=np.float64), x.shape)[..., None]
    vel = np.zeros_like(dynamic_points) if velocities is None else velocities
    dx = dynamic_points[:, 0] + vel[:, 0] * tt - x[..., None]
    dy = dynamic_points[:, 1] + vel[:, 1] * tt - y[..., None]
    ax = np.abs(dx * c + dy * s) - hl
    ay = np.abs(dy * c - dx * s) - hw
    outside = np.hypot(np.maximum(ax, 0.0), np.maximum(ay, 0.0))
    d = (outside + np.minimum(np.maximum(ax, ay), 0.0)).min(axis=-1)
    return d - (dynamic_inflation + inflation_rate * tt[..., 0])


def footprint_clearance(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    theta: NDArray[np.float64],
    footprint: Footprint,
    field: DistanceField,
    dynamic_points: NDArray[np.float64],
    dynamic_inflation: float = 0.0,
    *,
    velocities: NDArray[np.float64] | None = None,
    times: NDArray[np.float64] | None = None,
    inflation_rate: float = 0.0,
) -> NDArray[np.float64]:
    """Clearance of the inflated footprint at a batch of poses (static field, dynamic points).

    This is the readable reference of :func:`baselines.local_controllers.kernels.rollout_clearance`.

    Args:
        x: positions, any shape S.
        y: same shape as ``x``.
        theta: headings, same shape.
        footprint: the footprint.
        field: static clearance field of the floor plan.
        dynamic_points: (p, 2) world points of robots/workers from the lidar (or camera).
        dynamic_inflation: extra margin around dynamic points (they move), metres.
        velocities: (p, 2) estimated point velocities; with ``times`` the points are predicted
            to p + vel·t.
        times: sample times broadcasting against ``x`` (e.g. (T,) for (n, T) poses), s.
        inflation_rate: growth of the dynamic margin per second of prediction, m/s.

    Returns:
        Clearance (metres) with shape S; negative where the footprint overlaps an obstacle.
    """
    off = footprint.offsets
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    circles = field_at(field, x[..., None] + off * c, y[..., None] + off * s)
    clear = circles.min(axis=-1) - footprint.radius
    k = footprint.corners
    kx = x[..., None] + k[:, 0] * c - k[:, 1] * s
    ky = y[..., None] + k[:, 0] * s + k[:, 1] * c
    clear = np.minimum(clear, field_at(field, kx, ky).min(axis=-1))
    if dynamic_points.size:
        d = dynamic_clearance(
            x, y, theta, footprint, dynamic_points, dynamic_inflation,
            velocities=velocities, times=times, inflation_rate=inflation_rate,
        )  # fmt: skip
        clear = np.minimum(clear, d)
    return clear


@dataclass(frozen=True)
class CriticContext:
    """What critics may look at besides the rollouts.

    Attributes:
        target: heading target (look-ahead point, or the goal for plain DWA), world, metres.
        limits: the robot's drive limits.
        c_max: clearance clip, metres (docs/algorithms.md §1.6).
        goal: the final goal if the target is the goal itself (enables slowing down), else None.
        goal_tolerance: arrival radius, metres.
        path: (m, 2) local global-path points from the robot's projection on, or None.
        heading_margin: heading is evaluated before the rollout comes this close to the target.
        lookahead: carrot distance along the path for the heading term, metres.
        speed_cap: speed above which the velocity term stops rewarding speed, m/s (or None).
        heading_carrot: score heading against a carrot ahead of each end pose on the path.
    """

    target: NDArray[np.float64]
    limits: DriveLimits
    c_max: float = 1.5
    goal: NDArray[np.float64] | None = None
    goal_tolerance: float = 0.3
    path: NDArray[np.float64] | None = None
    heading_margin: float = 0.5
    lookahead: float = 1.5
    speed_cap: float | None = None
    heading_carrot: bool = False


class TrajectoryCritic(Protocol):
    """Scores a batch of rollouts; greater is better, ``-inf`` = inadmissible."""

    name: ClassVar[str]

    def score(self, rollouts: Rollouts, ctx: CriticContext) -> NDArray[np.float64]:
        """Returns (n,) scores."""
        ...


CRITICS: dict[str, type] = {}


def register_critic(name: str) -> Callable[[type], type]:
    """Class decorator registering a critic under its YAML name."""

    def deco(cls: type) -> type:
        setattr(cls, "name", name)  # noqa: B010 -- a class attribute set by the decorator
        CRITICS[name] = cls
        return cls

    return deco


def make_critic(name: str) -> TrajectoryCritic:
    """Builds a registered critic.

    Raises:
        ConfigError: for an unknown name.
    """
    if name not in CRITICS:
        raise ConfigError(f"unknown critic {name!r}; choose one of {sorted(CRITICS)}")
    return CRITICS[name]()


def _interp_path(
    path: NDArray[np.float64], cum: NDArray[np.float64], s: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Points at arc lengths ``s`` along a polyline with cumulative lengths ``cum``."""
    return np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], axis=-1)


def project_on_path(
    p: NDArray[np.float64], path: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Projects points (n, 2) on a polyline (m >= 2, 2).

    Returns:
        Arc length of each projection, distance to the polyline, and the cumulative lengths.
    """
    a, b = path[:-1], path[1:]
    ab = b - a
    seg = np.hypot(ab[:, 0], ab[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.clip(((p[:, None, :] - a) * ab).sum(axis=2) / np.maximum(seg**2, 1e-12), 0.0, 1.0)
    proj = a + t[..., None] * ab
    d = np.hypot(p[:, None, 0] - proj[..., 0], p[:, None, 1] - proj[..., 1])
    k = np.argmin(d, axis=1)
    rows = np.arange(p.shape[0])
    return cum[k] + t[rows, k] * seg[k], d[rows, k], cum


@register_critic("heading")
class HeadingCritic:
    """h = π − |wrap(atan2(target − p) − ψ)| (eq 18 term θ, read as Fox's 180° − θ).

    With a global path (ACO-DWA, A*-DWA) the "target line" is the path: each candidate is scored
    at its end pose against the point ``lookahead`` metres along the path beyond the projection
    of that end pose (pure pursuit from the predicted pose). A fast candidate that overshoots a
    corner ends up in the wrong aisle and points away from its carrot; a straight candidate on a
    straight path scores π. Near the end of the path, and without a path (plain DWA), the target
    is the point itself, scored at the rollout sample where the travelled arc ``v·t`` last stays
    below ``‖target − p0‖ − heading_margin`` (at least the first sample): evaluated at the
    horizon end, a 4 m rollout would overshoot a near target and look "turned away".
    """

    name: ClassVar[str] = "heading"

    def score(self, rollouts: Rollouts, ctx: CriticContext) -> NDArray[np.float64]:
        """Heading score in [0, π] per candidate."""
        x0, y0, _ = rollouts.start
        n = len(rollouts)
        dist = math.hypot(ctx.target[0] - x0, ctx.target[1] - y0)
        reach = max(dist - ctx.heading_margin, 0.0)
        arc = np.abs(rollouts.v)[:, None] * rollouts.t[None, :]
        k = np.clip((arc <= reach + 1e-9).sum(axis=1) - 1, 0, rollouts.t.size - 1)
        rows = np.arange(n)
        px, py = rollouts.x[rows, k], rollouts.y[rows, k]
        psi = rollouts.theta[rows, k]
        tx = np.full(n, float(ctx.target[0]))
        ty = np.full(n, float(ctx.target[1]))
        if ctx.heading_carrot and ctx.path is not None and len(ctx.path) >= 2:
            end = np.stack([rollouts.x[:, -1], rollouts.y[:, -1]], axis=1)
            s_end, _, cum = project_on_path(end, ctx.path)
            on_path = s_end + ctx.lookahead <= cum[-1]
            carrot = _interp_path(ctx.path, cum, s_end + ctx.lookahead)
            px = np.where(on_path, end[:, 0], px)
            py = np.where(on_path, end[:, 1], py)
            psi = np.where(on_path, rollouts.theta[:, -1], psi)
            tx = np.where(on_path, carrot[:, 0], tx)
            ty = np.where(on_path, carrot[:, 1], ty)
        bearing = np.arctan2(ty - py, tx - px)
        err = wrap_angles(bearing - psi)
        return np.pi - np.abs(err)


@register_critic("clearance")
class ClearanceCritic:
    """c = min(trajectory clearance, c_max) (eq 18 term dist), with Fox's arc distance on contact.

    A collision-free rollout scores its minimum footprint clearance clipped to [0, c_max]. A
    rollout that touches an obstacle within the horizon scores c_max·(t_hit/T − 1) ∈ [−c_max, 0):
    below every free one, and better the later the contact (Fox's "distance to the closest
    obstacle on the curvature"). Clipping colliding rollouts to 0 would make all of them equal
    and leave no gradient for swerving around a robot ahead.
    """

    name: ClassVar[str] = "clearance"

    def score(self, rollouts: Rollouts, ctx: CriticContext) -> NDArray[np.float64]:
        """Clearance score in [−c_max, c_max] per candidate."""
        free = np.clip(rollouts.min_clearance, 0.0, ctx.c_max)
        horizon = float(rollouts.t[-1])
        frac = np.where(np.isfinite(rollouts.t_hit), rollouts.t_hit, horizon) / horizon
        return np.where(np.isfinite(rollouts.t_hit), ctx.c_max * (frac - 1.0), free)


@register_critic("velocity")
class VelocityCritic:
    """v = u, the candidate's speed (eq 18's n·u_max read as Fox's vel term).

    With a speed cap (the navigation policy's stopping speed for the goal and for sharp turns of
    the path ahead, see :func:`baselines.navigation_policy.speed_cap`) speed is rewarded only up
    to the cap and faster candidates score ``2·cap − u`` (clipped at 0). Min-max normalisation
    over the 0.2 m/s-wide window otherwise gives the fastest candidate the full weight n at every
    step, and the robot never slows down for a corner or its goal.
    """

    name: ClassVar[str] = "velocity"

    def score(self, rollouts: Rollouts, ctx: CriticContext) -> NDArray[np.float64]:
        """Velocity score (m/s) per candidate."""
        u = rollouts.v.astype(np.float64)
        if ctx.speed_cap is None:
            return np.maximum(u, 0.0)
        cap = float(ctx.speed_cap)
        return np.maximum(np.where(u <= cap, u, 2.0 * cap - u), 0.0)


@register_critic("path_distance")
class PathDistanceCritic:
    """Closeness of the rollout end to the global path: max(0, 2 m − distance) (Nav2 PathDist)."""

    name: ClassVar[str] = "path_distance"
    reference: ClassVar[float] = 2.0

    def score(self, rollouts: Rollouts, ctx: CriticContext) -> NDArray[np.float64]:
        """Path closeness score (m) per candidate; 0 everywhere when there is no path."""
        if ctx.path is None or len(ctx.path) == 0:
            return np.zeros(len(rollouts))
        end = np.stack([rollouts.x[:, -1], rollouts.y[:, -1]], axis=1)
        if len(ctx.path) == 1:
            d = np.hypot(end[:, 0] - ctx.path[0, 0], end[:, 1] - ctx.path[0, 1])
        else:
            d = project_on_path(end, ctx.path)[1]
        return np.maximum(self.reference - d, 0.0)


@register_critic("goal_distance")
class GoalDistanceCritic:
    """Progress towards the target: max(0, d0 + u_max·T − ‖p_end − target‖) (Nav2 GoalDist)."""

    name: ClassVar[str] = "goal_distance"

    def score(self, rollouts: Rollouts, ctx: CriticContext) -> NDArray[np.float64]:
        """Goal progress score (m) per candidate."""
        goal = ctx.target if ctx.goal is None else ctx.goal
        x0, y0, _ = rollouts.start
        ref = math.hypot(goal[0] - x0, goal[1] - y0) + ctx.limits.v_max * float(rollouts.t[-1])
        d = np.hypot(rollouts.x[:, -1] - goal[0], rollouts.y[:, -1] - goal[1])
        return np.maximum(ref - d, 0.0)
