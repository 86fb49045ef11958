"""The DWA's stall escape: a state machine with a named mode (docs/planners_local.md, Standoffs).

A robot that stalls (the admissible set empty, or standing still although it wants to move) for
``stall_time`` seconds hands control to the escape until it faces its target again or a phase
times out. The modes and what the robot does in each:

- ``"turn"``: turn in place towards the target, the way whose whole sweep is clear;
- ``"blocked"``: neither turn is clear, or the robot faces the target and cannot advance (a
  transient mode that picks the next one);
- ``"align"``: turn in place to the heading nearest the target bearing from which the robot
  can drive straight ahead (the way into a narrow passage or past a shelf corner);
- ``"advance"``: drive ahead from that heading, straight or on a gentle arc away from the floor
  plan, until it is out of the tight spot;
- ``"yield"``: drive the admissible candidate with the most room ahead, away from the others;
- ``"stand"``: wait;
- ``"force"``: after ``force_after`` escapes at one place, turn in place the way that touches
  a dynamic obstacle later, still never into the floor plan.

The controller supplies the geometry (its rollouts, clearance checks and decisions); the escape
holds only its own state and random stream, so that the draw of who yields in a standoff comes
from the seed the navigation policy gives it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from acodwa_env.kinematics import DriveLimits
from baselines.local_controllers.objective import Decision
from baselines.local_controllers.rollouts import Rollouts
from baselines.local_controllers.scan import Scan

#: distance driven straight ahead after an alignment turn before the DWA decides again, m
ADVANCE = 0.6

#: an alignment turn is done when the heading is this close to the aligned one, rad
ALIGNED = 0.02

EscapeMode = Literal["turn", "blocked", "align", "advance", "yield", "stand", "force"]


class EscapeHost(Protocol):
    """What the escape needs from its controller (the DWA): its geometry and its decisions."""

    limits: DriveLimits
    dt: float
    last: Decision | None

    def evaluate(
        self, pose: Sequence[float], v: NDArray[np.float64], w: NDArray[np.float64], scan: Scan
    ) -> Rollouts:
        """Rollouts of candidates against the floor plan and the scan."""
        ...

    def turn_clear(
        self,
        pose: Sequence[float],
        spins: NDArray[np.float64],
        scan: Scan | None,
        *,
        body: bool = False,
        span: float | None = None,
    ) -> NDArray[np.bool_]:
        """Which turns in place are clear over their whole sweep (``span`` rad, or the default)."""
        ...

    def in_place(
        self,
        pose: Sequence[float],
        w: float,
        r: Rollouts,
        n_ok: int,
        weights: dict[str, float],
        recovery: str,
    ) -> Decision:
        """A decision that turns in place at ``w`` (0: stand)."""
        ...

    def dynamic_near(self, pose: Sequence[float], scan: Scan | None, radius: float = 2.0) -> bool:
        """Whether a dynamic point is near."""
        ...

    def yield_set(self, pose: Sequence[float], r: Rollouts, scan: Scan | None) -> NDArray[np.bool_]:
        """The candidates a yielding robot may take."""
        ...

    def most_room(self, r: Rollouts, ok: NDArray[np.bool_], scan: Scan | None) -> int:
        """The candidate with the most room ahead."""
        ...

    def end_stall(self) -> None:
        """Clears the stall timer."""
        ...

    def clear_heading(self, pose: Sequence[float], bearing: float) -> float | None:
        """The heading nearest ``bearing`` reachable by a clear turn with a clear drive ahead."""
        ...

    def advance_command(
        self, pose: Sequence[float], u: float, scan: Scan | None
    ) -> tuple[float, float]:
        """The drive out of a tight spot from the commanded speed ``u`` ((0, 0): none)."""
        ...


class StallEscape:
    """The escape's state: its mode, turn direction, phase time and repeated escapes.

    Args:
        stall_time: seconds of stall before the escape starts; a phase lasts at most twice it.
        turn_done: a turn ends when the target is this close to the heading, rad.
        force_after: escapes within 0.5 m of the first before a forced turn.
        yield_probability: probability that a robot boxed in among dynamic obstacles yields.
    """

    def __init__(
        self,
        *,
        stall_time: float,
        turn_done: float,
        force_after: int,
        yield_probability: float,
    ) -> None:
        self.stall_time, self.turn_done = stall_time, turn_done
        self.force_after, self.yield_probability = force_after, yield_probability
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        """Clears the state for a new episode; ``rng`` draws who yields in a standoff."""
        self.rng = rng
        self.mode: EscapeMode | None = None
        self.turn = 0.0
        self.time = 0.0
        self.count = 0
        self.origin = (math.inf, math.inf)
        self.heading = 0.0  # the "align" target heading
        self.start = (0.0, 0.0)  # where the "advance" began
        self.speed = 0.0  # the "advance" speed commanded last, m/s

    def step(
        self,
        ctrl: EscapeHost,
        pose: Sequence[float],
        w_c: float,
        target: Sequence[float],
        r: Rollouts,
        weights: dict[str, float],
        n_ok: int,
        scan: Scan | None,
    ) -> Decision | None:
        """One step of the stall escape (None when it is over and the DWA decides again).

        Entered after ``stall_time`` of stall. ``"turn"``: rotate in place towards the target,
        the turn rolled out first over the next ``turn_check`` radians in both directions (a
        turn whose footprint sweeps into the floor plan, or into a dynamic obstacle within
        ``dynamic_ttc``, is not taken, and the other direction is tried); the robot keeps
        turning the chosen way until it faces the target within ``turn_done`` (a single step of
        turning would be undone by the heading term at the next decision). When neither turn
        is clear with the floor plan alone around, the robot yields (below); with a dynamic
        point within 2 m a standoff with another robot or a person is likely: it draws (from
        ``rng``) whether it yields (``"yield"``, probability ``yield_probability``: it drives
        the admissible candidate that ends with the most room ahead, away from the obstacles)
        or stands (``"stand"``: it waits). Two robots nose to nose cannot back out (v_min = 0):
        the draw breaks the symmetry that leaves both waiting or both turning. Each phase lasts
        at most ``2·stall_time``. After ``force_after`` escapes within 0.5 m of where the first
        began, the robot turns in place the way that touches a dynamic obstacle later
        (``"force"``), accepting a contact with a robot at turning speed rather than a standoff
        that never ends; a forced turn is still checked against the floor plan over its whole
        sweep, with the body itself (it may use up the inflation, as a robot spawned or pushed
        into a tight spot must to turn at all, and stands when both ways would touch a shelf),
        and ends, as a ``"turn"`` does, when the robot faces the target.
        """
        bearing = math.remainder(
            math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2], 2 * math.pi
        )
        rate = min(ctrl.limits.w_max, abs(w_c) + ctrl.limits.alpha * ctrl.dt)  # turn in place
        if self.mode is None:
            self.mode, self.turn, self.time = "turn", 0.0, 0.0
            if math.hypot(pose[0] - self.origin[0], pose[1] - self.origin[1]) > 0.5:
                self.count, self.origin = 0, (float(pose[0]), float(pose[1]))
            self.count += 1
        self.time += ctrl.dt
        if self.time > 2 * self.stall_time or (
            self.mode in ("turn", "force") and self.turn != 0.0 and abs(bearing) < self.turn_done
        ):
            self.mode = None
            ctrl.end_stall()
            return None
        if self.mode == "turn" and self.turn == 0.0 and abs(bearing) < self.turn_done:
            self.mode = "blocked"  # already facing the target: something is in the way
        if self.mode == "turn":
            sign = self.turn if self.turn != 0.0 else (1.0 if bearing >= 0 else -1.0)
            clear = ctrl.turn_clear(pose, np.array([sign * rate, -sign * rate]), scan)
            if clear.any():
                self.turn = sign if clear[0] else -sign
                left = abs(bearing) if self.turn * bearing >= 0 else 2 * math.pi - abs(bearing)
                w = self.turn * _braked(rate, left, ctrl)
                return ctrl.in_place(pose, w, r, n_ok, weights, "rotate")
            self.mode = "blocked"
        if self.mode == "blocked":
            self.time = ctrl.dt
            aligned = None
            if not ctrl.dynamic_near(pose, scan):  # the floor plan alone blocks
                aligned = ctrl.clear_heading(pose, pose[2] + bearing)
            if aligned is not None:  # a heading to drive out from: turn to it, then drive
                self.mode, self.heading = "align", aligned
                self.turn = 1.0 if math.remainder(aligned - pose[2], 2 * math.pi) >= 0 else -1.0
            elif self.count > self.force_after:
                self.mode, self.turn = "force", 0.0
            elif not ctrl.dynamic_near(pose, scan):  # make room
                self.mode = "yield"
            else:
                self.mode = "yield" if self.rng.random() < self.yield_probability else "stand"
        if self.mode == "align":
            err = math.remainder(self.heading - pose[2], 2 * math.pi)
            # aligned: a 0.6 m drive 0.05 rad off the checked heading ends 3 cm aside, more
            # than a robot beside a shelf face has (the drive was checked at the heading)
            if abs(err) < ALIGNED or (abs(err) < 2 * ALIGNED and abs(w_c) < 0.1):
                self.mode, self.time, self.speed = "advance", ctrl.dt, 0.0
                self.start = (float(pose[0]), float(pose[1]))
            else:
                self.turn = 1.0 if err > 0 else -1.0
                w = self.turn * _braked(rate, abs(err), ctrl)
                # the sweep that is left to the aligned heading (the braked turn stops there)
                if ctrl.turn_clear(pose, np.array([w]), None, body=True, span=abs(err))[0]:
                    return ctrl.in_place(pose, w, r, n_ok, weights, "align")
                self.mode = "yield"
        if self.mode == "advance":
            u, w = ctrl.advance_command(pose, self.speed, scan)
            self.speed = u
            driven = math.hypot(pose[0] - self.start[0], pose[1] - self.start[1])
            if u <= 0.0 or driven >= ADVANCE:
                self.mode = None
                ctrl.end_stall()
                return None
            traj = np.vstack([[pose[0], pose[1]]] * 2)
            ctrl.last = Decision(u, w, traj, len(r), n_ok, weights, {}, "advance")
            return ctrl.last
        if self.mode == "force":  # the last resort: turn the way a dynamic obstacle is hit later
            spins = np.array([rate, -rate])
            room = ctrl.turn_clear(pose, spins, None, body=True)  # never into the floor plan
            if self.turn != 0.0:
                room &= np.sign(spins) == self.turn
            if room.any():
                if self.turn == 0.0:
                    later = np.zeros(2) if scan is None else (
                        ctrl.evaluate(pose, np.zeros(2), spins, scan).t_hit
                    )  # fmt: skip
                    later = np.where(room, later, -np.inf)
                    self.turn = 1.0 if later[0] >= later[1] else -1.0
                return ctrl.in_place(pose, self.turn * rate, r, n_ok, weights, "force")
            self.mode = "stand"  # boxed in by the floor plan: no turn without a contact
        free = ctrl.yield_set(pose, r, scan) if self.mode == "yield" else None
        if free is not None and free.any():
            best = ctrl.most_room(r, free, scan)
            vb, wb = float(r.v[best]), float(r.w[best])
            traj = np.vstack([[r.start[0], r.start[1]], np.stack([r.x[best], r.y[best]], axis=1)])
            margin = float(r.min_clearance[best])
            ctrl.last = Decision(vb, wb, traj, len(r), n_ok, weights, {}, "yield", margin)
            return ctrl.last
        return ctrl.in_place(pose, 0.0, r, n_ok, weights, "wait")


def _braked(rate: float, left: float, ctrl: EscapeHost) -> float:
    """A turn rate that can still stop within ``left`` radians: min(rate, √(2·α·left) − α·Δt).

    At least 0.1 rad/s. A turn at full rate that ends when the robot faces its target overshoots
    by ω²/(2α) (about 1 rad from 2.5 rad/s) and the objective then spins the robot round.
    """
    alpha = ctrl.limits.alpha
    return max(min(rate, math.sqrt(2.0 * alpha * left) - alpha * ctrl.dt), 0.1)
