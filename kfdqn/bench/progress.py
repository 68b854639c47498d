"""The bench's progress on stderr: runs done, running and left.

On a terminal, one live rich line with a bar. Elsewhere (a log file of a bench left
running for hours under nohup) a live line would only appear at the end, so each run
that starts or finishes prints one plain, timestamped line instead.
"""

from __future__ import annotations

import time

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from kfdqn.bench.backends import JobResult
from kfdqn.bench.plan import RunJob


class BenchProgress:
    def __init__(self, total: int, already_done: int, enabled: bool) -> None:
        self.total = total
        self.done = already_done
        self.failed = 0
        self.running: dict[str, float] = {}
        self.enabled = enabled
        self._console = None
        self._live = None
        self._task = None

    def status(self) -> str:
        left = self.total - self.done - len(self.running)
        text = f"{self.done}/{self.total} done, {len(self.running)} running, {left} left"
        if self.failed:
            text += f", {self.failed} failed"
        return text

    def __enter__(self) -> BenchProgress:
        if not self.enabled:
            return self

        self._console = Console(stderr=True)
        if self._console.is_terminal:
            self._live = Progress(
                TextColumn("[bold]bench[/bold]"), BarColumn(),
                TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                console=self._console, transient=False)
            self._live.__enter__()
            self._task = self._live.add_task("bench", total=self.total,
                                             completed=self.done, status="")
            self._refresh()
        else:
            self._line(f"{self.total} runs, {self.done} already finished")
        return self

    def __exit__(self, *exc) -> None:
        if self._live is not None:
            self._refresh()
            self._live.__exit__(*exc)

    def started(self, job: RunJob) -> None:
        self.running[job.name] = time.perf_counter()
        if self._live is not None:
            self._refresh()
        else:
            self._line(f"started {job.name} · {self.status()}")

    def finished(self, result: JobResult) -> None:
        started = self.running.pop(result.job.name, time.perf_counter())
        seconds = time.perf_counter() - started
        self.done += getattr(result.job, "size", 1)  # a population counts its runs
        if result.error is not None:
            self.failed += 1
            self.note(f"[red]run {result.job.name} failed:[/red] {result.error}")
        if self._live is not None:
            self._refresh()
        else:
            outcome = "failed" if result.error is not None else "finished"
            self._line(f"{outcome} {result.job.name} in {seconds:,.0f} s · {self.status()}")

    def note(self, text: str) -> None:
        if self._console is not None:
            self._console.print(text)

    def _line(self, text: str) -> None:
        if self._console is not None:
            self._console.print(f"{time.strftime('%H:%M:%S')} bench: {text}",
                                highlight=False, soft_wrap=True)

    def _refresh(self) -> None:
        if self._live is None:
            return
        status = self.status()
        if self.running:
            status += f" · {', '.join(list(self.running)[:4])}"
        self._live.update(self._task, completed=self.done, status=status)
