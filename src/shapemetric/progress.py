"""Progress of long work: a bar on a terminal, a plain line about every 10 s elsewhere (a log
file, a CI job), nothing when disabled; and, inside ``reporting(listener)``, every bar's
progress as a fraction to a listener (the app's status of a running job), and its end."""

from __future__ import annotations

import contextvars
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

#: the listener of the bars opened in this context: listener(stage, fraction in [0, 1])
_listener: contextvars.ContextVar[Callable[[str, float], None] | None] = contextvars.ContextVar(
    "progress_listener", default=None
)


@contextmanager
def reporting(listener: Callable[[str, float], None]) -> Iterator[None]:
    """Every progress bar opened inside (shown or not) also calls ``listener(stage,
    fraction)`` after each update: its description and its count over its total; and
    ``listener(stage, None)`` when it closes, so that a finished stage is not shown as still
    running. Bars opened in other threads (a pool's) do not inherit the listener."""
    token = _listener.set(listener)
    try:
        yield
    finally:
        _listener.reset(token)


class _Reported:
    """A bar that also tells the context's listener its fraction done."""

    def __init__(self, bar, total, desc: str, listener: Callable[[str, float], None]):
        self._bar, self._total, self._desc, self._listener = bar, total, desc, listener
        self._n = 0.0
        self._closed = False
        listener(desc, 0.0)

    def update(self, n=1) -> None:
        self._bar.update(n)
        self._n += n
        if self._total:
            self._listener(self._desc, min(1.0, self._n / self._total))

    def __getattr__(self, name):
        return getattr(self._bar, name)

    def __setattr__(self, name, value) -> None:  # e.g. ``bar.desc = ...`` reaches the bar
        if name.startswith("_"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._bar, name, value)

    def close(self) -> None:
        self._bar.close()
        if not self._closed:
            self._closed = True
            self._listener(self._desc, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: seconds between plain progress lines when stderr is not a terminal
LINE_INTERVAL = 10.0


class _Lines:
    """The tqdm calls the library uses (update, close, context manager), printing
    ``desc: n/total (p %), s elapsed`` at most every ``interval`` seconds."""

    def __init__(self, total, desc: str, unit: str, interval: float, clock=time.monotonic):
        self.total, self.desc, self.unit, self.interval = total, desc, unit, interval
        self.n = 0
        self._clock = clock
        self._start = self._last = clock()
        self._closed = False
        self._shown = None  # the count of the last line printed

    def update(self, n=1) -> None:
        self.n += n
        now = self._clock()
        if now - self._last >= self.interval:
            self._last = now
            self._write(now)

    def _write(self, now: float) -> None:
        done = f"{round(self.n):d}"
        if self.total:
            done += f"/{round(self.total):d} {self.unit} ({100 * self.n / self.total:.0f} %)"
        else:
            done += f" {self.unit}"
        print(f"{self.desc}: {done}, {now - self._start:.0f} s", file=sys.stderr, flush=True)
        self._shown = self.n

    def set_postfix_str(self, *args, **kwargs) -> None:
        pass

    def close(self) -> None:
        """A last line for work long enough to have printed one, so a log ends at 100 %."""
        if self._last > self._start and not self._closed and self._shown != self.n:
            self._write(self._clock())
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress_bar(total, desc: str, enabled: bool, unit: str = "pt", interval=LINE_INTERVAL):
    """A tqdm bar on stderr when ``enabled`` and stderr is a terminal; a plain progress line
    about every ``interval`` seconds when ``enabled`` and it is not; silent otherwise. Inside
    ``reporting`` the bar also tells its listener."""
    bar = _bar(total, desc, enabled, unit, interval)
    listener = _listener.get()
    return bar if listener is None else _Reported(bar, total, desc, listener)


def _bar(total, desc: str, enabled: bool, unit: str, interval):
    if enabled and not sys.stderr.isatty():
        return _Lines(total, desc, unit, interval)
    from tqdm import tqdm

    # whole counts, also when the work reports fractions of a unit
    if total:
        counts = "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} {unit} "
        bar_format = counts + "[{elapsed}<{remaining}]"
    else:
        bar_format = "{desc}: {n:.0f} {unit} [{elapsed}]"
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        bar_format=bar_format,
        file=sys.stderr,
        leave=False,
        disable=not enabled,
    )
