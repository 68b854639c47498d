"""`make_env` resolves every form of `--env`, and the registry stays PyBullet-free."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium
import pytest

from kfdqn.envs.lookup import close_env_ids, known_env_ids, make_env
from kfdqn.envs.registry import PROJECT_ENVS
from kfdqn.errors import ConfigError, UnknownEnvError


class TinyEnv(gymnasium.Env):
    """A user's own env, reached as `tests.test_envs_lookup:TinyEnv`."""

    observation_space = gymnasium.spaces.Box(-1.0, 1.0, (2,))
    action_space = gymnasium.spaces.Discrete(2)

    def __init__(self, size: int = 2, render_mode: str | None = None) -> None:
        self.size = size
        self.render_mode = render_mode


def make_tiny(size: int = 3) -> gymnasium.Env:
    return TinyEnv(size=size)


def not_an_env() -> int:
    return 3


def test_gymnasium_id_builds_the_registered_env():
    env = make_env("CartPole-v1")
    assert env.spec.id == "CartPole-v1"
    assert env.action_space.n == 2
    env.close()


def test_project_ids_are_known_and_registered():
    ids = known_env_ids()
    assert ids[: len(PROJECT_ENVS)] == list(PROJECT_ENVS)
    assert "CartPole-v1" in ids
    for env_id in PROJECT_ENVS:
        assert env_id in gymnasium.registry


def test_module_class_and_function_forms_take_kwargs():
    env = make_env(f"{__name__}:TinyEnv", size=5, render_mode="rgb_array")
    assert isinstance(env, TinyEnv) and env.size == 5 and env.render_mode == "rgb_array"
    assert make_env(f"{__name__}:make_tiny", size=7).size == 7


def test_gymnasium_module_colon_id_form():
    env = make_env("kfdqn.envs:robot-goal")
    assert env.observation_space.shape == (93,)
    env.close()


@pytest.mark.parametrize(
    ("bad", "expected_in_hint"),
    [("cartpole-v1", "CartPole-v1"), ("CartPol-v1", "CartPole-v1"), ("robot-gaol", "robot-goal"),
     ("robot_obstacle", "robot-obstacle")],
)
def test_misspelt_ids_suggest_the_close_name(bad, expected_in_hint):
    with pytest.raises(UnknownEnvError) as caught:
        make_env(bad)
    assert expected_in_hint in caught.value.hint
    assert bad in caught.value.message


def test_unknown_forms_raise_unknown_env_error():
    with pytest.raises(UnknownEnvError):
        make_env("zzzz-nothing-like-it")
    with pytest.raises(UnknownEnvError, match="cannot import"):
        make_env("no_such_module_xyz:Env")
    with pytest.raises(UnknownEnvError) as caught:
        make_env(f"{__name__}:TinyEnvv")
    assert "TinyEnv" in caught.value.hint
    with pytest.raises(UnknownEnvError, match="not a gymnasium.Env"):
        make_env(f"{__name__}:not_an_env")


def test_wrong_constructor_arguments_are_a_config_error():
    with pytest.raises(ConfigError):
        make_env(f"{__name__}:TinyEnv", colour="red")
    with pytest.raises(ConfigError):
        make_env("robot-goal", no_such_option=1)


def test_close_names_are_case_insensitive():
    assert close_env_ids("ROBOT-GOAL")[0] == "robot-goal"


def test_importing_registry_and_lookup_does_not_import_pybullet():
    code = textwrap.dedent(
        """
        import sys
        import kfdqn.envs.registry, kfdqn.envs.lookup
        from kfdqn.envs.lookup import known_env_ids
        known_env_ids()
        import gymnasium
        assert "robot-obstacle" in gymnasium.registry
        print("pybullet" in sys.modules)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_envs_command_lists_the_project_envs(capsys):
    import json

    from kfdqn.cli.app import main

    assert main(["envs", "--json", "--gymnasium"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert [e["id"] for e in payload["project"]] == list(PROJECT_ENVS)
    assert payload["project"][0]["actions"] == ["turn_left", "turn_right", "forward"]
    assert "CartPole-v1" in payload["gymnasium"]
    assert main(["envs"]) == 0
    text = capsys.readouterr().out
    assert "robot-goal" in text and "robot-obstacle" in text and "CartPole-v1" not in text
