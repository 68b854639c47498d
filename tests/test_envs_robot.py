"""The robot envs: Gymnasium API, determinism, eq. 35 outcomes, lidar, rendering."""

from __future__ import annotations

import hashlib
import math

import gymnasium
import numpy as np
import pybullet
import pytest
from gymnasium.utils.env_checker import check_env

import kfdqn.envs  # noqa: F401  (registers robot-goal / robot-obstacle)
from kfdqn.envs.lookup import make_env
from kfdqn.envs.robots.lidar import ray_angles
from kfdqn.errors import ConfigError

EMPTY = {"obstacles": []}


@pytest.fixture
def goal_env():
    env = gymnasium.make("robot-goal")
    yield env
    env.close()


@pytest.mark.parametrize("env_id", ["robot-goal", "robot-obstacle"])
def test_gymnasium_env_checker_passes(env_id):
    env = gymnasium.make(env_id)
    # Render modes are checked below (human needs a display, which CI lacks).
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (93,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space == gymnasium.spaces.Discrete(3)
    env.close()


def _episode_digest(env, seed: int, steps: int = 60) -> str:
    """Hash of every observation, reward and flag of an episode driven by actions that
    depend only on `seed`."""
    actions = np.random.default_rng(seed).integers(0, 3, size=steps)
    digest = hashlib.sha256()
    obs, info = env.reset(seed=seed)
    digest.update(obs.tobytes())
    digest.update(repr(info["obstacles"]).encode())
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(int(action))
        digest.update(obs.tobytes())
        digest.update(np.float64(reward).tobytes())
        if terminated or truncated:
            break
    return digest.hexdigest()


@pytest.mark.parametrize("env_id", ["robot-goal", "robot-obstacle"])
def test_same_seed_same_episode_after_other_episodes_and_in_a_fresh_env(env_id):
    env = gymnasium.make(env_id)
    first = _episode_digest(env, seed=7)
    for other in (8, 9, 123):
        _episode_digest(env, seed=other)
    again = _episode_digest(env, seed=7)
    fresh = gymnasium.make(env_id)
    in_fresh = _episode_digest(fresh, seed=7)
    assert first == again == in_fresh
    assert _episode_digest(env, seed=8) != first
    env.close()
    fresh.close()


def test_noisy_lidar_is_still_determined_by_the_seed():
    a = gymnasium.make("robot-obstacle", lidar_noise=0.02)
    b = gymnasium.make("robot-obstacle", lidar_noise=0.02)
    assert _episode_digest(a, 3) == _episode_digest(b, 3)
    assert _episode_digest(a, 3) != _episode_digest(gymnasium.make("robot-obstacle"), 3)


def test_reset_seed_fixes_the_layout_and_obeys_its_constraints():
    env = gymnasium.make("robot-obstacle")
    cfg = env.unwrapped.cfg
    for seed in range(40):
        _, info = env.reset(seed=seed)
        start, goal = np.array(info["position"][:2]), np.array(info["goal"])
        assert np.linalg.norm(goal - start) >= cfg.min_start_goal_distance
        assert np.all(np.abs(start) <= cfg.half - cfg.clearance)
        assert np.all(np.abs(goal) <= cfg.half - cfg.clearance)
        assert 1 <= len(info["obstacles"]) <= cfg.n_obstacles
        for o in info["obstacles"]:
            footprint = o["size"] * math.sqrt(2) if o["kind"] == "box" else o["size"]
            for point in (start, goal):
                assert np.hypot(o["x"] - point[0], o["y"] - point[1]) >= footprint + cfg.clearance
    _, again = env.reset(seed=5)
    _, first = gymnasium.make("robot-obstacle").reset(seed=5)
    assert again["obstacles"] == first["obstacles"] and again["goal"] == first["goal"]
    env.close()


def test_observation_layout(goal_env):
    obs, info = goal_env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (0.0, 2.0)})
    assert obs[90] == pytest.approx(math.pi / 2)  # target to the left: positive
    assert obs[91] == pytest.approx(2.0)
    assert obs[92] == 2  # "previous action" right after a reset: forward
    obs, *_ = goal_env.step(1)
    assert obs[92] == 1
    assert obs[90] > math.pi / 2  # turned right, so the target moved further left
    obs, _ = goal_env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (0.0, -2.0)})
    assert obs[90] == pytest.approx(-math.pi / 2)  # to the right: negative
    obs, _ = goal_env.reset(seed=0, options={"start": (1.0, 0.0, math.pi), "goal": (2.5, 0.0)})
    assert abs(obs[90]) == pytest.approx(math.pi)  # straight behind


