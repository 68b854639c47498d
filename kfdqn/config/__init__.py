"""The training configuration: one flat dataclass, a docstring per field (the config
room: below the agents and training, which read it; it imports only kfdqn.errors).

Field names follow Stable-Baselines3 where SB3 has the same idea (`learning_rate`,
`buffer_size`, `learning_starts`, `batch_size`, `target_update_interval`,
`exploration_final_eps`, `net_arch`, `max_grad_norm`); the KFDQN-specific ones follow
the paper (`h1`, `h2`, `m_start`/`m_end`, `guided_episodes` = ep_t). `default_config`
gives the paper's settings per env (docs/algorithm.md) and sensible ones for any other
env with a Discrete action space and a Box observation. `preset` switches KFDQN between
the project's default ("kfdqn": trust that follows the evidence) and the paper's exact
algorithm ("paper"); `PRESETS` lists the keys each sets.

The config is written into each run directory as `config.toml` (flat keys), read back
on `--resume` and by `kfdqn eval`. `merge_config` is the one merge order (defaults →
file → `--set` → flags) of `kfdqn train`, `kfdqn.train` and the bench's runs; the
algorithm names come from `kfdqn.config.algorithms`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from kfdqn.config.algorithms import ALGORITHMS, DEFAULT_ALGORITHM
from kfdqn.errors import ConfigError, UnreadableFileError, UsageError

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ABLATIONS: tuple[str, ...] = ("no-hyas", "no-hyl", "no-update", "no-pretrain")
"""KFDQN ablation switches (the paper's section 5.2.5 / 5.3.4 plus two more)."""

KNOWLEDGE_INITS: tuple[str, ...] = ("rules", "random")

MAX_SEED: int = 2**32 - 1
"""Seeds are 0 … 2³² − 1: torch, NumPy and Gymnasium all take that range (a negative
seed or one of 2⁷⁰ crashed deep inside them)."""

TRUST_MODES: tuple[str, ...] = ("evidence", "fixed")
KNOWLEDGE_BOUNDS: tuple[str, ...] = ("terms", "none")

PRESETS: dict[str, dict[str, Any]] = {
    # The project's KFDQN (docs/algorithm.md, "Earning the knowledge").
    "kfdqn": {"trust": "evidence", "guided_share": 0.1},
    # The paper's algorithm as published: the hybrid acts in every stage-2 episode.
    "paper": {"trust": "fixed", "guided_share": 1.0},
}
"""`--set preset=NAME` sets these keys first; any other key given with it wins."""


@dataclass
class TrainConfig:
    """Everything that decides a training run. Same config + same seed → same numbers."""

    env_id: str = "CartPole-v0"
    """The environment: a Gymnasium id, `module:Class`, or a project env (`robot-goal`)."""

    algo: str = DEFAULT_ALGORITHM
    """A name in `kfdqn.config.algorithms.ALGORITHMS` (kfdqn, dqn, …)."""

    seed: int = 0
    """Seeds network initialisation, replay sampling, exploration and every episode's
    env reset (episode i resets with a seed derived from (seed, i))."""

    episodes: int = 500
    """Number of training episodes."""

    max_episode_steps: int = 0
    """Time limit per episode; 0 keeps the env's own limit (CartPole-v0 and
    MountainCar-v0: 200)."""

    net_arch: list[int] = field(default_factory=lambda: [128])
    """Hidden layer sizes of the Q-network (and of the policy / value networks)."""

    normalize_obs: bool = False
    """Scale the networks' input to [-1, 1] by the observation space's finite bounds
    (the paper feeds raw observations). The knowledge always reads raw observations."""

    learning_rate: float = 2e-3
    """Adam step size of the Q-network (policy network for reinforce/actor-critic)."""

    gamma: float = 0.98
    """Discount factor."""

    buffer_size: int = 10_000
    """Replay buffer capacity (transitions)."""

    learning_starts: int = 500
    """Updates begin once the buffer holds this many transitions (the paper's
    "minimal size")."""

    batch_size: int = 64
    """Transitions per gradient update."""

    train_freq: int = 1
    """Env steps between gradient updates (1: one update per step, as in the paper)."""

    target_update_interval: int = 10
    """Gradient updates between copies ω⁻ ← ω of the target network. The paper does
    not give it; 10 is our choice (the common setting for these hyperparameters)."""

    max_grad_norm: float = 0.0
    """Clip the Q-network gradient norm to this value; 0 disables clipping (paper)."""

    exploration_initial_eps: float = 0.01
    """ε of ε-greedy (DQN baselines, and KFDQN's `no-hyas` stage 2) at the start."""

    exploration_final_eps: float = 0.01
    """ε at the end of the decay; equal to the initial value means a constant ε
    (the paper: 0.01)."""

    exploration_fraction: float = 0.0
    """Fraction of the training episodes over which ε decays linearly."""

    h1: float = 0.1
    """HYAS weight of the knowledge's probabilities (eq. 16)."""

    h2: float = 0.08
    """HYAS weight of softmax(Q) (eq. 16)."""

    hyas_eps: float = 0.01
    """HYAS's `e`: the probability that stage 2 takes the knowledge's action a_f
    instead of the hybrid action (Algorithm 1)."""

    m_start: float = 0.95
    """HYL weight m of max_a' Q_ω⁻(s', a') when stage 2 begins; m follows
    m = m_end + (m_start − m_end)·exp(−i), i = episodes since stage 2 began; n = 1 − m."""

    m_end: float = 0.35
    """The value m decays to (m_start = m_end gives a fixed m)."""

    guided_episodes: int = 50
    """ep_t: episodes of stage 1, where the knowledge acts alone and Q is pretrained by
    cross-entropy on the knowledge's actions (eq. 19). `guided_share` may shorten it."""

    guided_share: float = 0.1
    """The largest share of the training's episodes that stage 1 may take: it lasts
    min(guided_episodes, ⌊guided_share · episodes⌋) episodes (`guided_stage_episodes`).
    Stage 1 learns no values, only imitation, so on a short training a fixed ep_t
    leaves Q few episodes of its own. 0.1 was chosen on validation seeds
    (docs/algorithm.md, "A guided stage in proportion"); 1 is the paper's (ep_t alone,
    `preset = "paper"`). From 500 episodes on, ep_t = 50 is the shorter."""

    knowledge_sync: int = 10
    """Episodes between syncs θ ← θ⁻ of the guiding knowledge from its learning copy.
    The paper does not give it; 10 is our choice."""

    knowledge_learning_rate: float = 2e-3
    """Adam step size of the learning copy θ⁻ (eq. 13)."""

    knowledge_anchor: float = 0.0
    """λ of an L2 pull of θ⁻ towards the rules' own consequents θ₀: the knowledge loss
    (eq. 13) becomes CE + (λ/2)·‖θ⁻ − θ₀‖². 0 is the paper's update. Cross-entropy on
    the buffer's actions alone grows θ without bound and lets the rules drift to the
    behaviour's majority action (the agent's own choices feed back into its guide);
    λ > 0 keeps the learned consequents within reach of what the author wrote. θ₀ is
    always the compiled rules (also with knowledge_init = "random"); learned membership
    parameters are not anchored."""

    knowledge_init: str = "rules"
    """How θ⁻ starts: "rules" (a copy of the compiled rules) or "random" (the paper's
    Algorithm 2: uniform between the smallest and largest rule score)."""

    preset: str = "kfdqn"
    """"kfdqn" (default) or "paper": sets the keys in which the project's algorithm and
    the paper's differ (`trust`, see PRESETS). The paper's reproduction in
    benchmarks/RESULTS.md runs with preset = "paper"."""

    trust: str = "evidence"
    """Who acts in stage 2. "evidence": each episode goes to the rules alone, the
    hybrid (eq. 16) or ε-greedy Q, whichever has the best recent training returns (the
    others get `trust_explore` of the episodes each), and the leader is the deployed
    agent. "fixed": the paper's HYAS, the hybrid with fixed h1/h2 in every episode."""

    trust_window: int = 10
    """Episodes per controller whose mean return is its evidence (trust = "evidence")."""

    trust_span: int = 50
    """Only episodes among the last `trust_span` count as evidence; a controller with
    none there gets the next episode."""

    trust_explore: float = 0.1
    """Probability that an episode goes to a given controller other than the leader."""

    knowledge_bounds: str = "none"
    """"terms": after each knowledge step every learned score is clipped to the range
    of the file's output scores (e.g. [small, large]), so learned rules stay as sharp as
    the author wrote them and cannot outvote Q by growing. "none": unbounded (the
    paper, and our default: on validation seeds the clipped scores tested lower,
    benchmarks/results/knowledge/README.md)."""

    learn_memberships: bool = False
    """Let the knowledge update also move the membership-function parameters."""

    ablations: list[str] = field(default_factory=list)
    """KFDQN ablations: no-hyas (stage 2 is ε-greedy on Q), no-hyl (plain DQN target),
    no-update (knowledge frozen), no-pretrain (stage 1 skipped)."""

    terminal_on_truncation: bool = False
    """Treat a time-limit truncation as terminal (no bootstrap), as the paper's code
    did (`done = terminated or truncated`). Default: bootstrap through truncation."""

    critic_learning_rate: float = 1e-2
    """Adam step size of the value network of actor-critic."""

    checkpoint_every: int = 10
    """Episodes between checkpoints (a checkpoint is also written at the end)."""

    eval_episodes: int = 100
    """Default number of greedy test episodes of `kfdqn eval`."""

    eval_seed: int = 1
    """Default seed of `kfdqn eval` (the paper tests with seed 1; training resets use
    seeds derived from (seed, episode), never this one)."""

    def validate(self) -> TrainConfig:
        """Raise ConfigError on values that cannot work; return self."""
        problems: list[str] = []
        if self.algo not in ALGORITHMS:
            problems.append(f"algo {self.algo!r} is not one of {', '.join(ALGORITHMS)}")
        unknown = [a for a in self.ablations if a not in ABLATIONS]
        if unknown:
            problems.append(
                f"unknown ablation(s) {', '.join(unknown)}; valid: {', '.join(ABLATIONS)}"
            )
        for name, choices in (("knowledge_init", KNOWLEDGE_INITS), ("preset", tuple(PRESETS)),
                              ("trust", TRUST_MODES), ("knowledge_bounds", KNOWLEDGE_BOUNDS)):
            if getattr(self, name) not in choices:
                problems.append(f"{name} must be one of {', '.join(choices)}")
        for name in ("episodes", "buffer_size", "batch_size", "train_freq",
                     "target_update_interval", "knowledge_sync", "checkpoint_every",
                     "eval_episodes", "trust_window", "trust_span"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be at least 1")
        for name in ("learning_starts", "guided_episodes", "max_episode_steps"):
            if getattr(self, name) < 0:
                problems.append(f"{name} must be 0 or more")
        if not self.net_arch or any(size < 1 for size in self.net_arch):
            problems.append("net_arch must list one or more positive layer sizes")
        for name in ("learning_rate", "knowledge_learning_rate", "critic_learning_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                problems.append(f"{name} must be a positive number")
        if not (math.isfinite(self.guided_share) and 0 <= self.guided_share <= 1):
            problems.append("guided_share must be a number from 0 to 1")
        if not (math.isfinite(self.knowledge_anchor) and self.knowledge_anchor >= 0):
            problems.append("knowledge_anchor must be a number ≥ 0")
        # `value < 0` lets NaN through; a NaN or negative hybrid weight or clip norm
        # turns the action probabilities or the gradients into NaN.
        for name in ("h1", "h2", "max_grad_norm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                problems.append(f"{name} must be a finite number ≥ 0, got {value}")
        for name in ("seed", "eval_seed"):
            if not (0 <= getattr(self, name) <= MAX_SEED):
                problems.append(f"{name} must be an integer from 0 to {MAX_SEED}")
        for name in ("gamma", "hyas_eps", "m_start", "m_end", "exploration_initial_eps",
                     "exploration_final_eps", "exploration_fraction"):
            value = getattr(self, name)
            if not (0.0 <= value <= 1.0):
                problems.append(f"{name} must lie in [0, 1]")
        if not (0.0 <= self.trust_explore <= 0.5):
            problems.append("trust_explore must lie in [0, 0.5] (two controllers besides "
                            "the leader)")
        if self.batch_size > self.buffer_size:
            problems.append("batch_size cannot exceed buffer_size")
        if problems:
            raise ConfigError(
                "bad training config: " + "; ".join(problems),
                hint="fix the value with --set key=value or in the --config file",
            )
        return self

    def guided_stage_episodes(self) -> int:
        """The length of KFDQN's stage 1: ep_t, capped at `guided_share` of the
        training's episodes."""
        return min(self.guided_episodes, math.floor(self.guided_share * self.episodes))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(TrainConfig))


# ---------------------------------------------------------------------------
# Defaults per env


def _family(env_id: str) -> str:
    name = env_id.split(":")[-1].lower()
    if name.startswith("cartpole"):
        return "cartpole"
    if name.startswith("mountaincar") and "continuous" not in name:
        return "mountaincar"
    if name in ("robot-goal", "robot-obstacle"):
        return name
    return "other"


def default_config(env_id: str, algo: str = DEFAULT_ALGORITHM) -> TrainConfig:
    """The paper's settings for CartPole, MountainCar and the robot envs; for any other
    Discrete/Box env the paper's shared settings with a decaying ε (a constant ε of
    0.01 explores too little for an arbitrary task)."""
    config = TrainConfig(env_id=env_id, algo=algo)
    family = _family(env_id)
    if family == "mountaincar":
        # Paper 5.3.3: more trust in the knowledge.
        config.h1, config.h2 = 0.4, 0.6
        config.m_start = config.m_end = 0.8
        # The paper gives no step size for the knowledge update. Adam moves each
        # consequent by up to about lr per update whatever the gradient's size, so over
        # a run's ~52k updates 2e-3 lets a consequent drift by up to ~100 (the rules'
        # scores are 0 and 20) and the stop rules flip; 5e-5 bounds it by ~2.6. Chosen
        # on validation seeds 100-103: benchmarks/mountaincar_knowledge.sh,
        # benchmarks/results/MountainCar-v0/FINDINGS.md.
        config.knowledge_learning_rate = 5e-5
    elif family in ("robot-goal", "robot-obstacle"):
        # Paper Table 8 where it gives a value; the network (Fig. 25 is not in the
        # text), h1/h2, m and ep_t are our choice: MountainCar's knowledge-trusting
        # settings, as goal reaching is a long-horizon task the rules already solve
        # roughly.
        config.net_arch = [256, 256]
        config.learning_rate = 1e-4
        config.knowledge_learning_rate = 1e-4
        # The paper's unanchored eq. 13 drifted robot-goal's rules towards "forward"
        # (agent test success 48/16/10 % over 3 seeds); anchored, 100 % on each
        # (benchmarks/results/robot-goal-200/FINDINGS.md).
        config.knowledge_anchor = 1.0
        config.gamma = 0.99
        config.learning_starts = 1500
        config.batch_size = 256
        config.episodes = 500 if family == "robot-goal" else 1000
        config.h1, config.h2 = 0.4, 0.6
        config.m_start = config.m_end = 0.8
        config.target_update_interval = 100
    elif family == "other":
        config.exploration_initial_eps = 1.0
        config.exploration_final_eps = 0.05
        config.exploration_fraction = 0.5
    return config


# ---------------------------------------------------------------------------
# Overrides: --config FILE.toml and --set key=value


def _coerce(name: str, raw: Any, current: Any) -> Any:
    """Turn a TOML / --set value into the field's type, or raise ConfigError."""
    def bad(expected: str) -> ConfigError:
        return ConfigError(f"{name} = {raw!r}: expected {expected}",
                           hint=f"e.g. --set {name}={_example(current)}")

    if isinstance(current, bool):
        if isinstance(raw, bool):
            return raw
        if isinstance(raw, str) and raw.lower() in ("true", "false", "1", "0", "yes", "no"):
            return raw.lower() in ("true", "1", "yes")
        raise bad("true or false")
    if isinstance(current, int):
        if isinstance(raw, bool):
            raise bad("an integer")
        if isinstance(raw, int):
            return raw
        if isinstance(raw, float) and raw.is_integer():
            return int(raw)
        if isinstance(raw, str):
            try:
                return int(raw.replace("_", ""))
            except ValueError:
                pass
        raise bad("an integer")
    if isinstance(current, float):
        if isinstance(raw, (int, float)) and not isinstance(raw, bool):
            return float(raw)
        if isinstance(raw, str):
            try:
                return float(raw)
            except ValueError:
                pass
        raise bad("a number")
    if isinstance(current, list):
        items = raw
        if isinstance(raw, str):
            items = [part.strip() for part in re.split(r"[,\s]+", raw.strip("[] ")) if part]
        if not isinstance(items, list):
            raise bad("a list")
        element = int if name == "net_arch" else str
        try:
            return [element(item) if element is str else int(item) for item in items]
        except (TypeError, ValueError):
            raise bad("a list of integers" if element is int else "a list") from None
    if isinstance(current, str):
        if isinstance(raw, str):
            return raw
        raise bad("a string")
    raise bad(type(current).__name__)


def _example(value: Any) -> str:
    if isinstance(value, bool):
        return "true"
    if isinstance(value, list):
        return ",".join(str(v) for v in value) or "a,b"
    return str(value)


def _unknown_key(name: str) -> ConfigError:
    close = difflib.get_close_matches(name, FIELD_NAMES, n=3)
    hint = (f"did you mean {' or '.join(close)}? " if close else "") + (
        "valid keys: " + ", ".join(FIELD_NAMES))
    return ConfigError(f"unknown config key {name!r}", hint=hint)


def apply_overrides(config: TrainConfig, values: dict[str, Any]) -> TrainConfig:
    """Return a copy of `config` with `values` (key → raw value) applied; unknown keys
    and values of the wrong type raise ConfigError naming the valid keys."""
    updated = dataclasses.replace(config)
    keys = {name: name.strip().replace("-", "_") for name in values}
    for name, key in keys.items():
        if key not in FIELD_NAMES:
            raise _unknown_key(name)
    # A preset goes first, so that keys given beside it override its values.
    for name, key in keys.items():
        if key == "preset":
            preset = _coerce(key, values[name], config.preset)
            if preset not in PRESETS:
                raise ConfigError(f"preset = {preset!r}: not a preset",
                                  hint="one of " + ", ".join(PRESETS))
            updated.preset = preset
            for field_name, value in PRESETS[preset].items():
                setattr(updated, field_name, value)
    for name, key in keys.items():
        if key != "preset":
            setattr(updated, key, _coerce(key, values[name], getattr(config, key)))
    return updated


def merge_config(env_id: str, algo: str, file_values: dict[str, Any],
                 overrides: dict[str, Any], episodes: int | None = None,
                 seed: int | None = None, ablations: list[str] | None = None) -> TrainConfig:
    """The one merge order of a run's config (`kfdqn train`, `kfdqn.train`, each bench
    run): the env's defaults, then a config file's values, then `--set` overrides, then
    the explicit env, algorithm, episodes, seed and ablations (the flags); validated."""
    config = default_config(env_id, algo)
    config = apply_overrides(config, file_values)
    config = apply_overrides(config, overrides)
    config.env_id, config.algo = env_id, algo
    if episodes is not None:
        config.episodes = episodes
    if seed is not None:
        config.seed = seed
    if ablations is not None:
        config.ablations = list(ablations)
    return config.validate()


def parse_set_options(items: list[str]) -> dict[str, Any]:
    """`["gamma=0.99", "net_arch=256,256"]` → {"gamma": 0.99, "net_arch": "256,256"}.
    A value is read as TOML where it parses (numbers, true/false, [lists]), else kept
    as the raw string."""
    values: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value",
                              hint="e.g. --set gamma=0.99")
        key, raw = item.split("=", 1)
        key = key.strip()
        if key.replace("-", "_") not in FIELD_NAMES:
            raise _unknown_key(key)
        try:
            value: Any = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        values[key] = value
    return values


def read_toml(path: Path) -> dict[str, Any]:
    """Read a config TOML file (flat keys, or everything under a [train] table)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise UnreadableFileError(f"cannot read {path}: {error}") from error
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{path}: not valid TOML: {error}") from error
    if set(data) == {"train"} and isinstance(data["train"], dict):
        data = data["train"]
    return data


def load_config_file(path: Path, base: TrainConfig | None = None) -> TrainConfig:
    """A config from a TOML file, over `base` (or over the env's defaults when the file
    names `env_id`/`algo`)."""
    data = read_toml(path)
    if base is None:
        base = default_config(str(data.get("env_id", "CartPole-v0")),
                              str(data.get("algo", DEFAULT_ALGORITHM)))
    return apply_overrides(base, data)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else (
            "inf" if value > 0 else "-inf"))
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def dumps_toml(config: TrainConfig) -> str:
    """The config as flat TOML, one `key = value` per field, in field order."""
    lines = ["# kfdqn training config (resolved); `kfdqn train --config` reads it back"]
    for name, value in config.to_dict().items():
        lines.append(f"{name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def parse_seeds(text: str, first: int = 0) -> list[int]:
    """`N` → N seeds from `first`; `A-B` → A … B; `A,B,C` → those. A UsageError names
    anything else."""
    text = text.strip()
    try:
        if "," in text:
            seeds = [int(part) for part in text.split(",")]
        elif "-" in text.lstrip("-"):
            low, high = (int(part) for part in text.split("-", 1))
            if high < low:
                raise ValueError
            seeds = list(range(low, high + 1))
        else:
            count = int(text)
            if count < 1:
                raise ValueError
            seeds = list(range(first, first + count))
    except ValueError:
        raise UsageError(f"--seeds {text!r}: expected a count (10), a range (0-9) or a "
                         "list (0,3,7) of seeds ≥ 0") from None
    if any(not 0 <= seed <= MAX_SEED for seed in seeds) or len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds {text!r}: seeds must be distinct, from 0 to {MAX_SEED}")
    return seeds
