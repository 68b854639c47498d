"""A planar 360-degree lidar cast with one `rayTestBatch` per scan."""

from __future__ import annotations

import math

import numpy as np
import pybullet

# Bullet puts bodies of mass 0 (walls, obstacles) in the static filter group (2): rays
# with this mask never hit the robot's own (dynamic) body.
_STATIC_ONLY = 2


def ray_angles(n_rays: int) -> np.ndarray:
    """Body-frame angle of each ray, rad: ray i at (i - n_rays//2) * 2pi/n_rays, so
    ray n_rays//2 points straight ahead, lower indices sweep the right side, higher the
    left, and ray 0 points (about) straight back."""
    return (np.arange(n_rays) - n_rays // 2) * (2.0 * math.pi / n_rays)


class Lidar:
    """Ranges in metres from the robot centre, clipped to `max_range`."""

    def __init__(self, client: int, n_rays: int, max_range: float, height: float) -> None:
        self.client = client
        self.n_rays = n_rays
        self.max_range = max_range
        self.height = height
        angles = ray_angles(n_rays)
        self._cos_R = np.cos(angles)
        self._sin_R = np.sin(angles)
        self._from_R3 = np.zeros((n_rays, 3))
        self._to_R3 = np.zeros((n_rays, 3))
        self._from_R3[:, 2] = height
        self._to_R3[:, 2] = height

    def scan(self, x: float, y: float, yaw: float) -> np.ndarray:
        """float64 (n_rays,) ranges for a robot at (x, y) heading `yaw`."""
        c, s = math.cos(yaw), math.sin(yaw)
        # World direction of each ray: the body-frame table rotated by yaw.
        dir_x = c * self._cos_R - s * self._sin_R
        dir_y = s * self._cos_R + c * self._sin_R
        self._from_R3[:, 0] = x
        self._from_R3[:, 1] = y
        self._to_R3[:, 0] = x + self.max_range * dir_x
        self._to_R3[:, 1] = y + self.max_range * dir_y
        hits = pybullet.rayTestBatch(self._from_R3, self._to_R3,
                                     collisionFilterMask=_STATIC_ONLY,
                                     physicsClientId=self.client)
        fraction_R = np.fromiter((hit[2] for hit in hits), dtype=np.float64,
                                 count=self.n_rays)
        return fraction_R * self.max_range
