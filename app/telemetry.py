"""A fixed-size history of joint angles for the live plots (no Qt).

The GUI's frame timer appends one sample per tick and the plots read the whole
window back; nothing here is touched by another thread.
"""

from __future__ import annotations

import time

import numpy as np


class Telemetry:
    """Ring buffer of (time, demonstration, learned, commanded) joint angles.

    Parameters
    ----------
    n_joints : int
    capacity : int
        Samples kept (at 30 Hz, 600 is 20 s).
    """

    SERIES = ("demonstration", "learned", "commanded")

    def __init__(self, n_joints: int, capacity: int = 600):
        self.n_joints = int(n_joints)
        self.capacity = int(capacity)
        self._t = np.full(self.capacity, np.nan)
        self._data = np.full((3, self.capacity, self.n_joints), np.nan)
        self._next = 0
        self.count = 0

    def append(self, demonstration: np.ndarray, learned: np.ndarray, commanded: np.ndarray,
               t: float | None = None) -> None:
        """One sample; each array has shape (n_joints,) degrees (NaN where unknown)."""
        k = self._next
        self._t[k] = time.monotonic() if t is None else t
        self._data[0, k] = demonstration
        self._data[1, k] = learned
        self._data[2, k] = commanded
        self._next = (k + 1) % self.capacity
        self.count = min(self.count + 1, self.capacity)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """Oldest-first copy: times (n,) seconds relative to the newest sample, data (3, n, n_joints)."""
        n = self.count
        if n == 0:
            return np.empty(0), np.empty((3, 0, self.n_joints))
        idx = (np.arange(n) + (self._next - n)) % self.capacity
        t = self._t[idx]
        return t - t[-1], self._data[:, idx]
