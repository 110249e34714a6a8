"""A per-sonar filter against false echoes and lost echoes: confirmed echoes only.

A spurious short echo rarely repeats on the same sonar, and a lost echo rarely repeats many
times, while a real surface stays put within centimetres from one 50 ms period to the next.
So, per sonar, the filter keeps its last ``window`` readings and reports the most recent echo
that another echo in the window confirms (within ``tol_m``), or ``inf`` when none is confirmed.
An isolated spike is never reported; a surface that appears is reported one period late; up
to ``window - 2`` lost echoes in a row are bridged, and a surface that vanishes is dropped as
many periods late. (A plain median of three would need two echoes in three readings and so
turn 30 % losses into 22 %; the median of the echoes alone would let every spike through
where the sonar otherwise hears nothing, as in the open room.)
"""

from __future__ import annotations

import numpy as np


class ConfirmedEcho:
    """Feed each ring reading (S,) to ``__call__``; it returns the filtered reading."""

    def __init__(self, window: int = 4, tol_m: float = 0.1):
        if window < 2:
            raise ValueError("window must hold at least 2 readings")
        self.window, self.tol = window, tol_m
        self._last: list[np.ndarray] = []

    def __call__(self, ranges: np.ndarray) -> np.ndarray:
        self._last = [*self._last[-(self.window - 1) :], np.array(ranges, dtype=float)]
        w = np.stack(self._last)  # (n, S), oldest first
        with np.errstate(invalid="ignore"):  # inf - inf
            close = np.abs(w[:, None, :] - w[None, :, :]) < self.tol  # (n, n, S)
        close &= ~np.eye(len(w), dtype=bool)[:, :, None]
        confirmed = close.any(axis=1)  # (n, S): echo i has a partner
        out = np.full(w.shape[1], np.inf)
        for i in range(len(w)):  # oldest to newest: the newest confirmed echo wins
            out = np.where(confirmed[i], w[i], out)
        return out


class NoFilter:
    def __call__(self, ranges: np.ndarray) -> np.ndarray:
        return np.asarray(ranges, dtype=float)


def make_sonar_filter(kind: str):
    """``confirmed`` or ``none``."""
    return ConfirmedEcho() if kind == "confirmed" else NoFilter()
