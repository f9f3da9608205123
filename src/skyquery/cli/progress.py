"""Progress bars for long CLI work (rich), written to stderr so stdout stays data."""

from __future__ import annotations

from collections.abc import Callable

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def progress_bar() -> Progress:
    """A rich progress bar on stderr; it hides itself when stderr is not a terminal."""
    console = Console(stderr=True)
    return Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        # Off a terminal (a pipe, a log, CI) a bar is only noise in front of the one
        # ``error:`` line or the data, so it is not drawn at all.
        disable=not console.is_terminal,
    )


def stage_ticker(bar: Progress) -> Callable[[str, int, int], None]:
    """A ``progress(stage, done, total)`` callback: one bar per stage, added when first seen.

    A total of 0 (not known yet) shows an indeterminate bar.
    """
    tasks: dict[str, TaskID] = {}

    def tick(stage: str, done: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=None)
        bar.update(tasks[stage], completed=done, total=total or None)

    return tick
