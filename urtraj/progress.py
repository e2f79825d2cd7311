"""Progress bars of the long commands (tqdm): rate and ETA on stderr, only on a terminal.

:class:`Progress` is what a command creates once: it draws only when stderr is a terminal and
``--quiet`` was not given, so piped output and log files never see a bar. It turns the plain
callbacks of the lower layers into bars: :meth:`Progress.plan_callback` for
:func:`planner.plan.plan` (one bar per optimizer stage: iterations or generations and the
best duration so far), :meth:`Progress.stream_callback` for
:func:`drivers.stream.runner.run_trajectory` (approach, then samples sent) and
:meth:`Progress.steps` for a sequence of named steps (``urtraj demo``) and
:meth:`Progress.count_callback` for things that end in any order (a batch's plans).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

STAGE_NAMES = {"exact": "exact optimizer", "ga": "GA", "smooth": "smooth optimizer"}
STAGE_UNITS = {"exact": "it", "ga": "gen", "smooth": "it"}


def _best(seconds: float) -> str:
    return "-" if not math.isfinite(seconds) else f"{seconds:.3f} s"


class Progress:
    """The bars of one command.

    Args:
        quiet: draw nothing (``--quiet``).
        stream: where bars go (default ``sys.stderr``); bars are drawn only if it is a
            terminal.
    """

    def __init__(self, *, quiet: bool = False, stream: TextIO | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = not quiet and bool(isatty and isatty())
        self._bars: dict[str, Any] = {}

    def _bar(self, key: str, **kwargs: Any) -> Any:
        from tqdm import tqdm

        bar = self._bars.get(key)
        if bar is None:
            bar = tqdm(file=self.stream, dynamic_ncols=True, leave=False, **kwargs)
            self._bars[key] = bar
        return bar

    def _close(self, key: str) -> None:
        bar = self._bars.pop(key, None)
        if bar is not None:
            bar.close()

    def close(self) -> None:
        """Remove every bar still shown."""
        for key in list(self._bars):
            self._close(key)

    def print(self, text: str) -> None:
        """Print a line on stdout without tearing the bars (they are redrawn below it)."""
        if self._bars:
            from tqdm import tqdm

            tqdm.write(text, file=sys.stdout)
        else:
            print(text)

    def plan_callback(self) -> Callable[[str, int, int, float], None] | None:
        """A :data:`planner.optimize.ProgressCallback` drawing one bar per stage (None when
        disabled, so the planner does no extra work)."""
        if not self.enabled:
            return None

        def update(stage: str, done: int, total: int, best_s: float) -> None:
            bar = self._bar(
                f"plan:{stage}",
                total=total,
                desc=STAGE_NAMES.get(stage, stage),
                unit=STAGE_UNITS.get(stage, "it"),
            )
            bar.set_postfix_str(f"best {_best(best_s)}", refresh=False)
            bar.update(done - bar.n)  # draws at most every tqdm mininterval (0.1 s)
            if done >= total:  # drawn once at its end, also when the stage took less
                bar.refresh()
                self._close(f"plan:{stage}")

        return update

    def stream_callback(self, way: str) -> Callable[[str, int, int], None] | None:
        """A progress callback of :class:`drivers.stream.runner.RunOptions`: ``(phase, done,
        total)`` with phase ``approach`` or ``stream`` (None when disabled)."""
        if not self.enabled:
            return None

        def update(phase: str, done: int, total: int) -> None:
            key = f"stream:{way}"
            if phase == "approach":
                bar = self._bar(
                    key + ":approach",
                    total=None,
                    desc=f"{way}: approach",
                    bar_format="{desc} {elapsed}",
                )
                bar.refresh()
                return
            self._close(key + ":approach")
            bar = self._bar(key, total=total, desc=f"{way}: samples sent", unit="sample")
            bar.update(done - bar.n)
            if phase == "done":
                self._close(key)

        return update

    def count_callback(self, total: int, desc: str, unit: str) -> Callable[[str], None] | None:
        """A bar over ``total`` things done in any order (``urtraj plan --out-dir``'s plans):
        call it with a thing's name as each one ends (None when disabled)."""
        if not self.enabled:
            return None

        def update(name: str) -> None:
            bar = self._bar(f"count:{desc}", total=total, desc=desc, unit=unit)
            bar.set_postfix_str(name, refresh=False)
            bar.update(1)
            if bar.n >= total:
                self._close(f"count:{desc}")

        return update

    @contextmanager
    def steps(self, names: list[str], desc: str) -> Iterator[Callable[[str], None]]:
        """A bar over named steps; the context yields ``step(name)``, called as each starts."""
        if not self.enabled:
            yield lambda _name: None
            return
        bar = self._bar(f"steps:{desc}", total=len(names), desc=desc, unit="step")
        started: list[str] = []

        def step(name: str) -> None:
            if started:
                bar.update(1)
            started.append(name)
            bar.set_postfix_str(name, refresh=True)

        try:
            yield step
            if started:
                bar.update(1)
        finally:
            self._close(f"steps:{desc}")
