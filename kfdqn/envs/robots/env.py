"""`robot-goal` / `robot-obstacle`: a lidar robot driving to a target (paper section 5.5).

One class serves both ids (`n_obstacles = 0` / 5). Observation, float32 (93,) with the
default 90 rays:

- `obs[0:90]`  lidar ranges, m, 360 deg field of view, ray i at (i - 45) * 4 deg from
  the heading (counter-clockwise positive: 45 straight ahead, 46..89 the left side,
  0..44 the right side and behind), clipped to [0, lidar_range = 3.5 m];
- `obs[90]`    angle to the target, rad, in [-pi, pi], positive when it is to the left;
- `obs[91]`    distance to the target, m, in [0, arena diagonal];
- `obs[92]`    previous action's index (2 = forward right after a reset).

Actions `Discrete(3)`: 0 turn left, 1 turn right, 2 move forward. Reward: paper eq. 35
(see `task.outcome`). Every constant is a keyword argument (see `RobotEnvConfig`).
The env truncates by itself after `max_steps` steps, so the final `info` carries the
episode's trajectory whether it ended by success, collision or time. The robot is a
kinematic unicycle, or with `robot_model="wheeled"` a differential-drive URDF moved by
Bullet's dynamics (see wheeled.py).
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from kfdqn.envs.robots.config import RobotEnvConfig
from kfdqn.envs.robots.lidar import Lidar
from kfdqn.envs.robots.robot import ACTION_NAMES, FORWARD, Pose, Unicycle, wrap_angle
from kfdqn.envs.robots.simulator import Simulator, pool_sizes
from kfdqn.envs.robots.task import BOX, CAPSULE, Layout, Obstacle, outcome, sample_layout
from kfdqn.envs.robots.wheeled import WheeledDrive
from kfdqn.errors import ConfigError

_SETTLE_STEPS = 24  # physics steps after loading the wheeled robot (0.1 s at 240 Hz)


class RobotNavEnv(gymnasium.Env):
    """Kinematic unicycle with a 2-D lidar in a walled PyBullet arena.

    `reset(seed=s)` fixes the start pose, the target and the obstacles. `options` may
    pin any of them: `{"start": (x, y, yaw), "goal": (x, y), "obstacles": [{"kind":
    "box" | "capsule", "x": .., "y": .., "size": .., "yaw": ..}, ...]}` (an empty list
    for none); whatever is not pinned is drawn from the seeded RNG.
    """

    action_names = ACTION_NAMES
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        self.cfg = RobotEnvConfig(**config)
        if render_mode not in (None, "human", "rgb_array"):
            raise ConfigError(f"robot env: unknown render_mode {render_mode!r}",
                              hint="use None, 'human' or 'rgb_array'")
        if render_mode == "human" and sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            # PyBullet's GUI aborts the whole process when there is no display.
            raise ConfigError("robot env: render_mode='human' needs a display (none found)",
                              hint="use render_mode='rgb_array' to get frames headless")
        self.render_mode = render_mode
        self.metadata = {"render_modes": ["human", "rgb_array"],
                         "render_fps": max(1, round(1.0 / self.cfg.dt))}
        cfg = self.cfg
        self._pool = ([(BOX, s) for s in pool_sizes(cfg.n_obstacles, cfg.obstacle_min_size,
                                                     cfg.obstacle_max_size)]
                      + [(CAPSULE, s) for s in pool_sizes(cfg.n_obstacles,
                                                          cfg.obstacle_min_size,
                                                          cfg.obstacle_max_size)]
                      if cfg.n_obstacles else [])
        self.sim = Simulator(arena_size=cfg.arena_size, wall_height=cfg.wall_height,
                             robot_radius=cfg.robot_radius, n_pool=cfg.n_obstacles,
                             obstacle_sizes=(cfg.obstacle_min_size, cfg.obstacle_max_size),
                             gui=render_mode == "human", visuals=render_mode is not None,
                             kinematic=cfg.robot_model == "unicycle", sim_hz=cfg.sim_hz)
        self.lidar = Lidar(self.sim.client, cfg.n_rays, cfg.lidar_range, cfg.lidar_height)
        self.kinematics = Unicycle(cfg.dt, cfg.forward_speed, cfg.turn_rate,
                                   cfg.turn_forward_speed)
        self.drive: WheeledDrive | None = None
        if cfg.robot_model == "wheeled":
            self.drive = WheeledDrive(self.sim.client, cfg.robot_radius, self.kinematics,
                                      cfg.sim_hz)
        n = cfg.n_rays
        low = np.concatenate([np.zeros(n), [-math.pi, 0.0, 0.0]]).astype(np.float32)
        high = np.concatenate([np.full(n, cfg.lidar_range),
                               [math.pi, cfg.max_distance, 2.0]]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(3)
        self.layout: Layout | None = None
        self.pose: Pose | None = None
        self._trajectory: list[tuple[float, float, float]] = []
        self._steps = 0
        self._distance = 0.0
        self._prev_action = FORWARD

    # --- helpers -------------------------------------------------------------------
    def _target_geometry(self, pose: Pose) -> tuple[float, float]:
        gx, gy = self.layout.goal
        dx, dy = gx - pose.x, gy - pose.y
        return wrap_angle(math.atan2(dy, dx) - pose.yaw), math.hypot(dx, dy)

    def _scan(self, pose: Pose) -> np.ndarray:
        ranges_R = self.lidar.scan(pose.x, pose.y, pose.yaw)
        if self.cfg.lidar_noise > 0:
            ranges_R = ranges_R + self.np_random.normal(0.0, self.cfg.lidar_noise,
                                                        ranges_R.shape)
        return np.clip(ranges_R, 0.0, self.cfg.lidar_range)

    def _observation(self, ranges_R: np.ndarray, angle: float, distance: float) -> np.ndarray:
        obs = np.empty(self.cfg.n_rays + 3, dtype=np.float32)
        obs[: self.cfg.n_rays] = ranges_R
        obs[-3] = angle
        obs[-2] = min(distance, self.cfg.max_distance)
        obs[-1] = self._prev_action
        return obs

    def _info(self, success: bool = False, collision: bool = False) -> dict[str, Any]:
        return {"success": success, "is_success": success, "collision": collision,
                "distance": self._distance,
                "position": (self.pose.x, self.pose.y, self.pose.yaw),
                "goal": self.layout.goal, "steps": self._steps}

    @property
    def trajectory(self) -> np.ndarray:
        """float64 (T + 1, 3): (x, y, yaw) from the reset pose to the current one."""
        return np.asarray(self._trajectory, dtype=np.float64)

    def _layout_from_options(self, options: dict[str, Any] | None) -> Layout:
        options = dict(options or {})
        unknown = set(options) - {"start", "goal", "obstacles"}
        if unknown:
            raise ConfigError(f"robot env reset: unknown options {sorted(unknown)}",
                              hint="use start, goal, obstacles")
        start = goal = obstacles = None
        limit = self.cfg.half - self.cfg.robot_radius
        if options.get("start") is not None:
            values = [float(v) for v in options["start"]]
            if len(values) == 2:
                values.append(0.0)
            start = Pose(*values[:3])
            if max(abs(start.x), abs(start.y)) > limit:
                raise ConfigError(f"robot env reset: start {values[:2]} is outside the arena")
        if options.get("goal") is not None:
            gx, gy = (float(v) for v in options["goal"])
            goal = (gx, gy)
            if max(abs(gx), abs(gy)) > limit:
                raise ConfigError(f"robot env reset: goal {goal} is outside the arena")
        if options.get("obstacles") is not None:
            obstacles = tuple(self._pinned_obstacles(options["obstacles"]))
        return sample_layout(self.np_random, self.cfg, self._pool, start, goal, obstacles)

    def _pinned_obstacles(self, specs) -> list[Obstacle]:
        used: set[tuple[str, int]] = set()
        result = []
        for spec in specs:
            item = spec.as_dict() if isinstance(spec, Obstacle) else dict(spec)
            kind = item.get("kind", BOX)
            if kind not in (BOX, CAPSULE):
                raise ConfigError(f"robot env reset: obstacle kind must be box or capsule, "
                                  f"got {kind!r}")
            size = float(item["size"])
            index = None  # reuse a pool body of the same kind and size when one is free
            same_kind = [s for k, s in self._pool if k == kind]
            for i, pool_size in enumerate(same_kind):
                if (kind, i) not in used and math.isclose(pool_size, size):
                    index = i
                    used.add((kind, i))
                    break
            result.append(Obstacle(kind, float(item["x"]), float(item["y"]), size,
                                   float(item.get("yaw", 0.0)), index))
        return result

    # --- Gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.layout = self._layout_from_options(options)
        if self.drive is not None:
            self.sim.build_world()
        self.sim.place_obstacles(list(self.layout.obstacles))
        self.sim.set_goal(*self.layout.goal)
        self.pose = self.layout.start
        self.sim.set_robot(self.pose.x, self.pose.y, self.pose.yaw)
        if self.drive is not None:
            self.drive.build(self.pose)
            self.drive.settle(_SETTLE_STEPS)  # let the wheels and casters take the load
            self.pose = self.drive.pose()
        self._steps = 0
        self._prev_action = FORWARD
        self._trajectory = [(self.pose.x, self.pose.y, self.pose.yaw)]
        angle, self._distance = self._target_geometry(self.pose)
        obs = self._observation(self._scan(self.pose), angle, self._distance)
        info = self._info()
        info["obstacles"] = [o.as_dict() for o in self.layout.obstacles]
        return obs, info

    def step(self, action):
        if self.layout is None:
            raise RuntimeError("call reset() before step()")
        action = int(action)
        if not 0 <= action < 3:
            raise ValueError(f"action must be 0, 1 or 2, got {action}")
        if self.drive is not None:
            self.pose = self.drive.step(action)
        else:
            self.pose = self.kinematics.step(self.pose, action)
        if self.render_mode is not None:
            self.sim.set_robot(self.pose.x, self.pose.y, self.pose.yaw)
        self._trajectory.append((self.pose.x, self.pose.y, self.pose.yaw))
        self._steps += 1
        self._prev_action = action
        ranges_R = self._scan(self.pose)
        angle, distance = self._target_geometry(self.pose)
        result = outcome(self.cfg, self._distance, distance, float(ranges_R.min()))
        self._distance = distance
        obs = self._observation(ranges_R, angle, distance)
        truncated = not result.terminated and self._steps >= self.cfg.max_steps
        info = self._info(result.success, result.collision)
        if result.terminated or truncated:
            info["trajectory"] = self.trajectory
        return obs, float(result.reward), result.terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            if self.pose is not None:
                self.sim.set_robot(self.pose.x, self.pose.y, self.pose.yaw)
            return self.sim.render_top_down(self.cfg.render_width, self.cfg.render_height)
        return None  # "human": the GUI window shows the world live; None: nothing

    def close(self) -> None:
        if getattr(self, "drive", None) is not None:
            self.drive.close()
            self.drive = None
        if getattr(self, "sim", None) is not None:
            self.sim.close()
            self.sim = None
