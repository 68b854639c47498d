"""TensorBoard logs of a training run (`kfdqn train --tensorboard`), in RUN_DIR/tensorboard.

Per episode (the step is the episode index):

* `episode/return`, `episode/length`, `episode/success` (0/1, where the env has one),
  `episode/env_steps`: the episode's record, as in metrics.jsonl;
* `loss/q`, `loss/knowledge`: the episode's mean losses; `kfdqn/m`: HYL's m; any other
  number the agent adds to the record goes to `episode/<key>`;
* KFDQN only: `kfdqn/h1`, `kfdqn/h2`, the trust weights of the greedy action
  (`greedy_weights()` of the agent); per rule `firing/<rule>`, the mean firing
  strength f_k over the episode's observations (read back from the replay buffer),
  and `consequent/<rule>/<action>`, θ[a, k] of the acting knowledge (the values
  learned.kfr is written from). With more than `MAX_RULE_SCALARS` rules the per-rule
  values go into the histograms `firing` and `consequents` instead.

TensorBoard's event files are append-only logs written by its own writer, so they do
not go through kfdqn.atomic; a resumed run purges the events from the checkpoint's
episode on (`purge_step`), so episodes replayed after a crash are not shown twice.

Needs the `tensorboard` package (`pip install 'kfdqn[tensorboard]'`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from kfdqn.errors import ConfigError
from kfdqn.rundir import TENSORBOARD_DIR

MAX_RULE_SCALARS = 64
"""Up to this many rules, each rule gets scalars of its own; a bigger rule base would
make thousands of charts, and gets histograms."""

_TAGS = {
    "return": "episode/return",
    "length": "episode/length",
    "success": "episode/success",
    "env_steps": "episode/env_steps",
    "loss": "loss/q",
    "knowledge_loss": "loss/knowledge",
    "m": "kfdqn/m",
}
_NOT_LOGGED = {"episode", "wall_time"}

HINT = "install the extra: pip install 'kfdqn[tensorboard]'"


def require_tensorboard() -> None:
    """Raise ConfigError when the tensorboard package is missing (before a run starts)."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        raise ConfigError("--tensorboard needs the tensorboard package", hint=HINT) from None


class TensorBoardLog:
    """A context manager; `episode(record)` after every episode."""

    def __init__(self, run_dir: Path, agent: Any, start_episode: int = 0) -> None:
        require_tensorboard()
        # torch's writer needs the optional tensorboard package (kfdqn[tensorboard]).
        from torch.utils.tensorboard import SummaryWriter

        self.agent = agent
        self.log_dir = Path(run_dir) / TENSORBOARD_DIR
        self.writer = SummaryWriter(str(self.log_dir),
                                    purge_step=start_episode if start_episode else None)
        self.knowledge = getattr(agent, "guide", None)
        self.buffer = getattr(agent, "buffer", None)

    def __enter__(self) -> TensorBoardLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.writer.close()

    def episode(self, record: dict[str, Any]) -> None:
        step = int(record["episode"])
        add = self.writer.add_scalar
        for key, value in record.items():
            if key in _NOT_LOGGED or value is None or isinstance(value, str):
                continue
            if isinstance(value, bool | int | float):
                add(_TAGS.get(key, f"episode/{key}"), float(value), step)
        weights = getattr(self.agent, "greedy_weights", None)
        if weights is not None:
            h1, h2 = weights()
            add("kfdqn/h1", float(h1), step)
            add("kfdqn/h2", float(h2), step)
        if self.knowledge is not None:
            self._rules(step, int(record.get("length") or 0))

    def _rules(self, step: int, length: int) -> None:
        knowledge = self.knowledge
        labels = knowledge.rule_labels
        with torch.no_grad():
            theta_AR = knowledge.theta.detach().cpu().numpy()
            firing_R = self._mean_firing(length)
        if len(labels) > MAX_RULE_SCALARS:
            if firing_R is not None:
                self.writer.add_histogram("firing", firing_R, step)
            self.writer.add_histogram("consequents", theta_AR.reshape(-1), step)
            return
        add = self.writer.add_scalar
        for k, label in enumerate(labels):
            if firing_R is not None:
                add(f"firing/{label}", float(firing_R[k]), step)
            for a, action in enumerate(knowledge.action_names):
                add(f"consequent/{label}/{action}", float(theta_AR[a, k]), step)

    def _mean_firing(self, length: int) -> np.ndarray | None:
        """Mean f_k [R] over the last episode's observations, which are the replay
        buffer's newest `length` rows (None when the agent keeps no buffer)."""
        buffer = self.buffer
        if buffer is None or buffer.size == 0 or length <= 0:
            return None
        n = min(length, buffer.size)
        rows = (buffer.pos - n + np.arange(n)) % buffer.size
        obs_ND = torch.from_numpy(np.ascontiguousarray(buffer.column("obs")[rows]))
        return self.knowledge.firing(obs_ND).mean(dim=0).cpu().numpy()