def test_lidar_ranges_in_the_empty_arena_match_the_walls_exactly(goal_env):
    obs, _ = goal_env.reset(seed=0, options={"start": (0.5, -1.0, 0.3), "goal": (2.0, 2.0)})
    x, y, yaw = 0.5, -1.0, 0.3
    expected = []
    for angle in ray_angles(90) + yaw:
        c, s = math.cos(angle), math.sin(angle)
        hits = [(3.0 - x) / c if c > 1e-12 else math.inf, (-3.0 - x) / c if c < -1e-12
                else math.inf, (3.0 - y) / s if s > 1e-12 else math.inf,
                (-3.0 - y) / s if s < -1e-12 else math.inf]
        expected.append(min(min(hits), 3.5))
    np.testing.assert_allclose(obs[:90], expected, atol=1e-5)
    # The robot never sees its own body: nothing is nearer than the walls.
    assert obs[:90].min() > 1.5


def test_lidar_sees_a_box_and_a_capsule_where_they_stand(goal_env):
    ahead = 45  # ray 45 looks straight ahead
    left20 = 50  # ray 50 looks 20 degrees left
    direction = (math.cos(math.radians(20)), math.sin(math.radians(20)))
    obstacles = [{"kind": "box", "x": 1.0, "y": 0.0, "size": 0.25},
                 {"kind": "capsule", "x": 1.5 * direction[0], "y": 1.5 * direction[1],
                  "size": 0.2}]
    obs, _ = goal_env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (-2.0, 2.0),
                                              "obstacles": obstacles})
    assert obs[ahead] == pytest.approx(0.75, abs=1e-4)
    # Bullet's ray-vs-capsule is a convex cast with a small tolerance (~2 cm).
    assert obs[left20] == pytest.approx(1.3, abs=0.03)
    assert np.all(obs[:90] <= 3.5) and np.all(obs[:90] >= 0.0)


def test_reaching_the_target_terminates_with_r_reach_and_the_trajectory(goal_env):
    goal_env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (0.55, 0.0)})
    cfg = goal_env.unwrapped.cfg
    _, reward, terminated, truncated, info = goal_env.step(2)
    assert not terminated and not truncated
    assert reward == pytest.approx(0.1 * cfg.p_r + cfg.r_o)  # eq. 35 shaping: 0.1 m closer
    goal_env.step(2)
    _, reward, terminated, truncated, info = goal_env.step(2)  # d = 0.25 < RTH 0.3
    assert terminated and not truncated
    assert reward == cfg.r_reach
    assert info["success"] is True and info["is_success"] is True and not info["collision"]
    assert info["distance"] == pytest.approx(0.25)
    assert info["trajectory"].shape == (4, 3)
    np.testing.assert_allclose(info["trajectory"][:, 0], [0.0, 0.1, 0.2, 0.3])
    assert info["position"] == pytest.approx((0.3, 0.0, 0.0))
    assert info["goal"] == (0.55, 0.0)


def test_a_range_under_cth_is_a_collision_with_r_collision(goal_env):
    goal_env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (-2.0, 2.0),
                                     "obstacles": [{"kind": "box", "x": 0.6, "y": 0.0,
                                                    "size": 0.2}]})
    _, reward, terminated, _, info = goal_env.step(2)  # nearest range 0.3
    assert not terminated
    _, reward, terminated, truncated, info = goal_env.step(2)  # 0.2 < CTH 0.25
    assert terminated and not truncated
    assert reward == goal_env.unwrapped.cfg.r_collision
    assert info["collision"] is True and info["success"] is False
    assert len(info["trajectory"]) == 3


