"""Candidate goal changes of the structure search, and which of them the data can tell.

A candidate is a start time on the search grid with a ramp length
(:class:`Candidates`); :func:`observable` keeps those whose value the samples
can determine (their response is under way before the data ends, and seen).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.structure import StructureSettings

#: A change counts only if its ramp ends this many half-rise times (its step response half way up) before the data ends.
OBSERVE_END = 1.0


@dataclass
class Candidates:
    """Candidate goal changes: a start time and a ramp length each (index 0 is the first goal, at 0).

    Attributes
    ----------
    starts, lengths : ndarray, shape (C,)
    """

    starts: np.ndarray
    lengths: np.ndarray

    @property
    def ends(self) -> np.ndarray:
        return self.starts + self.lengths

    @classmethod
    def of(cls, duration: float, s: StructureSettings) -> "Candidates":
        """Every grid time with every ramp length of ``s`` (the first goal: at 0, no ramp)."""
        grid = np.arange(0.0, duration, s.goal_step_s)
        ramps = np.asarray(s.ramp_grid, dtype=np.float64)
        starts = np.repeat(grid[1:], ramps.size)
        lengths = np.tile(ramps, grid.size - 1)
        # slow drifts of the posture (a ramp over seconds) need no fine start grid: every 0.2 s
        slow = np.asarray(s.slow_ramp_grid, dtype=np.float64)
        coarse = grid[1:][::max(1, int(round(0.2 / s.goal_step_s)))]
        starts = np.concatenate([[0.0], starts, np.repeat(coarse, slow.size)])
        lengths = np.concatenate([[0.0], lengths, np.tile(slow, coarse.size)])
        order = np.lexsort((lengths, starts))
        return cls(starts[order], lengths[order])


def observable(cands: Candidates, times: np.ndarray, seen: np.ndarray, b: float) -> np.ndarray:
    """Candidate goal changes the data can tell the value of, shape (C,).

    A step response ``1 - (1 + x) e^-x`` (``x = b t / 2``) is half way at
    ``x = 1.678``: a change counts when its ramp has ended and its response
    reached half its height before the data ends, and some sample is seen
    while it rises (not only a gap of lost frames). Otherwise its goal would
    be a wild extrapolation.

    Parameters
    ----------
    cands : Candidates
    times : ndarray, shape (n,)
    seen : ndarray of bool, shape (n,)
        Samples where some scored joint is valid.
    b : float
    """
    half = 2 * 1.678 / b
    ok = cands.ends <= times[-1] - OBSERVE_END * half
    t_seen = times[seen]
    first = np.searchsorted(t_seen, cands.starts, side="left")
    after = np.where(first < t_seen.size, t_seen[np.minimum(first, t_seen.size - 1)], np.inf)
    return ok & (after <= cands.ends + half)
