"""The robot's motion: a kinematic unicycle integrated exactly in Python.

The paper's MDP has three actions of fixed velocity, so wheel dynamics add nothing to
the MDP; integrating (x, y, yaw) in closed form keeps every episode bitwise repeatable
and never calls Bullet's solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2
ACTION_NAMES = ("turn_left", "turn_right", "forward")


def wrap_angle(angle: float) -> float:
    """`angle` wrapped into [-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Unicycle:
    """Fixed (linear, angular) velocities per action, integrated over `dt`."""

    dt: float
    forward_speed: float
    turn_rate: float
    turn_forward_speed: float

    def velocities(self, action: int) -> tuple[float, float]:
        """(v m/s, omega rad/s) of a discrete action; omega > 0 turns left."""
        if action == TURN_LEFT:
            return self.turn_forward_speed, self.turn_rate
        if action == TURN_RIGHT:
            return self.turn_forward_speed, -self.turn_rate
        if action == FORWARD:
            return self.forward_speed, 0.0
        raise ValueError(f"action must be 0, 1 or 2, got {action!r}")

    def step(self, pose: Pose, action: int) -> Pose:
        """The pose after holding `action` for dt (an exact arc when turning)."""
        v, omega = self.velocities(action)
        if omega == 0.0:
            return Pose(pose.x + v * self.dt * math.cos(pose.yaw),
                        pose.y + v * self.dt * math.sin(pose.yaw), pose.yaw)
        yaw = pose.yaw + omega * self.dt
        radius = v / omega
        return Pose(pose.x + radius * (math.sin(yaw) - math.sin(pose.yaw)),
                    pose.y - radius * (math.cos(yaw) - math.cos(pose.yaw)),
                    wrap_angle(yaw))
