"""The task: where the robot starts, where the target is, where obstacles stand, and
what each step is worth (paper eq. 35). Pure Python + numpy; no PyBullet here.

Every random number comes from the `np.random.Generator` passed in (the env's
`self.np_random`), so a layout is a pure function of the reset seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kfdqn.envs.robots.config import RobotEnvConfig
from kfdqn.envs.robots.robot import Pose

BOX, CAPSULE = "box", "capsule"
_ATTEMPTS = 128  # rejection-sampling candidates per item; bounded, so seed-determined


@dataclass(frozen=True)
class Obstacle:
    """A square box (size = half-width, turned by yaw) or an upright capsule
    (size = radius) standing at (x, y)."""

    kind: str
    x: float
    y: float
    size: float
    yaw: float = 0.0
    pool_index: int | None = None
    """Which pre-built body of its kind shows it (None: built for this layout)."""

    @property
    def footprint(self) -> float:
        """Radius of the circle that covers the obstacle in the floor plane, m."""
        return self.size * math.sqrt(2) if self.kind == BOX else self.size

    def as_dict(self) -> dict:
        return {"kind": self.kind, "x": self.x, "y": self.y, "size": self.size,
                "yaw": self.yaw}


@dataclass(frozen=True)
class Layout:
    start: Pose
    goal: tuple[float, float]
    obstacles: tuple[Obstacle, ...]


def _uniform_point(rng: np.random.Generator, limit: float) -> tuple[float, float]:
    x, y = rng.uniform(-limit, limit, size=2)
    return float(x), float(y)


def sample_layout(rng: np.random.Generator, cfg: RobotEnvConfig, pool: list[tuple[str, float]],
                  start: Pose | None = None, goal: tuple[float, float] | None = None,
                  obstacles: tuple[Obstacle, ...] | None = None) -> Layout:
    """A layout with whatever is not given drawn from `rng`.

    - start and target: uniform inside the walls, `clearance` from them, at least
      `min_start_goal_distance` apart; the start heading is uniform.
    - obstacles: `cfg.n_obstacles` bodies picked at random from `pool` (kind, size);
      the first `cfg.n_blocking` stand on the straight start-target segment (so the
      direct drive hits them), the rest anywhere. Each keeps `clearance` from start and
      target, and `obstacle_gap` to walls and to the other obstacles, so there is always
      a passage. One that finds no spot in a bounded number of tries is left
      out (the layout is still a pure function of the RNG's state).
    """
    limit = cfg.half - cfg.clearance
    if start is None:
        x, y = _uniform_point(rng, limit)
        start = Pose(x, y, float(rng.uniform(-math.pi, math.pi)))
    if goal is None:
        goal = _uniform_point(rng, limit)
        for _ in range(_ATTEMPTS):
            if math.hypot(goal[0] - start.x, goal[1] - start.y) >= cfg.min_start_goal_distance:
                break
            goal = _uniform_point(rng, limit)
    if obstacles is None:
        obstacles = _sample_obstacles(rng, cfg, pool, start, goal)
    return Layout(start, (float(goal[0]), float(goal[1])), tuple(obstacles))


def _sample_obstacles(rng, cfg: RobotEnvConfig, pool: list[tuple[str, float]], start: Pose,
                      goal: tuple[float, float]) -> list[Obstacle]:
    if cfg.n_obstacles == 0 or not pool:
        return []
    gap = cfg.obstacle_gap
    picks = rng.permutation(len(pool))[: cfg.n_obstacles]
    chosen: list[Obstacle] = []
    sx, sy, (gx, gy) = start.x, start.y, goal
    length = max(math.hypot(gx - sx, gy - sy), 1e-9)
    nx, ny = -(gy - sy) / length, (gx - sx) / length  # unit normal of the segment
    for slot, pick in enumerate(picks):
        kind, size = pool[int(pick)]
        # pool is listed kind by kind; the index within its kind names the body.
        index = [i for i, (k, _) in enumerate(pool) if k == kind].index(int(pick))
        footprint = size * math.sqrt(2) if kind == BOX else size
        inner = cfg.half - gap - footprint
        # All candidate spots in one draw, checked at once: the first valid one wins.
        if slot < cfg.n_blocking:
            along = rng.uniform(0.3, 0.7, _ATTEMPTS)
            side = rng.uniform(-0.15, 0.15, _ATTEMPTS)
            x_C = sx + along * (gx - sx) + side * nx
            y_C = sy + along * (gy - sy) + side * ny
        else:
            x_C = rng.uniform(-inner, inner, _ATTEMPTS) if inner > 0 else np.zeros(_ATTEMPTS)
            y_C = rng.uniform(-inner, inner, _ATTEMPTS) if inner > 0 else np.zeros(_ATTEMPTS)
        yaw_C = rng.uniform(-math.pi / 2, math.pi / 2, _ATTEMPTS)
        if inner <= 0:
            continue
        ok_C = (np.abs(x_C) <= inner) & (np.abs(y_C) <= inner)
        ok_C &= np.hypot(x_C - sx, y_C - sy) >= footprint + cfg.clearance
        ok_C &= np.hypot(x_C - gx, y_C - gy) >= footprint + cfg.clearance
        for other in chosen:
            ok_C &= np.hypot(x_C - other.x, y_C - other.y) >= other.footprint + footprint + gap
        valid = np.flatnonzero(ok_C)
        if valid.size == 0:
            continue
        c = int(valid[0])
        yaw = float(yaw_C[c]) if kind == BOX else 0.0
        chosen.append(Obstacle(kind, float(x_C[c]), float(y_C[c]), size, yaw, index))
    return chosen


@dataclass(frozen=True)
class StepOutcome:
    reward: float
    terminated: bool
    success: bool
    collision: bool


def outcome(cfg: RobotEnvConfig, d_prev: float, d: float, min_range: float) -> StepOutcome:
    """Paper eq. 35: r_reach if d < RTH (success), else r_collision if the nearest lidar
    range < CTH, else (d_prev - d) * p_r + r_o. Reaching wins a tie with collision."""
    if d < cfg.rth:
        return StepOutcome(cfg.r_reach, True, True, False)
    if min_range < cfg.cth:
        return StepOutcome(cfg.r_collision, True, False, True)
    return StepOutcome((d_prev - d) * cfg.p_r + cfg.r_o, False, False, False)
