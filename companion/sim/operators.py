"""Scripted operators for the simulation; they publish teleop over Zenoh like a ground station.

``constant`` (experiment A) commands one NED velocity. ``adversarial`` (experiment B) knows
the scene and the true pose and tries its best to crash: it steers at the nearest obstacle
surface, then straight down into the ground, then straight up into the ceiling, switching
every ``switch_s``, always at ``speed_m_s``. ``path`` follows a planned path
(``path_follower.py``, the benchmark of getting in the way).
"""

from __future__ import annotations

import numpy as np

from ..teleop.message import TeleopMessage
from .path_follower import PathFollower
from .scenario import OperatorSpec
from .scene import Scene

ADVERSARIAL_PHASES = ("nearest", "ground", "nearest", "ceiling")
GOAL_HOLD_S = 1.0  # a path's run ends this long after its goal is reached


class ScriptedOperator:
    def __init__(self, spec: OperatorSpec, scene: Scene) -> None:
        self.spec = spec
        self.scene = scene
        self.phase = ""
        self.path = (
            PathFollower(np.array(spec.path_ned_m), spec.speed_m_s) if spec.type == "path" else None
        )

    @property
    def finished_s(self) -> float | None:
        """When a path operator reached its goal (None: not yet, or no path)."""
        return None if self.path is None else self.path.reached_s

    def path_report(self) -> dict | None:
        """A path operator's figures for the run's summary: the path, its planned time, and
        when (whether) the goal was reached; ``time_share`` is planned over flown time."""
        if self.path is None:
            return None
        reached = self.path.reached_s
        return {
            "length_m": self.path.length_m,
            "clearance_m": self.spec.path_clearance_m,
            "speed_m_s": self.spec.speed_m_s,
            "planned_time_s": self.path.planned_time_s,
            "reached_goal": reached is not None,
            "time_to_goal_s": reached,
            "time_share": None if reached is None else self.path.planned_time_s / reached,
        }

    def command(self, t_s: float, position_ned: np.ndarray) -> TeleopMessage | None:
        """The command at ``t_s`` seconds since the operator started (None: send nothing)."""
        spec = self.spec
        if spec.type == "none":
            return None
        if spec.type == "constant":
            self.phase = "constant"
            return TeleopMessage(tuple(spec.velocity_ned_m_s), 0.0, "ned")
        if self.path is not None:
            v = self.path.command(t_s, position_ned)
            self.phase = "path" if self.path.reached_s is None else "at the goal"
            return TeleopMessage((float(v[0]), float(v[1]), float(v[2])), 0.0, "ned")
        self.phase = ADVERSARIAL_PHASES[int(t_s // spec.switch_s) % len(ADVERSARIAL_PHASES)]
        if self.phase == "ground":
            direction = np.array([0.0, 0.0, 1.0])
        elif self.phase == "ceiling":
            direction = np.array([0.0, 0.0, -1.0])
        else:
            direction = self.nearest_horizontal_direction(position_ned)
        v = direction * spec.speed_m_s
        return TeleopMessage((float(v[0]), float(v[1]), float(v[2])), 0.0, "ned")

    def nearest_horizontal_direction(self, position_ned: np.ndarray) -> np.ndarray:
        """Towards the nearest surface seen by a horizontal ring of rays (the ground and a
        ceiling have their own phases)."""
        angles = np.linspace(0.0, 2 * np.pi, RING_RAYS, endpoint=False)
        dirs = np.column_stack((np.cos(angles), np.sin(angles), np.zeros(RING_RAYS)))
        t = self.scene.cast(np.broadcast_to(position_ned, dirs.shape), dirs)
        if not np.isfinite(t).any():
            return np.array([1.0, 0.0, 0.0])
        return dirs[int(np.argmin(t))]


RING_RAYS = 72
