"""The rich progress bar of `kfdqn train` (stderr): episode, return, moving average,
stage and env steps/s.

The line is fitted to the terminal's width: the bar, the episode count and the times
(elapsed, remaining) always show; the statistics shrink (all of them, then return and
average, then the average alone, then none) and the bar narrows to make room. At 80
columns the full line used to push the bar, the count and the ETA out of view."""

from __future__ import annotations

import time
from collections import deque
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

_TIME_WIDTH = 7  # "0:01:23" (TimeElapsedColumn / TimeRemainingColumn)
_BAR_MIN, _BAR_MAX = 10, 40


class TrainingProgress:
    """A context manager; `update(record)` once per episode. Disabled → does nothing."""

    def __init__(self, total_episodes: int, start_episode: int, start_steps: int, enabled: bool,
                 label: str, console=None):
        self.enabled = enabled
        self.total = total_episodes
        self.start = start_episode
        self.label = label
        self.window: deque[float] = deque(maxlen=50)
        self._progress = None
        self._task = None
        self._t0 = time.perf_counter()
        self._steps0 = start_steps
        self._console = console  # tests pass one of a fixed width; default: stderr
        self._bar = None

    def __enter__(self) -> TrainingProgress:
        if not self.enabled:
            return self

        self._bar = BarColumn(bar_width=_BAR_MAX)
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            self._bar,
            MofNCompleteColumn(),
            TextColumn("{task.fields[stats]}"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=self._console or Console(stderr=True),
            transient=False,
        )
        self._progress.start()
        self._t0 = time.perf_counter()
        self._task = self._progress.add_task(self.label, total=self.total,
                                             completed=self.start, stats="")
        self._fit("")
        return self

    def _fixed_width(self) -> int:
        """Everything on the line but the bar and the stats: label, count, two times
        and the five single spaces between the six columns."""
        count = len(f"{self.total}/{self.total}")
        return len(self.label) + count + 2 * _TIME_WIDTH + 5

    def _fit(self, *choices: str) -> str:
        """The first of `choices` (longest first) that leaves the bar at least _BAR_MIN
        columns, or ""; sets the bar to the width left over."""
        assert self._progress is not None and self._bar is not None
        room = self._progress.console.width - self._fixed_width()
        if room < _BAR_MIN and len(self.label) > 8:
            # A very narrow terminal: shorten the label before losing the count or times.
            keep = max(8, len(self.label) - (_BAR_MIN - room))
            self.label = self.label[: keep - 1] + "…"
            self._progress.update(self._task, description=self.label)
            room = self._progress.console.width - self._fixed_width()
        stats = next((c for c in choices if room - len(c) >= _BAR_MIN), "")
        self._bar.bar_width = max(_BAR_MIN, min(_BAR_MAX, room - len(stats)))
        return stats

    def update(self, record: dict[str, Any], completed: int | None = None) -> None:
        """Show one finished episode; `completed` is the count of finished episodes
        (default: the record's episode + 1; a population counts all its seeds')."""
        self.window.append(record["return"])
        if self._progress is None:
            return
        elapsed = time.perf_counter() - self._t0
        rate = (record["env_steps"] - self._steps0) / max(elapsed, 1e-9)
        average = sum(self.window) / len(self.window)
        stats = self._fit(
            f"return {record['return']:8.1f}  avg50 {average:8.1f}  "
            f"{record['stage']:<6}  {rate:6.0f} steps/s",
            f"return {record['return']:.1f}  avg50 {average:.1f}",
            f"avg50 {average:.1f}")
        done = record["episode"] + 1 if completed is None else completed
        self._progress.update(self._task, completed=done, stats=stats)

    def __exit__(self, *exc) -> None:
        if self._progress is not None:
            self._progress.stop()
