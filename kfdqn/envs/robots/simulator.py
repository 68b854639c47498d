"""The PyBullet world of a robot env: one client, walls, an obstacle pool, the robot's
body, and a top-down camera. It never calls `stepSimulation`: the robot is moved
kinematically (see robot.py), so no solver state can leak between episodes.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet

from kfdqn.envs.robots.task import BOX, CAPSULE, Obstacle

_PARK_DISTANCE = 1000.0  # unused pool bodies wait here, far outside any lidar range
_COLOURS = {
    "wall": (0.55, 0.55, 0.6, 1.0),
    BOX: (0.62, 0.42, 0.25, 1.0),
    CAPSULE: (0.25, 0.45, 0.75, 1.0),
    "robot": (0.95, 0.55, 0.1, 1.0),
    "goal": (0.1, 0.8, 0.2, 1.0),
}


def pool_sizes(n: int, smallest: float, largest: float) -> list[float]:
    """Sizes (half-width / radius) of the n pre-built obstacles of each kind: evenly
    spread, so that picking bodies from the pool at random varies the sizes."""
    if n == 1:
        return [(smallest + largest) / 2]
    return [float(s) for s in np.linspace(smallest, largest, n)]


class Simulator:
    """Owns one PyBullet client; every call passes its `physicsClientId`."""

    def __init__(self, *, arena_size: float, wall_height: float, robot_radius: float,
                 n_pool: int, obstacle_sizes: tuple[float, float], gui: bool,
                 visuals: bool, kinematic: bool = True, sim_hz: int = 240) -> None:
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        self.visuals = visuals or gui
        self.arena_size = arena_size
        self.wall_height = wall_height
        self.robot_radius = robot_radius
        self.kinematic = kinematic
        self.sim_hz = sim_hz
        self._pool_sizes = pool_sizes(n_pool, *obstacle_sizes) if n_pool else []
        if gui:
            pybullet.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0,
                                              physicsClientId=self.client)
            pybullet.resetDebugVisualizerCamera(arena_size * 1.2, 0.0, -89.0, [0, 0, 0],
                                                physicsClientId=self.client)
        self.build_world()

    def build_world(self) -> None:
        """(Re)build everything from an empty world. The kinematic robot builds once;
        the wheeled one rebuilds at every reset (`resetSimulation` first), because a
        dynamic body reset in place carries solver and contact state into the next
        episode."""
        self._custom_ids: list[int] = []
        if not self.kinematic:
            p = pybullet
            p.resetSimulation(physicsClientId=self.client)
            p.setPhysicsEngineParameter(fixedTimeStep=1.0 / self.sim_hz,
                                        deterministicOverlappingPairs=1,
                                        physicsClientId=self.client)
            p.setGravity(0.0, 0.0, -9.81, physicsClientId=self.client)
            floor = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=self.client)
            floor_id = p.createMultiBody(0.0, floor, -1, [0, 0, 0],
                                         physicsClientId=self.client)
            if self.visuals:  # Bullet draws a plane as a checkerboard: paint it plain
                p.changeVisualShape(floor_id, -1, rgbaColor=(0.92, 0.92, 0.9, 1.0),
                                    textureUniqueId=-1, physicsClientId=self.client)
        self._build_floor_and_walls()
        self.pool: dict[str, list[tuple[float, int]]] = {
            BOX: [(s, self._make_obstacle_body(BOX, s)) for s in self._pool_sizes],
            CAPSULE: [(s, self._make_obstacle_body(CAPSULE, s)) for s in self._pool_sizes],
        }
        self.robot_id = -1
        if self.kinematic:
            # The robot's body shows its pose (rendering, GUI, user queries). Collisions
            # are judged from the lidar (eq. 35), so the body takes part in no collision
            # test: mass > 0 keeps it out of the static group the lidar's mask selects,
            # and filter group/mask 0 keeps it out of the broadphase (rays start inside
            # it and would otherwise pay a narrowphase test against it, ~40 us a scan).
            self.robot_id = self._make_body(
                pybullet.GEOM_CYLINDER, dict(radius=self.robot_radius, height=0.2),
                mass=1.0, position=(0.0, 0.0, 0.1), colour=_COLOURS["robot"],
                visual_kwargs=dict(radius=self.robot_radius, length=0.2))
            pybullet.setCollisionFilterGroupMask(self.robot_id, -1, 0, 0,
                                                 physicsClientId=self.client)
        self.goal_id = None
        if self.visuals:
            visual = pybullet.createVisualShape(pybullet.GEOM_SPHERE, radius=0.12,
                                                rgbaColor=_COLOURS["goal"],
                                                physicsClientId=self.client)
            self.goal_id = pybullet.createMultiBody(0.0, -1, visual, [0, 0, 0.12],
                                                    physicsClientId=self.client)

    # --- building ------------------------------------------------------------------
    def _make_body(self, geom: int, shape_kwargs: dict, *, mass: float,
                   position: tuple[float, float, float], colour, visual_kwargs=None,
                   orientation=(0.0, 0.0, 0.0, 1.0)) -> int:
        collision = pybullet.createCollisionShape(geom, physicsClientId=self.client,
                                                  **shape_kwargs)
        visual = -1
        if self.visuals:
            visual = pybullet.createVisualShape(geom, rgbaColor=colour,
                                                physicsClientId=self.client,
                                                **(visual_kwargs or shape_kwargs))
        return pybullet.createMultiBody(mass, collision, visual, list(position),
                                        list(orientation), physicsClientId=self.client)

    def _build_floor_and_walls(self) -> None:
        half, thick, h = self.arena_size / 2, 0.1, self.wall_height
        if self.visuals and self.kinematic:  # (the wheeled model's floor plane shows)
            visual = pybullet.createVisualShape(
                pybullet.GEOM_BOX, halfExtents=[half + thick, half + thick, 0.005],
                rgbaColor=(0.92, 0.92, 0.9, 1.0), physicsClientId=self.client)
            pybullet.createMultiBody(0.0, -1, visual, [0, 0, -0.005],
                                     physicsClientId=self.client)
        if self.visuals:
            walls = [((half + thick / 2, 0.0), (thick / 2, half + thick)),
                     ((-half - thick / 2, 0.0), (thick / 2, half + thick)),
                     ((0.0, half + thick / 2), (half + thick, thick / 2)),
                     ((0.0, -half - thick / 2), (half + thick, thick / 2))]
            for (x, y), (hx, hy) in walls:
                visual = pybullet.createVisualShape(
                    pybullet.GEOM_BOX, halfExtents=[hx, hy, h / 2], rgbaColor=_COLOURS["wall"],
                    physicsClientId=self.client)
                pybullet.createMultiBody(0.0, -1, visual, [x, y, h / 2],
                                         physicsClientId=self.client)
        # The walls collide as four inward-facing planes: the arena is convex, so the
        # first plane a ray meets is the wall it sees, and a ray costs ~20 % less than
        # against long boxes (same ranges, checked).
        for normal in ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0)):
            plane = pybullet.createCollisionShape(
                pybullet.GEOM_PLANE, planeNormal=[normal[0], normal[1], 0.0],
                physicsClientId=self.client)
            pybullet.createMultiBody(0.0, plane, -1, [-half * normal[0], -half * normal[1], 0.0],
                                     physicsClientId=self.client)

    def _make_obstacle_body(self, kind: str, size: float) -> int:
        h = self.wall_height
        if kind == BOX:
            return self._make_body(pybullet.GEOM_BOX, dict(halfExtents=[size, size, h / 2]),
                                   mass=0.0, position=(_PARK_DISTANCE, 0.0, h / 2),
                                   colour=_COLOURS[BOX])
        # Upright capsule: Bullet's capsules are cheaper per ray than cylinders; the
        # scan plane crosses its straight part, so it reads as a circle of `size`.
        length = max(h - 2 * size, 0.01)
        return self._make_body(pybullet.GEOM_CAPSULE, dict(radius=size, height=length),
                               mass=0.0, position=(_PARK_DISTANCE, 0.0, size + length / 2),
                               colour=_COLOURS[CAPSULE],
                               visual_kwargs=dict(radius=size, length=length))

    # --- moving ------------------------------------------------------------------------
    def _move(self, body: int, x: float, y: float, z: float, yaw: float = 0.0) -> None:
        pybullet.resetBasePositionAndOrientation(
            body, [x, y, z], pybullet.getQuaternionFromEuler([0.0, 0.0, yaw]),
            physicsClientId=self.client)

    def place_obstacles(self, obstacles: list[Obstacle]) -> None:
        """Put exactly `obstacles` in the arena: pool bodies are moved in place (cheap);
        an obstacle whose size is not in the pool (from reset options) gets its own body,
        removed again at the next layout."""
        for custom in self._custom_ids:
            pybullet.removeBody(custom, physicsClientId=self.client)
        self._custom_ids = []
        for kind, bodies in self.pool.items():
            for i, (_, body) in enumerate(bodies):
                self._move(body, _PARK_DISTANCE + 3.0 * i, _PARK_DISTANCE if kind == BOX
                           else -_PARK_DISTANCE, self.wall_height / 2)
        for obstacle in obstacles:
            pool = self.pool[obstacle.kind]
            if obstacle.pool_index is not None and pool and math.isclose(
                    pool[obstacle.pool_index][0], obstacle.size):
                body = pool[obstacle.pool_index][1]
            else:
                body = self._make_obstacle_body(obstacle.kind, obstacle.size)
                self._custom_ids.append(body)
            z = (self.wall_height / 2 if obstacle.kind == BOX
                 else obstacle.size + max(self.wall_height - 2 * obstacle.size, 0.01) / 2)
            self._move(body, obstacle.x, obstacle.y, z, obstacle.yaw)

    def set_robot(self, x: float, y: float, yaw: float) -> None:
        """Show the kinematic robot at a pose (the wheeled one moves by itself)."""
        if self.kinematic:
            self._move(self.robot_id, x, y, 0.1, yaw)

    def set_goal(self, x: float, y: float) -> None:
        if self.goal_id is not None:
            self._move(self.goal_id, x, y, 0.12)

    # --- rendering -------------------------------------------------------------------
    def render_top_down(self, width: int, height: int) -> np.ndarray:
        """uint8 (height, width, 3) frame from straight above, the arena filling it."""
        eye_height = 10.0
        view = pybullet.computeViewMatrix([0, 0, eye_height], [0, 0, 0], [0, 1, 0],
                                          physicsClientId=self.client)
        half_view = self.arena_size / 2 + 0.3
        fov = math.degrees(2 * math.atan(half_view / (eye_height - self.wall_height)))
        projection = pybullet.computeProjectionMatrixFOV(fov, width / height, 0.1, 20.0,
                                                         physicsClientId=self.client)
        _, _, rgba, _, _ = pybullet.getCameraImage(
            width, height, view, projection, renderer=pybullet.ER_TINY_RENDERER,
            physicsClientId=self.client)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None
