"""Replay of a recorded clip as a live source, paced at its recorded rate (file:// and demo://)."""

from __future__ import annotations

import time

import numpy as np

from core.skeleton import SkeletonClip, SkeletonFrame
from core.sources.base import DEFAULT_CAPACITY, SkeletonSource


class ClipReplaySource(SkeletonSource):
    """Play a :class:`SkeletonClip` frame by frame at its recorded time stamps.

    Parameters
    ----------
    clip : SkeletonClip
    url : str
        Shown in messages and stored in recordings.
    loop : bool
        Start over at the end (times keep increasing across the seam by one
        median frame period); otherwise the source ends after the last frame
        (:attr:`finished` becomes True).
    rate : float
        Speed factor: 2.0 plays twice as fast (frame times are not rescaled:
        ``frame.time`` stays the clip's clock).
    """

    def __init__(self, clip: SkeletonClip, url: str, loop: bool = False, rate: float = 1.0,
                 capacity: int = DEFAULT_CAPACITY):
        super().__init__(url, capacity)
        if not rate > 0:
            raise ValueError(f"rate must be positive, got {rate!r}")
        self.clip = clip
        self.joint_set = clip.joint_set
        self.loop = bool(loop)
        self.rate = float(rate)
        self.meta = {"frames": clip.n_frames, "fps": clip.frame_rate, "loop": self.loop, "rate": self.rate}
        self.loops_done = 0

    def _run(self) -> None:
        clip = self.clip
        times = clip.times - clip.times[0]
        period = float(np.median(np.diff(times))) if clip.n_frames > 1 else 1.0 / 30.0
        span = float(times[-1]) + period
        start = time.monotonic()
        offset = 0.0
        while not self._stop.is_set():
            for i in range(clip.n_frames):
                due = start + (offset + times[i]) / self.rate
                delay = due - time.monotonic()
                # Event.wait, not sleep: close() interrupts the pause at once.
                if delay > 0 and self._stop.wait(delay):
                    return
                if self._stop.is_set():
                    return
                frame = SkeletonFrame(joint_set=clip.joint_set, time=float(clip.times[i] + offset),
                                      positions=clip.positions[i].copy(), valid=clip.valid[i].copy())
                self._accept(frame)
            self.loops_done += 1
            if not self.loop:
                return
            offset += span
