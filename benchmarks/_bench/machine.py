"""What the benchmark scripts record about the machine they ran on."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def cores() -> int:
    """The cores this process may use (its CPU affinity where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def describe() -> str:
    """The machine line of a result page: CPU model, cores and architecture."""
    return f"{cpu_model()}, {cores()} cores, {platform.machine()}"


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, as a page prints them ("1.23, 0.98, 0.75")."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())
