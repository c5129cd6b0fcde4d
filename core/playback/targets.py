"""Target sources the playback engine steps: a motion, live mirroring, a hold pose.

Every source gives, once per tick, the robot joint targets it wants in
robot-profile joint order (degrees), NaN for a joint it has no opinion on (the
safety layer then holds that joint where it is). Sources are stepped only by
the engine thread; :class:`LiveTargets` is the one object written from another
thread (a skeleton source), so it carries its own lock.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class TargetSource(Protocol):
    """Something the engine steps once per tick."""

    def next(self, dt: float) -> np.ndarray:
        """Advance by ``dt`` seconds; targets shape (n_joints,), degrees, NaN = hold."""
        ...

    @property
    def finished(self) -> bool:
        """True when a play-once source has reached its end."""
        ...


class HoldTargets:
    """A constant pose (NaN entries hold wherever the joint is).

    Parameters
    ----------
    pose_deg : ndarray, shape (n_joints,)
    """

    kind = "hold"

    def __init__(self, pose_deg: np.ndarray):
        self.pose = np.array(pose_deg, dtype=np.float64)
        self.pose.setflags(write=False)

    def next(self, dt: float) -> np.ndarray:
        return self.pose

    @property
    def finished(self) -> bool:
        return False


@dataclass(frozen=True)
class LiveSample:
    """The latest live targets and when they arrived.

    ``timestamp`` is on ``time.monotonic`` (the engine's watchdog clock);
    ``seq`` counts every :meth:`LiveTargets.put`; ``fresh_timestamp`` is the
    arrival of the newest sample with at least one finite target (an all-NaN
    pose is "tracking lost": it does not feed the watchdog).
    """

    targets_deg: np.ndarray
    timestamp: float
    seq: int
    fresh_timestamp: float | None = None


class LiveTargets:
    """Thread-safe box for live robot targets (mirroring).

    A skeleton source thread calls :meth:`put` with each new retargeted pose;
    the engine reads only the latest with :meth:`latest` each tick, so a fast
    source never queues up and a slow one trips the watchdog.

    Parameters
    ----------
    n_joints : int
        Length of every pose put in.
    """

    def __init__(self, n_joints: int):
        self.n_joints = int(n_joints)
        self._lock = threading.Lock()
        self._sample: LiveSample | None = None
        self._seq = 0
        self.dropped = 0   # puts refused for a wrong shape

    def put(self, targets_deg: np.ndarray, timestamp: float | None = None) -> bool:
        """Store the newest pose, shape (n_joints,); NaN entries mean "hold that joint".

        Returns False (and counts it in :attr:`dropped`) for a wrong shape.
        ``timestamp`` defaults to ``time.monotonic()`` now.
        """
        a = np.array(targets_deg, dtype=np.float64).reshape(-1)
        if a.shape != (self.n_joints,):
            with self._lock:
                self.dropped += 1
            return False
        a.setflags(write=False)
        ts = time.monotonic() if timestamp is None else float(timestamp)
        any_finite = bool(np.isfinite(a).any())
        with self._lock:
            self._seq += 1
            prev = self._sample
            fresh = ts if any_finite else (None if prev is None else prev.fresh_timestamp)
            self._sample = LiveSample(a, ts, self._seq, fresh)
        return True

    def latest(self) -> LiveSample | None:
        """The newest sample, or None before the first put."""
        with self._lock:
            return self._sample


class MirrorTargets:
    """Engine-side source reading a :class:`LiveTargets` box."""

    kind = "mirror"

    def __init__(self, box: LiveTargets):
        self.box = box
        self._nan = np.full(box.n_joints, np.nan)

    def next(self, dt: float) -> np.ndarray:
        s = self.box.latest()
        return self._nan if s is None else s.targets_deg

    def last_timestamp(self) -> float | None:
        """Arrival time (``time.monotonic``) of the newest sample with a finite target, None before any."""
        s = self.box.latest()
        return None if s is None else s.fresh_timestamp

    @property
    def finished(self) -> bool:
        return False


class PlayerTargets:
    """Adapter from a motion player (``step(dt)``, ``finished``) to a target source.

    Parameters
    ----------
    player : object
        A :class:`core.upg.player.MotionPlayer` or anything with ``step(dt) ->
        ndarray (n_joints,)`` degrees and a ``finished`` attribute; its optional
        ``set_amplitude/set_tempo/set_offset`` receive live modulation.
    name : str
        Shown in the engine state.
    """

    kind = "play"

    def __init__(self, player: Any, name: str = "motion"):
        self.player = player
        self.name = name

    def next(self, dt: float) -> np.ndarray:
        return np.asarray(self.player.step(dt), dtype=np.float64)

    @property
    def finished(self) -> bool:
        return bool(getattr(self.player, "finished", False))


class CriticallyDampedBlend:
    """Smooth hand-over from a frozen pose to a new source's output.

    The blend weight ``w`` follows ``w'' = -(b^2/4)(w - 1) - b w'`` from
    ``w = 0, w' = 0`` (the discrete UPG part's critically damped dynamics, on a
    0 -> 1 weight), so the output ``from + w (target - from)`` leaves the
    current pose with zero velocity and joins the new source without
    overshoot. The blend ends when ``1 - w`` is below ``done_at``.

    Parameters
    ----------
    from_deg : ndarray, shape (n_joints,)
        The pose commanded when the switch happened.
    settle_s : float
        Time to reach 99 % (``b = 2 * 6.64 / settle_s``).
    """

    def __init__(self, from_deg: np.ndarray, settle_s: float = 1.0, done_at: float = 1e-3):
        if not settle_s > 0:
            raise ValueError(f"settle_s must be positive, got {settle_s!r}")
        self.from_deg = np.array(from_deg, dtype=np.float64)
        self.b = 2.0 * 6.64 / settle_s
        self.w = 0.0
        self.wd = 0.0
        self.done_at = done_at

    @property
    def done(self) -> bool:
        return 1.0 - self.w < self.done_at

    def apply(self, target_deg: np.ndarray, dt: float) -> np.ndarray:
        """Advance the weight by ``dt`` and mix; NaN targets fall back to the frozen pose."""
        # Sub-stepped semi-implicit Euler: stable for any b * dt the engine uses.
        n = max(1, int(np.ceil(dt * self.b / 0.2)))
        h = dt / n
        for _ in range(n):
            self.wd += h * (-(self.b ** 2 / 4.0) * (self.w - 1.0) - self.b * self.wd)
            self.w += h * self.wd
        w = min(max(self.w, 0.0), 1.0)
        tgt = np.where(np.isfinite(target_deg), target_deg, self.from_deg)
        # A joint held at NaN before the switch has no frozen value: take the target.
        frm = np.where(np.isfinite(self.from_deg), self.from_deg, tgt)
        return frm + w * (tgt - frm)