def test_the_step_limit_truncates_and_hands_over_the_trajectory():
    env = gymnasium.make("robot-goal", max_steps=5)
    env.reset(seed=1, options={"start": (0.0, 0.0, 0.0), "goal": (2.0, 2.0)})
    for _ in range(4):
        _, _, terminated, truncated, info = env.step(0)
        assert not terminated and not truncated and "trajectory" not in info
    _, _, terminated, truncated, info = env.step(0)
    assert truncated and not terminated
    assert info["trajectory"].shape == (6, 3)
    env.close()


def test_constants_are_settable_through_gymnasium_make():
    env = gymnasium.make("robot-goal", r_reach=7.0, rth=0.5, forward_speed=1.0, dt=0.1)
    env.reset(seed=0, options={"start": (0.0, 0.0, 0.0), "goal": (0.65, 0.0)})
    _, reward, terminated, *_ = env.step(2)  # 0.1 m per step -> 0.55: not yet
    assert not terminated
    _, reward, terminated, *_ = env.step(2)  # 0.45 < 0.5
    assert terminated and reward == 7.0
    env.close()
    with pytest.raises(ConfigError):
        gymnasium.make("robot-goal", cth=0.1)  # below the robot radius
    with pytest.raises(ConfigError):
        make_env("robot-goal", no_such_constant=1)


def test_reset_options_are_checked(goal_env):
    with pytest.raises(ConfigError):
        goal_env.reset(options={"start": (5.0, 0.0, 0.0)})
    with pytest.raises(ConfigError):
        goal_env.reset(options={"goals": (1.0, 1.0)})
    with pytest.raises(ConfigError):
        goal_env.reset(options={"obstacles": [{"kind": "cone", "x": 0, "y": 0, "size": 1}]})


def test_rgb_array_frames_and_close_disconnects():
    env = gymnasium.make("robot-obstacle", render_mode="rgb_array")
    env.reset(seed=2)
    env.step(2)
    frame = env.render()
    assert frame.shape == (320, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image: walls, floor, bodies
    client = env.unwrapped.sim.client
    env.close()
    assert not pybullet.isConnected(client)
    env.close()  # closing twice is fine


def test_headless_env_connects_direct_and_human_without_display_is_a_clear_error(monkeypatch):
    env = gymnasium.make("robot-goal")
    info = pybullet.getConnectionInfo(env.unwrapped.sim.client)
    assert info["connectionMethod"] == pybullet.DIRECT
    env.close()
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ConfigError, match="display"):
        make_env("robot-goal", render_mode="human")


def test_wheeled_model_is_repeatable_and_drives_like_the_unicycle():
    wheeled = gymnasium.make("robot-obstacle", robot_model="wheeled")
    check_env(wheeled.unwrapped, skip_render_check=True)
    first = _episode_digest(wheeled, seed=4, steps=25)
    _episode_digest(wheeled, seed=5, steps=25)
    fresh = gymnasium.make("robot-obstacle", robot_model="wheeled")
    assert _episode_digest(wheeled, seed=4, steps=25) == first == _episode_digest(
        fresh, seed=4, steps=25)
    fresh.close()
    # The same actions move the URDF robot (motors, friction, inertia) about where the
    # kinematic model goes, but not exactly there.
    kinematic = gymnasium.make("robot-goal")
    empty = {"start": (0.0, 0.0, 0.0), "goal": (2.5, 0.0), "obstacles": []}
    wheeled.reset(seed=0, options=empty)
    kinematic.reset(seed=0, options=empty)
    for action in [2] * 10 + [0] * 6 + [1] * 6:
        *_, wheeled_info = wheeled.step(action)
        *_, kinematic_info = kinematic.step(action)
    gap = np.subtract(wheeled_info["position"][:2], kinematic_info["position"][:2])
    assert 0.0 < np.hypot(*gap) < 0.05
    assert abs(wheeled_info["position"][2] - kinematic_info["position"][2]) < 0.05
    wheeled.close()
    kinematic.close()


def test_wheeled_model_needs_whole_physics_steps():
    with pytest.raises(ConfigError, match="whole number"):
        gymnasium.make("robot-goal", robot_model="wheeled", dt=0.2, sim_hz=241)
    with pytest.raises(ConfigError, match="robot_model"):
        gymnasium.make("robot-goal", robot_model="tracked")
