"""`--backend ray` on a local Ray instance gives the same results as the local backend.
Skipped when Ray is not installed (it is the optional extra `kfdqn[ray]`)."""

from __future__ import annotations

import sys

import pytest

ray = pytest.importorskip("ray")

from test_bench_orchestration import FAKE_JOB, fake_train, options  # noqa: E402

from kfdqn.bench.runner import run_bench  # noqa: E402


def test_ray_backend_matches_local_backend(tmp_path):
    # The tiny trainer lives in a test module Ray's workers cannot import; ship it by
    # value. (kfdqn itself is imported on the workers as usual.)
    ray.cloudpickle.register_pickle_by_value(sys.modules[fake_train.__module__])
    (tmp_path / "rules.kfr").write_text("# rules\n")
    local = run_bench(options(tmp_path / "local"), job_fn=FAKE_JOB, progress=False)
    on_ray = run_bench(options(tmp_path / "ray", backend="ray"), job_fn=FAKE_JOB,
                       progress=False)
    assert sorted(on_ray.ran) == sorted(local.ran) and not on_ray.failed
    assert on_ray.results["algorithms"] == local.results["algorithms"]
    assert not ray.is_initialized(), "the bench shuts down the Ray it started"
