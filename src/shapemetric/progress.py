"""Progress of long work: a bar on a terminal, a plain line about every 10 s elsewhere (a log
file, a CI job), nothing when disabled."""

from __future__ import annotations

import sys
import time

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
    about every ``interval`` seconds when ``enabled`` and it is not; silent otherwise."""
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
