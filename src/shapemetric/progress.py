"""Progress bars on a terminal; silent when asked or when stderr is not a terminal."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: int, desc: str, enabled: bool, unit: str = "pt") -> tqdm:
    """A tqdm bar on stderr, disabled unless ``enabled`` and stderr is a terminal."""
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        leave=False,
        disable=not (enabled and sys.stderr.isatty()),
    )
