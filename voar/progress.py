"""A progress bar on stderr for long optimisations (rich): generation, best functional
coverage, evaluations per second and time left."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn


class OptimizerProgress:
    """Context manager; pass ``update`` as the archipelago's ``progress`` callback."""

    def __init__(self, label: str = "optimising", enabled: bool = True):
        self.enabled = enabled
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("gen {task.completed:.0f}/{task.total:.0f}"),
            TextColumn("best functional {task.fields[coverage]}"),
            TextColumn("{task.fields[rate]} eval/s"),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            console=Console(file=sys.stderr),
            transient=False,
            disable=not enabled,
        )
        self._label = label
        self._task = None

    def __enter__(self) -> "OptimizerProgress":
        self._progress.__enter__()
        self._task = self._progress.add_task(self._label, total=1, coverage="-", rate="-")
        return self

    def __exit__(self, *exc) -> None:
        self._progress.__exit__(*exc)

    def update(self, done: int, total: int, islands, elapsed_s: float) -> None:
        coverage = max((i.history[-1]["best_functional_coverage"] for i in islands if i.history), default=None)
        evaluations = sum(i.evaluations for i in islands)
        self._progress.update(
            self._task,
            completed=done,
            total=total,
            coverage="-" if coverage is None else f"{100 * coverage:.1f}%",
            rate=f"{evaluations / elapsed_s:,.0f}" if elapsed_s > 0 else "-",
        )


class StageProgress:
    """A progress bar for work in named stages (``voar simulate``): one task line per stage."""

    def __init__(self, enabled: bool = True):
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.0f}/{task.total:.0f}"),
            TimeElapsedColumn(),
            console=Console(file=sys.stderr),
            transient=False,
            disable=not enabled,
        )
        self._task = None

    def __enter__(self) -> "StageProgress":
        self._progress.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._progress.__exit__(*exc)

    def stage(self, name: str, total: int = 1) -> None:
        """Start a stage of ``total`` steps (the previous one is left as it ended)."""
        self._task = self._progress.add_task(name, total=max(int(total), 1))

    def update(self, done: int) -> None:
        if self._task is not None:
            self._progress.update(self._task, completed=done)
