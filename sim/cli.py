"""What the command-line tools share: one-line errors with exit code 2, stopping on a signal
after the current step instead of dying in the middle of a write, and Markdown tables."""

from __future__ import annotations

import argparse
import signal
import sys

EXIT_BAD_INPUT = 2


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (exit 2) instead of usage + error."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def markdown_table(header: list[str], rows: list[list]) -> str:
    """A Markdown table: the header, the separator, one line per row (cells as given)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def fail(message: str) -> int:
    """Print ``error: message`` on stderr; returns the bad-input exit code."""
    print(f"error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


class StopOnSignal:
    """SIGINT and SIGTERM ask the run to stop after the current step (``stop()`` turns
    true) instead of killing it, so that the outputs are written; a second SIGINT stops at
    once. The previous handlers come back on exit."""

    def __init__(self):
        self.signum: int | None = None
        self._old: dict = {}

    def __call__(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame):
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signum = signum

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False
