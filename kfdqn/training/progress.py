"""The rich progress bar of `kfdqn train` (stderr): episode, return, moving average,
stage and env steps/s."""

from __future__ import annotations

import time
from collections import deque
from typing import Any


class TrainingProgress:
    """A context manager; `update(record)` once per episode. Disabled → does nothing."""

    def __init__(self, total_episodes: int, start_episode: int, start_steps: int, enabled: bool,
                 label: str):
        self.enabled = enabled
        self.total = total_episodes
        self.start = start_episode
        self.label = label
        self.window: deque[float] = deque(maxlen=50)
        self._progress = None
        self._task = None
        self._t0 = time.perf_counter()
        self._steps0 = start_steps

    def __enter__(self) -> TrainingProgress:
        if not self.enabled:
            return self
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[stats]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self._progress.start()
        self._t0 = time.perf_counter()
        self._task = self._progress.add_task(self.label, total=self.total,
                                             completed=self.start, stats="")
        return self

    def update(self, record: dict[str, Any]) -> None:
        self.window.append(record["return"])
        if self._progress is None:
            return
        elapsed = time.perf_counter() - self._t0
        rate = (record["env_steps"] - self._steps0) / max(elapsed, 1e-9)
        average = sum(self.window) / len(self.window)
        stats = (f"return {record['return']:8.1f}  avg50 {average:8.1f}  "
                 f"{record['stage']:<6}  {rate:6.0f} steps/s")
        self._progress.update(self._task, completed=record["episode"] + 1, stats=stats)

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()
