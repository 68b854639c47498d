"""Where the jobs run: worker processes on this machine, or Ray tasks.

Both take the same jobs and the same job function and report through the same two
callbacks, so the results do not depend on the backend: a job's numbers come from its
config and seed alone, never from which worker ran it or in which order.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from kfdqn.bench.plan import RunJob
from kfdqn.errors import KfdqnError, UsageError

JobFunction = Callable[[RunJob], dict[str, Any]]


@dataclass
class JobResult:
    job: RunJob
    outcome: dict[str, Any] | None = None
    error: str | None = None
    """One-line reason when the job failed (a user error's message, or the exception)."""
    detail: str | None = None
    """The traceback of an unexpected failure (kept in results.json)."""


def _describe(error: BaseException) -> tuple[str, str | None]:
    if isinstance(error, KfdqnError):
        return error.message, None
    detail = "".join(traceback.format_exception(type(error), error, error.__traceback__))
    return f"{type(error).__name__}: {error}", detail


PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>
WATCHDOG_SECONDS = 1.0


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker end when the bench that started it ends, however it ends: a
    `kill -9` of the bench gives it no chance to terminate its workers, which then
    trained on and wrote run directories for minutes. On Linux the kernel sends SIGKILL
    when the parent dies (prctl PR_SET_PDEATHSIG); everywhere, a daemon thread checks
    once a second that the parent is still ours (an orphan is re-parented) and exits."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watchdog below still covers it
    if os.getppid() != parent_pid:  # the parent died before the line above ran
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(WATCHDOG_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="kfdqn-parent-watchdog", daemon=True).start()


def _init_worker(parent_pid: int | None = None) -> None:
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    # Several jobs share the machine's cores; one thread each avoids oversubscription.
    # Set before torch is first imported (the job itself also calls
    # torch.set_num_threads(1)), so a worker starts without paying torch's import.
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    # Ctrl-C reaches the whole process group; the parent decides and terminates the
    # workers (train() keeps checkpoints atomic and cuts a torn metrics line on resume),
    # so workers ignore it rather than each printing a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_local(jobs: Sequence[RunJob], job_fn: JobFunction, workers: int,
              on_start: Callable[[RunJob], None], on_done: Callable[[JobResult], None]
              ) -> list[JobResult]:
    """The jobs in `workers` spawned processes (spawn, not fork: no fork of a process
    that holds torch threads), at most `workers` at once."""
    if workers < 1:
        raise UsageError("--workers must be at least 1")
    results: list[JobResult] = []
    if not jobs:
        return results
    context = multiprocessing.get_context("spawn")
    # Worker processes are reused across runs (a spawn + torch import costs seconds);
    # that is safe because train() seeds every RNG it uses from the run's config.
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_init_worker, initargs=(os.getpid(),))
    queue = list(jobs)
    running: dict[Any, RunJob] = {}
    try:
        while queue or running:
            while queue and len(running) < workers:
                job = queue.pop(0)
                running[pool.submit(job_fn, job)] = job
                on_start(job)
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for future in finished:
                job = running.pop(future)
                error = future.exception()
                if error is None:
                    result = JobResult(job, outcome=future.result())
                else:
                    message, detail = _describe(error)
                    result = JobResult(job, error=message, detail=detail)
                results.append(result)
                on_done(result)
    except BaseException:
        # The executor has no public "kill the workers": take its processes before
        # shutdown forgets them, so that an interrupted bench leaves no orphan runs.
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=10)
        raise
    pool.shutdown(wait=True)
    return results


RAY_ADDRESS_HINT = ("start one with `ray start --head` and pass the address it prints "
                    "(HOST:6379), or drop --address for a local Ray instance")


def check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a cluster address nothing listens at: `ray.init` would retry for
    minutes, printing only Ray's own log lines. `auto` and addresses without a port
    are left to Ray."""
    target = address.removeprefix("ray://")
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as error:
        raise UsageError(f"no Ray cluster answers at {address} "
                         f"({error.strerror or error})", hint=RAY_ADDRESS_HINT) from None


def _call_job(job_fn: JobFunction, job: RunJob) -> dict[str, Any]:
    """The Ray task: a plain function, so that `job_fn` may be any picklable callable."""
    return job_fn(job)


def run_ray(jobs: Sequence[RunJob], job_fn: JobFunction, workers: int, address: str | None,
            on_start: Callable[[RunJob], None], on_done: Callable[[JobResult], None]
            ) -> list[JobResult]:
    """Each job as a Ray task of one CPU, on the cluster at `address` or on a local Ray
    instance started for this bench (with `workers` CPUs). Run dirs are paths, so on a
    cluster OUT must be on storage every node sees."""
    try:
        import ray
    except ImportError as error:
        raise UsageError("--backend ray needs Ray installed",
                         hint='pip install "kfdqn[ray]"') from error
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            check_reachable(address)
            try:
                ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError) as error:
                raise UsageError(f"cannot join the Ray cluster at {address}: {error}",
                                 hint=RAY_ADDRESS_HINT) from None
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    results: list[JobResult] = []
    try:
        # At most as many tasks in flight as the cluster has CPUs, so "running" in the
        # progress display means running, not queued.
        in_flight = max(1, int(ray.cluster_resources().get("CPU", workers)))
        task = ray.remote(num_cpus=1, max_retries=0)(_call_job)
        queue = list(jobs)
        pending: dict[Any, RunJob] = {}
        while queue or pending:
            while queue and len(pending) < in_flight:
                job = queue.pop(0)
                pending[task.remote(job_fn, job)] = job
                on_start(job)
            finished, _ = ray.wait(list(pending), num_returns=1)
            for ref in finished:
                job = pending.pop(ref)
                try:
                    result = JobResult(job, outcome=ray.get(ref))
                except ray.exceptions.RayTaskError as error:
                    cause = getattr(error, "cause", None) or error
                    message, detail = _describe(cause)
                    result = JobResult(job, error=message, detail=detail or str(error))
                results.append(result)
                on_done(result)
    finally:
        if started_here:
            ray.shutdown()
    return results
