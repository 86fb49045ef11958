"""Observation spaces and their construction from the world state.

Dict observation (all float32):

==========  =========  ===========================================================
key         shape      meaning
==========  =========  ===========================================================
lidar       (n_rays,)  ranges, m, in [0, lidar.range]
goal        (2,)       current goal in the robot frame (forward, left), m
velocity    (2,)       measured (v m/s, w rad/s), clipped to the drive limits
pose        (3,)       own pose (x m, y m, theta rad in [-pi, pi))
==========  =========  ===========================================================

The flat observation concatenates ``lidar / range``, ``goal / diag``, ``v / v_max``,
``w / w_max``, ``cos theta``, ``sin theta``, ``(x - x0) / W * 2 - 1`` and ``(y - y0) / H * 2 - 1``
(all in [-1, 1]), ``diag`` being the site diagonal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from acodwa_env.config import EnvConfig
from acodwa_env.grid import OccupancyGrid

if TYPE_CHECKING:
    from acodwa_env.policy import EpisodeContext

F32 = np.float32


class ObservationBuilder:
    """Builds the spaces once and fills observations from arrays.

    Args:
        config: the environment configuration.
        grid: the floor plan (for the pose and goal bounds).
    """

    def __init__(self, config: EnvConfig, grid: OccupancyGrid) -> None:
        self.config = config
        x0, y0, x1, y1 = grid.extent
        self.extent = (x0, y0, x1, y1)
        self.diag = math.hypot(x1 - x0, y1 - y0)
        r = config.robot
        lid = config.lidar
        self.range = lid.range
        self.v_lo, self.v_hi = r.v_min, r.v_max
        self.w_max = r.w_max
        self.dict_space = spaces.Dict(
            {
                "lidar": spaces.Box(0.0, lid.range, (lid.n_rays,), F32),
                "goal": spaces.Box(-self.diag, self.diag, (2,), F32),
                "velocity": spaces.Box(
                    np.array([r.v_min, -r.w_max], F32), np.array([r.v_max, r.w_max], F32)
                ),
                "pose": spaces.Box(
                    np.array([x0, y0, -math.pi], F32), np.array([x1, y1, math.pi], F32)
                ),
            }
        )
        self.det_scale: NDArray[np.float32] | None = None
        if config.perception.enabled:
            from acodwa_env.perception.detection import observation_bounds

            low, high = observation_bounds(config.perception.n_slots, self.det_range(config))
            self.dict_space["detections"] = spaces.Box(low, high, dtype=F32)
            self.det_scale = np.maximum(np.abs(low), np.abs(high))
        n_det = 0 if self.det_scale is None else self.det_scale.size
        self.flat_dim = lid.n_rays + 8 + n_det
        self.flat_space = spaces.Box(-1.0, 1.0, (self.flat_dim,), F32)
        self.space = self.flat_space if config.observation == "flat" else self.dict_space

    @staticmethod
    def det_range(config: EnvConfig) -> float:
        """Maximum detection range of the camera (its ``max_range``, default 8 m)."""
        return float(config.perception.camera.get("max_range", 8.0))

    def build(
        self,
        scans: NDArray[np.float64],
        poses: NDArray[np.float64],
        vel: NDArray[np.float64],
        goals: NDArray[np.float64],
        indices: NDArray[np.int64],
        detections: NDArray[np.float32] | None = None,
    ) -> list[dict[str, NDArray[np.float32]] | NDArray[np.float32]]:
        """The observations of robots ``indices``, vectorised.

        Args:
            scans: (n, n_rays) lidar ranges.
            poses: (n, 3) poses.
            vel: (n, 2) measured velocities.
            goals: (n, 2) world goals.
            indices: robots to observe.
            detections: (n, n_slots, 6) encoded camera detections when perception is on.

        Returns:
            One dict (or flat array) per index, inside :attr:`space`.
        """
        out = self.arrays(scans, poses, vel, goals, indices, detections)
        if isinstance(out, np.ndarray):
            return list(out)
        return [{key: arr[k] for key, arr in out.items()} for k in range(len(indices))]

    def arrays(
        self,
        scans: NDArray[np.float64],
        poses: NDArray[np.float64],
        vel: NDArray[np.float64],
        goals: NDArray[np.float64],
        indices: NDArray[np.int64],
        detections: NDArray[np.float32] | None = None,
    ) -> NDArray[np.float32] | dict[str, NDArray[np.float32]]:
        """:meth:`build` as stacked arrays: (m, flat_dim), or one (m, ...) array per dict key.

        Every operation is elementwise per robot, so a row does not depend on which other
        robots are observed with it (the vector env observes all its copies in one call).
        """
        p = poses[indices]
        th = (p[:, 2] + math.pi) % (2.0 * math.pi) - math.pi  # geometry.wrap_angles, inlined
        th[th >= math.pi] = -math.pi
        c, s = np.cos(th), np.sin(th)
        dx = goals[indices, 0] - p[:, 0]
        dy = goals[indices, 1] - p[:, 1]
        diag = self.diag
        clip = np.clip
        gx = clip(c * dx + s * dy, -diag, diag)
        gy = clip(-s * dx + c * dy, -diag, diag)
        v = clip(vel[indices, 0], self.v_lo, self.v_hi)
        w = clip(vel[indices, 1], -self.w_max, self.w_max)
        x0, y0, x1, y1 = self.extent
        x = clip(p[:, 0], x0, x1)
        y = clip(p[:, 1], y0, y1)
        lidar = clip(scans[indices], 0.0, self.range).astype(F32)
        m = len(indices)
        if self.config.observation == "flat":
            k = lidar.shape[1]
            flat = np.empty((m, self.flat_dim), dtype=F32)
            flat[:, :k] = lidar / F32(self.range)
            tail = (
                gx / diag, gy / diag, v / max(self.v_hi, 1e-9), w / self.w_max,
                c, s, 2 * (x - x0) / (x1 - x0) - 1, 2 * (y - y0) / (y1 - y0) - 1,
            )  # fmt: skip
            for j, col in enumerate(tail):
                flat[:, k + j] = col  # float64 -> float32, rounded as astype does
            if detections is not None and self.det_scale is not None:
                det = detections[indices] / self.det_scale
                flat[:, k + 8 :] = det.reshape(m, -1)
            return np.clip(flat, -1.0, 1.0, out=flat)
        goal = np.empty((m, 2), dtype=F32)
        goal[:, 0], goal[:, 1] = gx, gy
        velocity = np.empty((m, 2), dtype=F32)
        velocity[:, 0], velocity[:, 1] = v, w
        pose = np.empty((m, 3), dtype=F32)
        pose[:, 0], pose[:, 1], pose[:, 2] = x, y, th
        out = {"lidar": lidar, "goal": goal, "velocity": velocity, "pose": pose}
        if detections is not None:
            out["detections"] = detections[indices]
        return out


class ObservationFlattener:
    """Turns one dict observation into the env's flat observation (same builder, same formula).

    Args:
        context: the episode context (robot, lidar and floor plan define the normalisation).
    """

    def __init__(self, context: EpisodeContext) -> None:
        cfg = EnvConfig(robot=context.robot, lidar=context.lidar, observation="flat")
        self.builder = ObservationBuilder(cfg, context.layout.grid)
        self.dim = self.builder.flat_dim
        self._index = np.zeros(1, dtype=np.int64)

    def __call__(self, observation: Mapping[str, NDArray[np.float32]] | NDArray[np.float32]):
        """The flat observation (float32, shape (n_rays + 8,)); flat input passes through."""
        if not isinstance(observation, Mapping):
            flat = np.asarray(observation, dtype=np.float32)
            if flat.shape != (self.dim,):
                raise ValueError(f"flat observation has shape {flat.shape}, expected ({self.dim},)")
            return flat
        pose = np.asarray(observation["pose"], dtype=np.float64)
        g = np.asarray(observation["goal"], dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        # the builder takes the world goal; the observation holds it in the robot frame
        goal = pose[:2] + np.array([c * g[0] - s * g[1], s * g[0] + c * g[1]])
        lidar = np.asarray(observation["lidar"], dtype=np.float64)
        vel = np.asarray(observation["velocity"], dtype=np.float64)
        out = self.builder.build(lidar[None], pose[None], vel[None], goal[None], self._index)
        return np.asarray(out[0], dtype=np.float32)
