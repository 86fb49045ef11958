"""Differential-drive (unicycle) kinematics shared by the simulator and the planners.

The simulator drives its pymunk bodies with the same velocity limits and the planners predict
with :func:`unicycle_step`, so the model a planner rolls out and the world it acts in cannot
drift apart.

Model (paper, "spatial kinematics of the handling robot"; Fox et al. 1997)::

    x' = x + v/w (sin(θ + wΔt) - sin θ)      (w ≠ 0)
    y' = y - v/w (cos(θ + wΔt) - cos θ)
    θ' = θ + wΔt
    and the straight line x' = x + vΔt cos θ, y' = y + vΔt sin θ for w → 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

_W_EPS = 1e-6


def unicycle_step(
    x: ArrayLike, y: ArrayLike, theta: ArrayLike, v: ArrayLike, w: ArrayLike, dt: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Advances unicycle poses by one exact arc of constant (v, w) over ``dt`` seconds.

    All array arguments broadcast against each other, so one call rolls out every DWA
    candidate at once.

    Args:
        x: x position(s) in metres.
        y: y position(s) in metres.
        theta: heading(s) in radians, counter-clockwise from +x.
        v: linear velocity (m/s).
        w: angular velocity (rad/s).
        dt: duration(s) in seconds (broadcast with the others: times of a rollout).

    Returns:
        The new (x, y, theta); theta is not wrapped.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    dt = np.asarray(dt, dtype=np.float64)
    theta_new = theta + w * dt
    straight = np.abs(w) < _W_EPS
    w_safe = np.where(straight, 1.0, w)
    dx_arc = v / w_safe * (np.sin(theta_new) - np.sin(theta))
    dy_arc = -v / w_safe * (np.cos(theta_new) - np.cos(theta))
    mid = theta + 0.5 * w * dt
    dx_line = v * dt * np.cos(mid)
    dy_line = v * dt * np.sin(mid)
    return (
        x + np.where(straight, dx_line, dx_arc),
        y + np.where(straight, dy_line, dy_arc),
        theta_new,
    )


@dataclass(frozen=True)
class DriveLimits:
    """Velocity and acceleration limits of a differential-drive robot (SI units).

    Attributes:
        v_min: lowest linear velocity (m/s); 0 forbids reversing (the paper's U_S, eq 14).
        v_max: highest linear velocity (m/s); the paper's robot: 2.0.
        w_max: highest angular speed (rad/s); the paper's robot: 2.5.
        a_lin: linear acceleration (m/s²).
        a_brake: linear deceleration (m/s²).
        alpha: angular acceleration (rad/s²).
    """

    v_min: float = 0.0
    v_max: float = 2.0
    w_max: float = 2.5
    a_lin: float = 1.0
    a_brake: float = 1.0
    alpha: float = 3.0

    def clamp_command(
        self, v_now: float, w_now: float, v_target: float, w_target: float, dt: float
    ) -> tuple[float, float]:
        """Applies the velocity box (eq 14) and the acceleration window (eq 16) to a command.

        Args:
            v_now: current linear velocity (m/s).
            w_now: current angular velocity (rad/s).
            v_target: requested linear velocity (m/s).
            w_target: requested angular velocity (rad/s).
            dt: control period (s).

        Returns:
            The (v, w) that the drive actually executes over the next period.
        """
        v_t = min(max(v_target, self.v_min), self.v_max)
        w_t = min(max(w_target, -self.w_max), self.w_max)
        up = v_now + self.a_lin * dt
        down = v_now - self.a_brake * dt
        v = min(max(v_t, down), up)
        w = min(max(w_t, w_now - self.alpha * dt), w_now + self.alpha * dt)
        v = min(max(v, self.v_min), self.v_max)
        w = min(max(w, -self.w_max), self.w_max)
        return v, w

    def clamp_commands(
        self, now: NDArray[np.float64], target: NDArray[np.float64], dt: float
    ) -> NDArray[np.float64]:
        """Vectorised :meth:`clamp_command` for (n, 2) arrays of (v, w) (one compiled loop)."""
        return _clamp_commands(
            np.ascontiguousarray(now, dtype=np.float64),
            np.ascontiguousarray(target, dtype=np.float64),
            self.v_min, self.v_max, self.w_max,
            self.a_brake * dt, self.a_lin * dt, self.alpha * dt,
        )  # fmt: skip


@nb.njit(cache=True, inline="always")
def _clip(x, lo, hi):
    # np.clip's value: x itself when it equals a bound (so -0.0 stays -0.0)
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@nb.njit(cache=True)
def _clamp_commands(now, target, v_min, v_max, w_max, down, up, turn):
    # the arithmetic of clamp_command, clipped as np.clip clips
    n = now.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        v_t = _clip(target[i, 0], v_min, v_max)
        w_t = _clip(target[i, 1], -w_max, w_max)
        v = _clip(v_t, now[i, 0] - down, now[i, 0] + up)
        w = _clip(w_t, now[i, 1] - turn, now[i, 1] + turn)
        out[i, 0] = _clip(v, v_min, v_max)
        out[i, 1] = _clip(w, -w_max, w_max)
    return out


def decode_action(action: NDArray[np.floating], limits: DriveLimits) -> tuple[float, float]:
    """Maps a normalised action in [-1, 1]² to a velocity target (v, w).

    ``a[0] = -1`` requests ``v_min`` and ``a[0] = +1`` requests ``v_max`` (linear in between);
    ``a[1]`` scales ``w_max`` symmetrically. Finite values outside [-1, 1] are clipped.

    Args:
        action: array of shape (2,).
        limits: the robot's drive limits.

    Returns:
        The requested (v, w) in m/s and rad/s.
    """
    a0 = min(max(float(action[0]), -1.0), 1.0)
    a1 = min(max(float(action[1]), -1.0), 1.0)
    v = limits.v_min + 0.5 * (a0 + 1.0) * (limits.v_max - limits.v_min)
    return v, a1 * limits.w_max


def decode_actions(actions: NDArray[np.floating], limits: DriveLimits) -> NDArray[np.float64]:
    """Vectorised :func:`decode_action` for an (n, 2) array of actions."""
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    out = np.empty_like(a)
    out[:, 0] = limits.v_min + 0.5 * (a[:, 0] + 1.0) * (limits.v_max - limits.v_min)
    out[:, 1] = a[:, 1] * limits.w_max
    return out


def encode_action(v: float, w: float, limits: DriveLimits) -> NDArray[np.float32]:
    """Inverse of :func:`decode_action`: the normalised action that requests (v, w).

    Args:
        v: linear velocity (m/s), clipped to [v_min, v_max].
        w: angular velocity (rad/s), clipped to [-w_max, w_max].
        limits: the robot's drive limits.

    Returns:
        A float32 array of shape (2,) in [-1, 1].
    """
    span = max(limits.v_max - limits.v_min, 1e-9)
    a0 = 2.0 * (v - limits.v_min) / span - 1.0
    a1 = w / limits.w_max
    return np.clip(np.array([a0, a1], dtype=np.float32), -1.0, 1.0)
