"""The Python API: what the command line does, as functions.

    kfdqn.lint(path, env=None)        -> [Diagnostic]            (never raises for bad rules)
    kfdqn.load_rules(path, env=None)  -> KnowledgeFile           (DiagnosticsError on errors)
    kfdqn.compile(rules, env=None)    -> FuzzyKnowledge          (a torch module)
    kfdqn.train(rules, env, ...)      -> Run                     (a run directory)
    kfdqn.load(run_dir)               -> Policy                  (predict(obs) -> action)

Errors are the CLI's: `kfdqn.errors.KfdqnError` and its subclasses, each with a
`message` and a `hint` (`DiagnosticsError.diagnostics` holds a rule file's problems,
with file:line:col). The README's "Python API" section shows them at work.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kfdqn.config import TrainConfig, read_toml
from kfdqn.config.algorithms import needs_rules
from kfdqn.errors import UsageError
from kfdqn.rundir import LEARNED_NAME, METRICS_NAME, SUMMARY_NAME, read_run_config

if TYPE_CHECKING:
    import torch

    from kfdqn.deploy.onnx import OnnxExport
    from kfdqn.deploy.policy import GreedyPolicy
    from kfdqn.dsl.ast import KnowledgeFile
    from kfdqn.dsl.diagnostics import Diagnostic
    from kfdqn.fuzzy.module import FuzzyKnowledge

__all__ = ["Policy", "Run", "compile", "lint", "load", "load_rules", "train"]

POLICIES: tuple[str, ...] = ("agent", "q", "knowledge", "rules")
"""What `Policy.predict` can act as: the trained agent's own greedy rule, argmax Q,
or the learned rules alone (KFDQN runs)."""


# ---------------------------------------------------------------------------
# Rules


def _spaces(env: str):
    """The observation and action spaces of `env` (built once, then closed)."""
    import warnings

    from kfdqn.dsl.binding import spaces_of
    from kfdqn.envs.lookup import make_env

    with warnings.catch_warnings():
        # an env's own deprecation warnings ("CartPole-v0 is out of date") are not about
        # the rule file
        warnings.simplefilter("ignore")
        made = make_env(env)
        try:
            return spaces_of(made, label=f"env '{env}'")
        finally:
            made.close()


def lint(path: str | Path, env: str | None = None) -> list[Diagnostic]:
    """Every diagnostic of a rule file (errors and warnings, sorted by position), checked
    against `env`'s spaces too when given: what `kfdqn lint [--env ENV]` prints. Raises
    only `UnreadableFileError` (no such file, a directory)."""
    from kfdqn.dsl import check_text

    return check_text(Path(path), _spaces(env) if env is not None else None)[2]


def load_rules(path: str | Path, env: str | None = None) -> KnowledgeFile:
    """The checked syntax tree of a rule file (checked against `env`'s spaces too when
    given). Raises `DiagnosticsError` when the file has errors (its `diagnostics` say
    where and why; warnings are allowed) and `UnreadableFileError` when it cannot be
    read."""
    from kfdqn.dsl import load_file

    return load_file(Path(path), _spaces(env) if env is not None else None)


def compile(  # shadows the builtin only as `kfdqn.compile`, where it reads naturally
    rules: str | Path | KnowledgeFile,
    env: str | None = None,
    *,
    n_actions: int | None = None,
    learn_memberships: bool = False,
    score_scale: float = 1.0,
) -> FuzzyKnowledge:
    """Compile rules (a path or a tree from `load_rules`) into a `FuzzyKnowledge`, a
    `torch.nn.Module`: `module(obs [B, D]) -> scores [B, A]`, `module.probs(obs)`,
    `module.greedy_action(obs)`, `module.firing(obs)`, `module.zeta(obs)`. With `env`,
    the rules are checked against its spaces and compiled for its action count and
    observation length (an action the file does not declare gets the default score)."""
    from kfdqn.dsl import load_file
    from kfdqn.fuzzy import compile_knowledge

    obs_dim = None
    spaces = _spaces(env) if env is not None else None  # the env is built once
    if isinstance(rules, str | Path):
        tree = load_file(Path(rules), spaces)
    else:
        tree = rules
        if spaces is not None:
            from kfdqn.dsl.binding import check_spaces
            from kfdqn.dsl.diagnostics import has_errors, summary
            from kfdqn.errors import DiagnosticsError

            problems = check_spaces(tree, spaces, "<rules>")
            if has_errors(problems):
                raise DiagnosticsError(f"the rules do not fit env '{env}': {summary(problems)}",
                                       problems)
    if spaces is not None:
        n_actions = spaces.n_actions if n_actions is None else n_actions
        obs_dim = spaces.obs_shape[0] if spaces.obs_shape else None
    return compile_knowledge(tree, n_actions=n_actions, learn_memberships=learn_memberships,
                             obs_dim=obs_dim, score_scale=score_scale)


# ---------------------------------------------------------------------------
# Training


def _resolve_config(rules: Path | None, env: str | None, algo: str | None,
                    config: str | Path | Mapping[str, Any] | None, overrides: Mapping[str, Any],
                    episodes: int | None, seed: int | None, allow_import: bool) -> TrainConfig:
    """The config `kfdqn train` would resolve (kfdqn.training.resolve): the env's
    defaults, then `config` (a TOML file or a mapping), then `overrides`, then
    `episodes` / `seed`."""
    from kfdqn.training.resolve import Spelling, resolve_config

    config_file = Path(config) if isinstance(config, str | Path) else None
    # An env named by a TOML file is data; a mapping is the caller's own words.
    file_values = read_toml(config_file) if config_file is not None else dict(config or {})
    return resolve_config(rules, env, algo, file_values, config_file, overrides, episodes,
                          seed, allow_import,
                          Spelling(env="env='CartPole-v1'", rules="rules='FILE.kfr'"))


@dataclass
class Run:
    """A finished training run: its directory and its `summary.json`."""

    dir: Path
    summary: dict[str, Any] = field(repr=False)

    @classmethod
    def open(cls, run_dir: str | Path) -> Run:
        """An existing run directory (one `kfdqn train` wrote)."""
        run_dir = Path(run_dir)
        path = run_dir / SUMMARY_NAME
        if not path.is_file():
            raise UsageError(f"{run_dir} holds no finished run (no {SUMMARY_NAME})",
                             hint="pass the --out directory of a finished `kfdqn train`")
        return cls(run_dir, json.loads(path.read_text(encoding="utf-8")))

    @property
    def config(self) -> TrainConfig:
        """The resolved config the run trained with (its `config.toml`)."""
        return read_run_config(self.dir)

    def metrics(self) -> list[dict[str, Any]]:
        """One record per training episode (`metrics.jsonl`)."""
        text = (self.dir / METRICS_NAME).read_text(encoding="utf-8")
        return [json.loads(line) for line in text.splitlines() if line.strip()]

    def learned_rules(self) -> str | None:
        """The text of `learned.kfr` (KFDQN runs): your file with the learned values."""
        path = self.dir / LEARNED_NAME
        return path.read_text(encoding="utf-8") if path.is_file() else None

    def evaluate(self, episodes: int | None = None, seed: int | None = None,
                 policy: str = "agent") -> dict[str, Any]:
        """Greedy test episodes, as `kfdqn eval` runs them."""
        from kfdqn.training.evaluate import evaluate

        return evaluate(self.dir, episodes, seed, policy)

    def load(self) -> Policy:
        """The trained policy (`kfdqn.load(run.dir)`)."""
        return load(self.dir)


def train(
    rules: str | Path | None = None,
    env: str | None = None,
    *,
    algo: str | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    config: str | Path | Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    tensorboard: bool = False,
    progress: bool = False,
    allow_import: bool = False,
    **overrides: Any,
) -> Run:
    """Train into a run directory, as `kfdqn train` does, and return the `Run`.

    `env` defaults to the rule file's `for ENV` header; `algo` to kfdqn. The config
    starts from the env's defaults, then `config` (a TOML file or a mapping of config
    keys), then `overrides` (any `TrainConfig` key: `train(..., learning_rate=1e-3)`),
    then `episodes` and `seed`. `out` defaults to `runs/<algo>-<env>-s<seed>-N`; an
    existing run directory is refused unless `resume=True`, which continues it from its
    last checkpoint (only `episodes` may change). `tensorboard=True` also writes
    TensorBoard logs to `RUN_DIR/tensorboard` (needs `kfdqn[tensorboard]`)."""
    from kfdqn.training.run import train as train_run

    out_dir = Path(out) if out is not None else None
    if resume:
        if out_dir is None:
            raise UsageError("resume=True needs out=RUN_DIR", hint="name the run to resume")
        if config is not None or overrides or rules is not None or env is not None:
            raise UsageError("resume=True continues a run with its saved config",
                             hint="pass only out= and, to extend the run, episodes=")
        resolved = Run(out_dir, {}).config
        if episodes is not None:
            resolved.episodes = episodes
        rules_path = None
    else:
        rules_path = Path(rules) if rules is not None else None
        resolved = _resolve_config(rules_path, env, algo, config, overrides, episodes, seed,
                                   allow_import)
        if rules_path is not None and not needs_rules(resolved.algo):
            rules_path = None  # the baselines use no rules (the CLI says so in a note)
        if out_dir is None:
            from kfdqn.training.run import default_run_dir

            out_dir = default_run_dir(resolved)
    summary = train_run(resolved, rules_path, out_dir, resume=resume, progress=progress,
                        tensorboard=tensorboard)
    return Run(out_dir, summary)


# ---------------------------------------------------------------------------
# A trained policy


def _first_linear_in(net: torch.nn.Module) -> int:
    import torch

    for module in net.modules():
        if isinstance(module, torch.nn.Linear):
            return int(module.in_features)
    raise TypeError(f"{type(net).__name__} has no linear layer")


class Policy:
    """A trained agent, loaded from its run directory for acting.

    `predict(obs)` is the action `kfdqn eval` takes (the agent's greedy rule, see
    `predict`); `knowledge` is the guiding rules' `FuzzyKnowledge` module of a KFDQN run
    (None otherwise), `q_net` its Q-network (None for the policy-gradient agents),
    `agent` the whole learner."""

    def __init__(self, run_dir: Path, config: TrainConfig, agent: Any) -> None:
        self.run_dir = Path(run_dir)
        self.config = config
        self.agent = agent
        self.knowledge: FuzzyKnowledge | None = getattr(agent, "guide", None)
        self.q_net: torch.nn.Module | None = getattr(agent, "q_net", None)
        network = self.q_net if self.q_net is not None else agent.policy
        self.obs_dim = _first_linear_in(network)
        self.n_actions = int(agent.n_actions)
        self._modules: dict[str, GreedyPolicy] = {}

    def __repr__(self) -> str:
        return (f"Policy(algo={self.config.algo!r}, env={self.config.env_id!r}, "
                f"run_dir={str(self.run_dir)!r})")

    @property
    def algo(self) -> str:
        return self.config.algo

    @property
    def env_id(self) -> str:
        return self.config.env_id

    @property
    def action_names(self) -> list[str]:
        """The rule file's action names (KFDQN), else `action_0`, `action_1`, …"""
        if self.knowledge is not None:
            return list(self.knowledge.action_names)
        return [f"action_{i}" for i in range(self.n_actions)]

    @property
    def trust_weights(self) -> tuple[float, float] | None:
        """KFDQN's (h1, h2) of the greedy action h1·softmax(s·kf) + h2·softmax(Q)
        (`greedy_weights()` of the agent); None for the other algorithms."""
        weights = getattr(self.agent, "greedy_weights", None)
        return None if weights is None else tuple(float(w) for w in weights())  # type: ignore[return-value]

    def module(self, policy: str = "agent") -> GreedyPolicy:
        """The greedy policy as one torch module, obs [B, D] float32 -> action [B] int64
        (what `predict` runs and `kfdqn export --onnx` writes)."""
        if policy not in POLICIES:
            raise UsageError(f"unknown policy {policy!r}", hint=f"one of {', '.join(POLICIES)}")
        if policy not in self._modules:
            self._modules[policy] = self._build(policy).eval()
        return self._modules[policy]

    def _build(self, policy: str) -> GreedyPolicy:
        from kfdqn.deploy.policy import GreedyPolicy

        algo = self.config.algo
        if policy in ("knowledge", "rules") and self.knowledge is None:
            raise UsageError(f"policy {policy!r} needs a KFDQN run; this is {algo}")
        if policy == "q" and self.q_net is None:
            raise UsageError(f"policy 'q' needs a Q-network; {algo} has none")
        if self.knowledge is None:  # the DQN family and the policy-gradient agents
            net = self.q_net if self.q_net is not None else self.agent.policy
            return GreedyPolicy("argmax", net=net)
        dtype = self._knowledge_dtype()
        if policy == "knowledge":
            return GreedyPolicy("knowledge", knowledge=self.knowledge, knowledge_dtype=dtype)
        if policy == "rules":  # the rules as the file wrote them, never trained
            return GreedyPolicy("knowledge", knowledge=self.agent.written, knowledge_dtype=dtype)
        if policy == "q":
            return GreedyPolicy("argmax", net=self.q_net)
        # The agent's own greedy action (KFDQNAgent.greedy_action): with a zero weight
        # one side alone decides, and its argmax is taken directly, as the agent does.
        h1, h2 = self.trust_weights or (0.0, 1.0)
        # The rules the agent reads: the written ones while they lead on the evidence.
        knowledge = self.agent.greedy_knowledge()
        if h1 == 0.0 and h2 > 0.0:
            return GreedyPolicy("argmax", net=self.q_net)
        if h2 == 0.0 and h1 > 0.0:
            return GreedyPolicy("knowledge", knowledge=knowledge, knowledge_dtype=dtype)
        return GreedyPolicy("hybrid", net=self.q_net, knowledge=knowledge, h1=h1, h2=h2,
                            score_scale=float(getattr(self.agent, "score_scale", 1.0)),
                            knowledge_dtype=dtype)

    def _knowledge_dtype(self) -> torch.dtype:
        """float64 where the agent computes the rules' firing in double precision (a
        small frozen file of gaussians: `zeta_one_floats` answers), else float32."""
        import torch

        assert self.knowledge is not None
        cached = bool(getattr(self.agent, "cache_firing", False))
        probe = np.zeros(self.obs_dim, dtype=np.float32)
        floats = getattr(self.knowledge, "zeta_one_floats", None)
        if cached and floats is not None and floats(probe) is not None:
            return torch.float64
        return torch.float32

    def predict(self, obs: Any, policy: str = "agent") -> int | np.ndarray:
        """The greedy action for one observation `[D]` (an int) or a batch `[B, D]` (an
        int64 array of B actions). `policy`: `agent` (default) — the trained agent's own
        rule, as `kfdqn eval` acts: argmax Q for the DQN family, the most probable
        action for REINFORCE / Actor-Critic, for KFDQN
        argmax(h1·softmax(s·kf(obs)) + h2·softmax(Q(obs))) with the agent's trust
        weights (h1, h2) and the knowledge's `score_scale` s; `q` — argmax Q;
        `knowledge` — the learned rules' own action argmax kf(obs); `rules` — the
        rules as written. Ties go to the
        lowest index. Raises `ObservationError` for an observation of the wrong length
        or with NaN/inf."""
        import torch

        from kfdqn.fuzzy.spec import ObservationError

        module = self.module(policy)
        array = np.asarray(obs, dtype=np.float32)
        if array.ndim not in (1, 2) or array.shape[-1] != self.obs_dim:
            raise ObservationError(
                f"expected an observation of {self.obs_dim} values or a batch [B, "
                f"{self.obs_dim}], got shape {tuple(array.shape)}",
                hint=f"{self.env_id} observes {self.obs_dim} values")
        if not np.isfinite(array).all():
            raise ObservationError("the observation holds NaN or infinite values")
        batch = np.ascontiguousarray(array.reshape(-1, self.obs_dim))
        if batch.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        with torch.no_grad():
            actions = module(torch.from_numpy(batch)).numpy().astype(np.int64)
        return int(actions[0]) if array.ndim == 1 else actions

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the env's observation space (builds the env once)."""
        from kfdqn.envs.lookup import make_env
        from kfdqn.training.run import obs_bounds

        env = make_env(self.config.env_id)
        try:
            return obs_bounds(env)
        finally:
            env.close()

    def export_onnx(self, path: str | Path, policy: str = "agent",
                    check_samples: int = 10_000) -> OnnxExport:
        """Write the greedy policy as one ONNX graph (`obs` float32 [B, D] -> `action`
        int64 [B]), checked against `predict` on `check_samples` random observations
        when onnxruntime is installed. Needs `pip install 'kfdqn[deploy]'`."""
        from kfdqn.deploy.onnx import export_onnx

        return export_onnx(self, Path(path), policy, check_samples=check_samples)


def load(run_dir: str | Path, *, allow_import: bool = False) -> Policy:
    """The trained policy of a run directory (its last checkpoint), ready to `predict`.
    `allow_import` lets the run's config name an env that is code (`module:Class`)."""
    from kfdqn.training.evaluate import load_agent

    config, agent = load_agent(Path(run_dir), allow_import)
    return Policy(Path(run_dir), config, agent)
