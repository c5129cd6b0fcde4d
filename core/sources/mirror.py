"""Real-time imitation: skeleton source -> live angles -> retargeting -> the engine's mirror mode.

::

    source thread ──frames──> FrameBuffer ──drain──> Mirror thread
        LiveRetargeter (the robot's arm chains, One Euro, speed bound; the default)
          or LiveAngleTracker (glitch hold + One Euro) -> profile.retarget_frame ("geometric")
        -> clutch ramp  ->  LiveTargets.put  ->  engine (mirror mode, 100 Hz)
        -> SafetyLayer (watchdog, limits, velocity clamp)  ->  sinks

Every frame goes through the tracker (the filter needs every sample); only
the newest targets are put in the engine's :class:`LiveTargets` box.

**Tracking loss.** A lost frame (no valid joint, or no angle a robot joint
depends on) puts an all-NaN pose, which does not refresh the box; a silent
source puts nothing. Either way the engine's watchdog sees stale targets:
after ``watchdog_s`` it holds, after a further ``watchdog_ease_after_s`` it
eases to the rest pose, and when tracking comes back it blends back in.

**Clutch** (no gesture needed). :meth:`Mirror.disengage` freezes the robot:
the engine holds its commanded pose (no watchdog while disengaged).
:meth:`Mirror.engage` puts the engine back into mirror mode and ramps the
targets from the pose commanded at that moment toward the live pose at no
more than ``engage_speed_dps`` per joint (and 80 % of each joint's own speed
limit); once the ramp has caught up (every joint within ``engaged_within_deg``)
the live pose passes straight through. The ramp is advanced on time, at
least every ``ramp_step_s`` (each step at most two such periods' worth, so a
delayed thread slows the ramp rather than jumping), so the robot moves
smoothly even when frames come at 30 Hz; ramp steps keep the last real frame's arrival time, so they
never hide a tracking loss from the watchdog. :attr:`Mirror.clutch` is
``"disengaged"``, ``"engaging"`` or ``"engaged"``.

**A frame that cannot be tracked** (a rig whose arm joints are not recognised,
a tracker failure) stops the mirroring: :attr:`Mirror.error` keeps the
exception (from the mirror thread or, inline, the source thread), no further
targets are put, and the engine's watchdog holds and then rests the robot.
The callers (``mirror``, ``game --mode free``) end the run and print it.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

import numpy as np

from core.capture.live import LiveAngleTracker
from core.capture.live_robot import LiveRetargeter  # loads its kernels at import, before any engine runs
from core.errors import UPGError
from core.playback.targets import LiveTargets
from core.robot import RobotProfile
from core.sources.base import ReceivedFrame, SkeletonSource
from core.trajectory import HUMAN_ANGLES

DISENGAGED, ENGAGING, ENGAGED = "disengaged", "engaging", "engaged"


class MirrorError(UPGError):
    """The mirror could not start (the engine refused mirror mode, e.g. e-stop latched)."""


class Mirror:
    """Drive a playback engine's mirror mode from a live skeleton source.

    Parameters
    ----------
    source : SkeletonSource
        Opened (or opened by :meth:`start`); the mirror drains it.
    profile : RobotProfile
        The engine's robot.
    engine : PlaybackEngine
        Started by the caller; the mirror only sends it commands.
    engage_speed_dps : float
        Clutch ramp speed (degrees per second).
    engaged_within_deg : float
        The ramp ends when every driven joint is this close to the live pose.
    ramp_step_s : float
        Longest time between two ramp steps while engaging.
    tracker_options : dict, optional
        Keyword arguments of the live tracker (One Euro settings ...): a
        :class:`~core.capture.live_robot.LiveRetargeter` when the profile
        retargets by its arm chains (the default), else a :class:`LiveAngleTracker`.
    on_put : callable ``(received_at) -> None``, optional
        Called after each put of new targets (e.g. to wake an arrival-synced engine).
    inline : bool
        Track each frame in the source's own thread (a frame hook) instead of
        handing it to the mirror thread: one thread hand-over less between a
        packet and the servo write. The mirror thread then only steps the
        clutch ramp and empties the buffer.
    """

    def __init__(self, source: SkeletonSource, profile: RobotProfile, engine, engage_speed_dps: float = 45.0,
                 engaged_within_deg: float = 0.5, ramp_step_s: float = 0.005,
                 tracker_options: dict | None = None, on_put: Callable[[float], None] | None = None,
                 inline: bool = False):
        if not engage_speed_dps > 0:
            raise ValueError(f"engage_speed_dps must be positive, got {engage_speed_dps!r}")
        self.source = source
        self.profile = profile
        self.engine = engine
        self.live = LiveTargets(len(profile.joints))
        self.engage_speed = np.minimum(float(engage_speed_dps), 0.8 * profile.max_speed_dps)
        self.engaged_within_deg = float(engaged_within_deg)
        self.ramp_step_s = float(ramp_step_s)
        self._tracker_options = dict(tracker_options or {})
        self._tracker: LiveAngleTracker | LiveRetargeter | None = None
        self._tracker_joint_set = None
        self._on_put = on_put
        self.inline = bool(inline)
        self._work = threading.Lock()      # tracker and output: mirror thread vs. an inline source thread
        self._driven = np.array([src is not None for src in profile.source_map()])
        self._lock = threading.Lock()
        self._clutch = DISENGAGED
        self._ramp: np.ndarray | None = None
        self._ramp_t = 0.0
        self._live_pose: np.ndarray | None = None     # newest retargeted live pose (NaN where unknown)
        self._live_at: float | None = None           # its frame's arrival
        self._fresh = False                          # a new live pose since the last put
        #: ``time.monotonic()`` when the clutch ramp last caught up (None before).
        self.engaged_at: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # counters (mirror thread)
        self.frames = 0
        self.lost_frames = 0
        self.puts = 0
        self.tracker_resets = 0
        self.error: BaseException | None = None

    # --- lifecycle --------------------------------------------------------------------
    def start(self, engage: bool = True) -> "Mirror":
        """Open the source if needed, start the mirror thread, and (by default) engage."""
        if self._thread is not None:
            raise MirrorError("mirror already started")
        if not self.source.running and not self.source.finished:
            self.source.open()
        if self.inline:
            self.source.add_frame_hook(self._inline_frame)
        self._thread = threading.Thread(target=self._run, name="mirror", daemon=True)
        self._thread.start()
        if engage:
            self.engage()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the mirror thread (the engine keeps running; the caller decides what it does next)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def __enter__(self) -> "Mirror":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # --- clutch -------------------------------------------------------------------------
    @property
    def clutch(self) -> str:
        """``"disengaged"``, ``"engaging"`` or ``"engaged"``."""
        return self._clutch

    def engage(self, timeout: float = 5.0) -> None:
        """Follow the performer again, ramping from the pose the robot is commanded now.

        Raises
        ------
        MirrorError
            The engine refused mirror mode (e.g. its emergency stop is latched).
        """
        try:
            self.engine.mirror(self.live).result(timeout)
        except UPGError as exc:
            raise MirrorError(f"cannot engage the mirror: {exc}") from exc
        with self._lock:
            self._ramp = np.array(self.engine.state.commanded_deg, dtype=np.float64)
            self._ramp_t = time.monotonic()
            self._clutch = ENGAGING

    def disengage(self, timeout: float = 5.0) -> None:
        """Freeze: the robot holds the pose commanded now; frames keep being tracked."""
        with self._lock:
            self._clutch = DISENGAGED
            self._ramp = None
        self.engine.hold().result(timeout)

    # --- the mirror thread --------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set() and self.error is None:
                wait = self.ramp_step_s if self._clutch == ENGAGING else 0.05
                self.source.wait(wait)
                batch = self.source.drain()
                with self._work:
                    if batch and not self.inline:     # inline: the hook tracked them already
                        self._track(batch)
                    self._output()
                if self.source.finished and not len(self.source.buffer):
                    self._stop.wait(0.05)
        except BaseException as exc:  # noqa: BLE001 - kept for the caller; the watchdog protects the robot
            self.error = exc

    def _new_tracker(self, joint_set):
        """The live path of the profile's retargeting method (the robot's arm chains by default)."""
        if self.profile.retarget_method == "chain" and self.profile.arms:
            return LiveRetargeter(self.profile, joint_set, **self._tracker_options)
        return LiveAngleTracker(joint_set, **self._tracker_options)

    def _inline_frame(self, item: ReceivedFrame) -> None:
        if self._stop.is_set() or self.error is not None:
            return
        try:
            with self._work:
                self._track([item])
                self._output()
        except BaseException as exc:  # noqa: BLE001 - the source thread would only count it: keep it for the caller
            self.error = exc

    def _track(self, batch: list[ReceivedFrame]) -> None:
        result: list[float] | np.ndarray | None = None
        for item in batch:
            frame = item.frame
            if self._tracker is None or frame.joint_set is not self._tracker_joint_set:
                self._tracker = self._new_tracker(frame.joint_set)
                self._tracker_joint_set = frame.joint_set
                self.tracker_resets += 1
            result = self._tracker.update_list(item.received_at, frame.positions)
            self.frames += 1
        assert result is not None
        last = batch[-1]
        if isinstance(self._tracker, LiveRetargeter):
            pose = np.array(result, dtype=float)  # robot joints, solved on the robot's arm chains
            pose[~self._driven] = math.nan          # joints nothing drives: held, as angle by angle
        else:
            pose = self.profile.retarget_frame(dict(zip(HUMAN_ANGLES, result)), method="geometric")
        if not np.isfinite(pose[self._driven]).any():
            # Tracking lost: nothing the robot follows is known. All-NaN does not feed the watchdog.
            self.lost_frames += 1
            pose = np.full(len(pose), math.nan)
        with self._lock:
            self._live_pose = pose
            self._live_at = last.received_at
            self._fresh = True

    def _output(self) -> None:
        with self._lock:
            clutch, pose, at = self._clutch, self._live_pose, self._live_at
            fresh = self._fresh
            self._fresh = False
            if pose is None or clutch == DISENGAGED:
                return
            if clutch == ENGAGING:
                now = time.monotonic()
                # Capped per step: if this thread was held up, the ramp slows down instead of jumping.
                step = self.engage_speed * min(now - self._ramp_t, 2.0 * self.ramp_step_s)
                self._ramp_t = now
                ramp = self._ramp
                known = np.isfinite(pose)
                ramp = np.where(known, ramp + np.clip(np.where(known, pose, ramp) - ramp, -step, step), ramp)
                self._ramp = ramp
                if known[self._driven].any() and np.all(np.abs(ramp - pose)[known] <= self.engaged_within_deg):
                    self._clutch = ENGAGED
                    self._ramp = None
                    self.engaged_at = now
                out = ramp if known.any() else pose
            else:
                if not fresh:
                    return
                out = pose
        self.live.put(out, timestamp=at)
        self.puts += 1
        if self._on_put is not None and at is not None:
            self._on_put(at)

    # --- reading ------------------------------------------------------------------------
    def status(self) -> dict:
        """Counters and clutch state (JSON-safe)."""
        return {"clutch": self._clutch, "frames": self.frames, "lost_frames": self.lost_frames,
                "puts": self.puts, "tracker_resets": self.tracker_resets,
                "source": self.source.stats().summary()}
