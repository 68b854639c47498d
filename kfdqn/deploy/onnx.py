"""`kfdqn export RUN --onnx policy.onnx`: the greedy agent as one ONNX graph.

The graph is `GreedyPolicy` (kfdqn.deploy.policy) traced by torch's TorchScript-based
exporter: input `obs` float32 [batch, D], output `action` int64 [batch]. For KFDQN it
holds the whole hybrid action — the compiled rules (memberships, rule firing,
normalisation, θ), the Q-network and the softmax mixture — so a deployment needs
onnxruntime and nothing of kfdqn or torch.

We use the TorchScript-based exporter (`dynamo=False`) because the torch.export-based
one needs onnxscript besides onnx; the policy has no data-dependent control flow, so a
trace is exact. Branches the knowledge module takes on the batch size (it normalises
the firing strengths before or after the product with θ, by size) are not in the
graph: `GreedyPolicy` forms ζ first at every size.

Before anything is written the model passes `onnx.checker`, and, when onnxruntime is
installed, its actions must equal the torch policy's on `check_samples` random
observations (drawn from the observation space, `sample_observations`). A mismatch
writes nothing and exits 1. The file is written atomically.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from kfdqn.atomic import atomic_write_bytes
from kfdqn.deploy.policy import sample_observations
from kfdqn.errors import KfdqnError, UsageError
from kfdqn.version import __version__

if TYPE_CHECKING:
    from kfdqn.api import Policy

OPSET = 17
"""ONNX opset of the exported graph (onnxruntime has run it since 1.11)."""

DEPLOY_HINT = "install the deploy extra: pip install 'kfdqn[deploy]' (onnx and onnxruntime)"


@dataclass(frozen=True)
class OnnxExport:
    """What `export_onnx` wrote: the file, its size, and the check against torch
    (`checked` observations, None when onnxruntime is not installed)."""

    path: Path
    size: int
    policy: str
    checked: int | None


def _require_onnx():
    try:
        import onnx
    except ImportError:
        raise UsageError("--onnx needs the onnx package", hint=DEPLOY_HINT) from None
    return onnx


def onnx_bytes(module, obs_dim: int, metadata: dict[str, str] | None = None) -> bytes:
    """The serialised ONNX model of a `GreedyPolicy` (checked by onnx.checker)."""
    onnx = _require_onnx()
    buffer = io.BytesIO()
    example = torch.zeros((2, obs_dim), dtype=torch.float32)
    with warnings.catch_warnings():
        # The exporter warns that it is the legacy one, and the tracer that the
        # knowledge module's shape checks become constants: both expected (see above).
        warnings.simplefilter("ignore")
        torch.onnx.export(module.eval(), (example,), buffer, input_names=["obs"],
                          output_names=["action"],
                          dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                          opset_version=OPSET, dynamo=False)
    model = onnx.load_from_string(buffer.getvalue())
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model.SerializeToString()


def run_onnx(data: bytes, obs_BD: np.ndarray) -> np.ndarray:
    """Actions of a serialised model on a batch, with onnxruntime (CPU)."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    # One thread, like training and the tests: the machine is shared.
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    session = onnxruntime.InferenceSession(data, options, providers=["CPUExecutionProvider"])
    return session.run(["action"], {"obs": np.ascontiguousarray(obs_BD, dtype=np.float32)})[0]


def _has_onnxruntime() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def export_onnx(policy: Policy, path: Path, which: str = "agent", *,
                check_samples: int = 10_000, seed: int = 0) -> OnnxExport:
    """Write `policy`'s greedy action (`which`: agent, q or knowledge) to `path` as ONNX;
    see the module docstring for the checks."""

    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{path} is a directory", hint="give a file name, e.g. policy.onnx")
    if not path.parent.exists():
        raise UsageError(f"{path.parent} does not exist", hint="create the directory first")
    module = policy.module(which)
    metadata = {
        "kfdqn_version": __version__,
        "run_dir": str(policy.run_dir),
        "env_id": policy.env_id,
        "algo": policy.algo,
        "policy": which,
        "obs_dim": str(policy.obs_dim),
        "action_names": ",".join(policy.action_names),
    }
    data = onnx_bytes(module, policy.obs_dim, metadata)
    checked = None
    if _has_onnxruntime() and check_samples > 0:
        low, high = policy.observation_bounds()
        obs_BD = sample_observations(low, high, check_samples, np.random.default_rng(seed))
        expected = policy.predict(obs_BD, which)
        got = run_onnx(data, obs_BD)
        wrong = np.flatnonzero(got != expected)
        if len(wrong):
            raise KfdqnError(
                f"the ONNX graph disagrees with the torch policy on {len(wrong)} of "
                f"{check_samples} random observations (first: {obs_BD[wrong[0]].tolist()}); "
                f"{path} was not written",
                hint="this is a bug in kfdqn's export; please report it with the run")
        checked = check_samples
    atomic_write_bytes(path, data)
    return OnnxExport(path, len(data), which, checked)


__all__ = ["OPSET", "OnnxExport", "export_onnx", "onnx_bytes", "run_onnx"]
