"""The optional wheeled robot (`robot_model="wheeled"`): a small differential-drive
URDF (two driven wheels, two frictionless casters) driven by wheel velocity motors and
Bullet's dynamics at `sim_hz`, `dt * sim_hz` physics steps per env step.

The URDF is generated from the robot's radius (so CTH keeps meaning "body + margin") and
loaded from a temporary file. Each action sets the wheel speeds that give the same
(v, omega) as the kinematic unicycle; slip, inertia and the motors' force limit make
the real motion differ slightly, which is the point of this backend.
"""

from __future__ import annotations

import math
import os
import tempfile

import pybullet

from kfdqn.envs.robots.robot import Pose, Unicycle

WHEEL_RADIUS = 0.04
WHEEL_WIDTH = 0.02
BASE_HEIGHT = 0.08
CASTER_RADIUS = 0.02
MOTOR_FORCE = 2.0  # N*m per wheel: ample for a 2 kg base at these speeds


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    side = mass * (3 * radius**2 + length**2) / 12
    return side, side, mass * radius**2 / 2


def urdf_text(robot_radius: float) -> str:
    """A differential-drive robot whose round base has `robot_radius`."""
    track = 2 * (robot_radius - WHEEL_WIDTH)  # wheels inside the base's footprint
    ixx, iyy, izz = _cylinder_inertia(2.0, robot_radius, BASE_HEIGHT)
    wxx, wyy, wzz = _cylinder_inertia(0.1, WHEEL_RADIUS, WHEEL_WIDTH)
    base_z = BASE_HEIGHT / 2 + 0.01  # the base's centre above the axle
    caster_x = robot_radius - CASTER_RADIUS - 0.01
    caster_z = -(WHEEL_RADIUS - CASTER_RADIUS)  # caster touches the floor with the wheels

    def wheel(name: str, y: float) -> str:
        return f"""
  <link name="{name}">
    <inertial><mass value="0.1"/><inertia ixx="{wxx}" iyy="{wyy}" izz="{wzz}"
      ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="{WHEEL_RADIUS}"
      length="{WHEEL_WIDTH}"/></geometry><material name="dark"><color
      rgba="0.1 0.1 0.1 1"/></material></visual>
    <collision><origin rpy="1.5708 0 0"/><geometry><cylinder radius="{WHEEL_RADIUS}"
      length="{WHEEL_WIDTH}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="continuous">
    <parent link="base"/><child link="{name}"/>
    <origin xyz="0 {y} 0"/><axis xyz="0 1 0"/>
  </joint>"""

    def caster(name: str, x: float) -> str:
        return f"""
  <link name="{name}">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0"
      ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="{CASTER_RADIUS}"/></geometry></collision>
  </link>
  <joint name="{name}_joint" type="fixed">
    <parent link="base"/><child link="{name}"/><origin xyz="{x} 0 {caster_z}"/>
  </joint>"""

    return f"""<?xml version="1.0"?>
<robot name="kfdqn_diffbot">
  <link name="base">
    <inertial><origin xyz="0 0 {base_z}"/><mass value="2.0"/><inertia ixx="{ixx}"
      iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {base_z}"/><geometry><cylinder radius="{robot_radius}"
      length="{BASE_HEIGHT}"/></geometry><material name="orange"><color
      rgba="0.95 0.55 0.1 1"/></material></visual>
    <collision><origin xyz="0 0 {base_z}"/><geometry><cylinder radius="{robot_radius}"
      length="{BASE_HEIGHT}"/></geometry></collision>
  </link>{wheel("left_wheel", track / 2)}{wheel("right_wheel", -track / 2)}
  {caster("front_caster", caster_x)}{caster("rear_caster", -caster_x)}
</robot>
"""


class WheeledDrive:
    """Loads the URDF into a client and turns discrete actions into wheel speeds."""

    def __init__(self, client: int, robot_radius: float, kinematics: Unicycle,
                 sim_hz: int) -> None:
        self.client = client
        self.kinematics = kinematics
        self.track = 2 * (robot_radius - WHEEL_WIDTH)
        self.sim_hz = sim_hz
        self.substeps = round(kinematics.dt * sim_hz)
        self.body = -1
        self.joints: dict[str, int] = {}
        handle, self._urdf_path = tempfile.mkstemp(suffix=".urdf", prefix="kfdqn_diffbot_")
        with os.fdopen(handle, "w", encoding="utf-8") as out:
            out.write(urdf_text(robot_radius))

    def build(self, pose: Pose) -> int:
        """Load the robot at `pose` (after a resetSimulation); returns its body id."""
        p = pybullet
        self.body = p.loadURDF(self._urdf_path, [pose.x, pose.y, WHEEL_RADIUS],
                               p.getQuaternionFromEuler([0.0, 0.0, pose.yaw]),
                               physicsClientId=self.client)
        self.joints = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=self.client)):
            info = p.getJointInfo(self.body, j, physicsClientId=self.client)
            self.joints[info[1].decode()] = j
            if "caster" in info[12].decode():
                # Casters only carry the base: no friction, so they never steer it.
                p.changeDynamics(self.body, j, lateralFriction=0.0, rollingFriction=0.0,
                                 spinningFriction=0.0, physicsClientId=self.client)
        for wheel in ("left_wheel_joint", "right_wheel_joint"):
            p.changeDynamics(self.body, self.joints[wheel], lateralFriction=1.0,
                             physicsClientId=self.client)
        self._command(0.0, 0.0)
        return self.body

    def _command(self, v: float, omega: float) -> None:
        left = (v - omega * self.track / 2) / WHEEL_RADIUS
        right = (v + omega * self.track / 2) / WHEEL_RADIUS
        pybullet.setJointMotorControlArray(
            self.body, [self.joints["left_wheel_joint"], self.joints["right_wheel_joint"]],
            pybullet.VELOCITY_CONTROL, targetVelocities=[left, right],
            forces=[MOTOR_FORCE, MOTOR_FORCE], physicsClientId=self.client)

    def settle(self, steps: int) -> None:
        for _ in range(steps):
            pybullet.stepSimulation(physicsClientId=self.client)

    def step(self, action: int) -> Pose:
        """Hold `action`'s wheel speeds for dt (dt * sim_hz physics steps)."""
        self._command(*self.kinematics.velocities(action))
        for _ in range(self.substeps):
            pybullet.stepSimulation(physicsClientId=self.client)
        return self.pose()

    def pose(self) -> Pose:
        (x, y, _), quaternion = pybullet.getBasePositionAndOrientation(
            self.body, physicsClientId=self.client)
        yaw = pybullet.getEulerFromQuaternion(quaternion)[2]
        return Pose(float(x), float(y), float(math.atan2(math.sin(yaw), math.cos(yaw))))

    def close(self) -> None:
        if os.path.exists(self._urdf_path):
            os.remove(self._urdf_path)
