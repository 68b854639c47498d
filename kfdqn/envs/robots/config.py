"""Every constant of the robot envs, with its unit and why it has its value.

The paper (section 5.5) fixes the MDP's shape — 90 lidar ranges + (angle, distance) to
the target + the previous action, three actions, reward eq. 35 — but not the numbers.
The values below are ours; each is a keyword argument of the env, so
`gymnasium.make("robot-obstacle", r_collision=-50.0, n_obstacles=4)` changes it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from kfdqn.errors import ConfigError


@dataclass(frozen=True)
class RobotEnvConfig:
    """Geometry, kinematics, sensor, task and reward constants of a robot env."""

    # --- arena -------------------------------------------------------------------
    arena_size: float = 6.0
    """Inner side of the square walled arena, m (walls at +-arena_size/2)."""
    wall_height: float = 0.5
    """Height of the walls and obstacles, m (above the lidar's scan plane)."""

    # --- robot and kinematics --------------------------------------------------------
    robot_model: str = "unicycle"
    """"unicycle" (default): kinematic, integrated exactly, bitwise repeatable and fast.
    "wheeled": a small differential-drive URDF (two motor-driven wheels, two casters)
    moved by Bullet's dynamics at sim_hz; the world is rebuilt at every reset so that
    episodes stay repeatable (~120 steps/s here, ~30x slower than the unicycle)."""
    sim_hz: int = 240
    """Physics rate of the wheeled model, Hz; dt * sim_hz must be a whole number of
    physics steps per env step (48 by default)."""
    robot_radius: float = 0.15
    """Radius of the robot's round body, m (a small differential-drive base)."""
    dt: float = 0.2
    """Control period, s: one env step integrates the action over dt."""
    forward_speed: float = 0.5
    """Linear speed of action 2 (forward), m/s: 0.1 m per step by default."""
    turn_rate: float = 1.3
    """Yaw rate of actions 0 (left, +) and 1 (right, -), rad/s: ~15 deg per step."""
    turn_forward_speed: float = 0.1
    """Linear speed while turning, m/s: a turn is a tight arc (2 cm/step), like a
    differential drive with one wheel slower, so that a turning robot keeps moving."""

    # --- lidar ---------------------------------------------------------------------
    n_rays: int = 90
    """Lidar rays, evenly over 360 deg; ray i points at (i - n_rays/2) * 360/n_rays deg
    from the heading (counter-clockwise positive), so ray n_rays/2 looks straight ahead
    and ray 0 straight back."""
    lidar_range: float = 3.5
    """Maximum range, m; ranges are metres from the robot centre, clipped to it."""
    lidar_height: float = 0.15
    """Height of the scan plane above the floor, m."""
    lidar_noise: float = 0.0
    """Std of Gaussian range noise, m (0 = off); drawn from the env's seeded RNG."""

    # --- task ----------------------------------------------------------------------
    n_obstacles: int = 0
    """Obstacles per episode (0 for robot-goal, 5 for robot-obstacle): boxes and
    upright capsules, laid out from the env's RNG at every reset."""
    n_blocking: int = 2
    """How many of the obstacles stand on the straight start-target segment (within
    0.15 m of it, 30-70 % of the way), so that driving straight at the target hits them;
    the others are placed anywhere."""
    obstacle_min_size: float = 0.15
    """Smallest obstacle half-width / radius, m."""
    obstacle_max_size: float = 0.35
    """Largest obstacle half-width / radius, m."""
    min_start_goal_distance: float = 2.0
    """Start and target are drawn at least this far apart, m."""
    clearance: float = 0.5
    """Free space kept around start and target (beyond obstacle footprints and walls),
    m: CTH plus room to turn on the spot (a turning arc is ~0.15 m across), so no
    episode starts in, or next to, a collision."""
    obstacle_gap: float = 1.0
    """Least free space between two obstacles' footprints and between an obstacle and
    a wall, m: twice CTH plus 0.5 m, so every passage is wide enough to drive through."""
    max_steps: int = 300
    """Step limit; reaching it truncates the episode (truncated=True, not terminated).
    About 4x the steps of the longest straight drive (the 5 m x 5 m start/target area's
    diagonal, 7.1 m, at 0.1 m per step), leaving room for turns and detours."""

    # --- reward (paper eq. 35) ---------------------------------------------------------
    rth: float = 0.3
    """RTH, reach threshold, m: distance to the target below it ends the episode."""
    cth: float = 0.25
    """CTH, collision threshold, m, compared with the nearest lidar range (measured
    from the centre, so it includes robot_radius: 0.15 m body + 0.10 m margin)."""
    r_reach: float = 10.0
    """r_reach: reward on reaching the target (terminates, success)."""
    r_collision: float = -10.0
    """r_collision: reward when the nearest range falls below CTH (terminates)."""
    p_r: float = 1.0
    """p_r: reward per metre of progress towards the target, (d_{t-1} - d_t) * p_r
    (+0.1 for a forward step straight at it)."""
    r_o: float = -0.01
    """r_o: reward added on every other step (a small cost of time).

    Why this scale (returns of ~10, not ~100): KFDQN's hybrid action mixes softmax(Q)
    with the knowledge's probabilities, so Q's scale sets how much an early, untrained
    Q-network overrides the rules. Measured with the trainer
    (`kfdqn.training.run.train`, robot-goal's default KFDQN config, rules/goal.kfr,
    seeds 0 and 1, 120 episodes): successes in episodes 40-119 were 71 and 70 of 80 at
    this scale, 48 and 42 of 80 with every reward constant x10."""

    # --- rendering -----------------------------------------------------------------
    render_width: int = 320
    """rgb_array frame width, px."""
    render_height: int = 320
    """rgb_array frame height, px."""

    def __post_init__(self) -> None:
        positive = ("arena_size", "wall_height", "robot_radius", "dt", "forward_speed",
                    "turn_rate", "lidar_range", "lidar_height", "rth", "cth",
                    "obstacle_min_size", "obstacle_max_size")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"robot env: {name} must be > 0, got {getattr(self, name)}")
        if self.n_rays < 1 or self.max_steps < 1 or self.n_obstacles < 0 or self.n_blocking < 0:
            raise ConfigError("robot env: n_rays and max_steps must be >= 1, "
                              "n_obstacles, n_blocking >= 0")
        if self.obstacle_min_size > self.obstacle_max_size:
            raise ConfigError("robot env: obstacle_min_size must be <= obstacle_max_size")
        if self.cth <= self.robot_radius:
            raise ConfigError(
                f"robot env: cth ({self.cth}) must exceed robot_radius ({self.robot_radius})",
                hint="lidar ranges are measured from the robot centre")
        if self.turn_forward_speed < 0 or self.lidar_noise < 0:
            raise ConfigError("robot env: turn_forward_speed and lidar_noise must be >= 0")
        if self.robot_model not in ("unicycle", "wheeled"):
            raise ConfigError(f"robot env: robot_model must be 'unicycle' or 'wheeled', "
                              f"got {self.robot_model!r}")
        substeps = self.dt * self.sim_hz
        if self.robot_model == "wheeled" and (
                self.sim_hz < 1 or abs(substeps - round(substeps)) > 1e-9 or substeps < 1):
            raise ConfigError(f"robot env: dt * sim_hz must be a whole number of physics "
                              f"steps, got {self.dt} * {self.sim_hz} = {substeps}")
        if self.lidar_height >= self.wall_height:
            raise ConfigError("robot env: lidar_height must be below wall_height")
        if self.min_start_goal_distance >= self.arena_size * math.sqrt(2) - 2 * self.clearance:
            raise ConfigError("robot env: min_start_goal_distance does not fit the arena")

    @property
    def half(self) -> float:
        """Half the arena side: walls' inner faces at +-half."""
        return self.arena_size / 2

    @property
    def max_distance(self) -> float:
        """The largest possible robot-target distance (the arena diagonal), m."""
        return self.arena_size * math.sqrt(2)

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]
