"""Progress of long optimisations on stderr: a bar on a terminal (rich), plain lines elsewhere.

Both show the generation, the best score (of the objective the run optimises) with its
network's functional coverage, evaluations per second, the time spent and the most left: the
time to the generation cap at the rate so far, which the stall rule or a time budget may cut.  Where stderr is a file, a pipe or a Ray job's log, ``ProgressLines`` prints
``voar-progress: ...`` lines at most every ``VOAR_PROGRESS_S`` seconds (environment, default 5;
0 = at every epoch) and always the last, which ``voar logs --follow``, ``tail -f`` and ``voar
jobs`` read.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TextIO

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from voar.errors import ConfigError

if TYPE_CHECKING:
    from voar.optimize.island import IslandState


def progress_line(done: int, total: int, islands: Sequence[IslandState], elapsed_s: float) -> str:
    """``voar-progress: 120/500 generations, best score 32,764 (functional coverage 93.1%), 1,234 eval/s, 12 s elapsed, up to 38 s left``."""
    best = best_row(islands)
    evaluations = sum(i.evaluations for i in islands)
    parts = [f"voar-progress: {done}/{total} generations"]
    if best is not None:
        parts.append(f"best score {best['best']:,.0f} (functional coverage {100 * best['best_functional_coverage']:.1f}%)")
    if elapsed_s > 0:
        parts.append(f"{evaluations / elapsed_s:,.0f} eval/s")
    parts.append(f"{elapsed_s:.0f} s elapsed")
    if 0 < done < total:
        parts.append(f"up to {elapsed_s * (total - done) / done:.0f} s left")
    return ", ".join(parts)


def best_row(islands: Sequence[IslandState]) -> dict | None:
    """The last history row of the island whose best network scores highest (None before any)."""
    rows = [i.history[-1] for i in islands if i.history]
    return max(rows, key=lambda row: row["best"], default=None)


def progress_interval_s() -> float:
    """``VOAR_PROGRESS_S`` (seconds between progress lines), 5 when unset."""
    text = os.environ.get("VOAR_PROGRESS_S", "").strip()
    if not text:
        return 5.0
    try:
        seconds = float(text)
    except ValueError:
        seconds = math.nan
    if not seconds >= 0.0:
        raise ConfigError(f"VOAR_PROGRESS_S is {text!r}: set it to the seconds between progress lines (0 = every epoch), or unset it.")
    return seconds


class ProgressLines:
    """``progress`` callback printing ``progress_line`` at most every ``interval_s``, and the last."""

    def __init__(
        self, say: Callable[[str], object] | None = None, interval_s: float | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._say = say or (lambda line: print(line, file=sys.stderr, flush=True))
        self._interval_s = progress_interval_s() if interval_s is None else interval_s
        self._clock = clock
        self._last: float | None = None

    def update(self, done: int, total: int, islands: Sequence[IslandState], elapsed_s: float) -> None:
        now = self._clock()
        if done < total and self._last is not None and now - self._last < self._interval_s:
            return
        self._last = now
        self._say(progress_line(done, total, islands, elapsed_s))


class OptimizerProgress:
    """Context manager; pass ``update`` as the archipelago's ``progress`` callback.

    A bar where stderr is a terminal, ``ProgressLines`` where it is not; nothing if not ``enabled``.
    """

    def __init__(self, label: str = "optimising", enabled: bool = True, stream: TextIO | None = None) -> None:
        self.enabled = enabled
        stream = sys.stderr if stream is None else stream
        self._lines = ProgressLines(lambda line: print(line, file=stream, flush=True)) if enabled and not stream.isatty() else None
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("gen {task.completed:.0f}/{task.total:.0f}"),
            TextColumn("best score {task.fields[score]} (functional {task.fields[coverage]})"),
            TextColumn("{task.fields[rate]} eval/s"),
            TimeElapsedColumn(),
            TextColumn("up to"),
            TimeRemainingColumn(),
            console=Console(file=stream),
            transient=False,
            disable=not enabled or self._lines is not None,
        )
        self._label = label
        self._task: Any = None  # rich's TaskID once the bar is up

    def __enter__(self) -> OptimizerProgress:
        self._progress.__enter__()
        self._task = self._progress.add_task(self._label, total=1, score="-", coverage="-", rate="-")
        return self

    def __exit__(self, *exc: Any) -> None:
        self._progress.__exit__(*exc)

    def update(self, done: int, total: int, islands: Sequence[IslandState], elapsed_s: float) -> None:
        if self._lines is not None:
            self._lines.update(done, total, islands, elapsed_s)
            return
        best = best_row(islands)
        evaluations = sum(i.evaluations for i in islands)
        self._progress.update(
            self._task,
            completed=done,
            total=total,
            score="-" if best is None else f"{best['best']:,.0f}",
            coverage="-" if best is None else f"{100 * best['best_functional_coverage']:.1f}%",
            rate=f"{evaluations / elapsed_s:,.0f}" if elapsed_s > 0 else "-",
        )


class StageProgress:
    """A progress bar for work in named stages (``voar simulate``): one task line per stage."""

    def __init__(self, enabled: bool = True) -> None:
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.completed:.0f}/{task.total:.0f}"),
            TimeElapsedColumn(),
            console=Console(file=sys.stderr),
            transient=False,
            disable=not enabled,
        )
        self._task: Any = None  # rich's TaskID once the bar is up

    def __enter__(self) -> StageProgress:
        self._progress.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._progress.__exit__(*exc)

    def stage(self, name: str, total: int = 1) -> None:
        """Start a stage of ``total`` steps (the previous one is left as it ended)."""
        self._task = self._progress.add_task(name, total=max(int(total), 1))

    def update(self, done: int) -> None:
        if self._task is not None:
            self._progress.update(self._task, completed=done)
