"""What every benchmark prints: the machine it ran on, and whether a target was met."""

from __future__ import annotations

import os
import platform
from importlib.metadata import version


def machine_line() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"machine: {cpu}, {os.cpu_count()} logical CPUs, load {load:.2f}; "
        f"Python {platform.python_version()}, numpy {version('numpy')}, numba {version('numba')}"
    )


def verdict(met: bool) -> str:
    """The last word of a target line."""
    return "ok" if met else "MISSED"
