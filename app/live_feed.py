"""The live skeleton feed: a source thread turning frames into robot joint targets.

No Qt here. One daemon thread iterates a frame source (the demo performer, a
skeleton file replayed in real time, or a ``core.sources`` live source once it
exists), runs each frame through :class:`core.capture.live.LiveAngleTracker`
and the robot profile, and keeps only the *latest* sample in a box the GUI
polls with its own timer (never one Qt signal per frame). While recording it
also keeps every frame; while mirroring it feeds the engine's ``LiveTargets``.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np

from core.errors import UPGError
from core.robot import RobotProfile
from core.skeleton import SkeletonClip, SkeletonFrame, clip_from_frames

#: Source kinds offered in the selector, in order.
SOURCE_KINDS = ("demo", "file", "osc", "udp", "camera")
#: A feed without a frame for this long counts as "stalled".
STALE_AFTER_S = 0.5


class SourceUnavailable(UPGError):
    """A source kind that cannot be opened here (module missing, bad argument)."""


@dataclass(frozen=True)
class FeedSample:
    """The latest thing the feed saw.

    Attributes
    ----------
    frame : SkeletonFrame
        Positions (n_joints, 3) metres in the source's camera frame.
    human_deg : ndarray, shape (len(HUMAN_ANGLES),)
        Tracked human angles (NaN where invalid).
    robot_deg : ndarray, shape (n_robot_joints,)
        The same retargeted to the robot profile (NaN where unknown).
    wall_time : float
        ``time.monotonic()`` when it was processed.
    """

    frame: SkeletonFrame
    human_deg: np.ndarray
    robot_deg: np.ndarray
    wall_time: float


def _replay(clip: SkeletonClip, loop: bool = True) -> Iterator[SkeletonFrame]:
    """Replay a recorded clip in real time (looping; times keep increasing across the seam)."""
    start = time.monotonic()
    offset = 0.0
    t0 = float(clip.times[0])
    span = float(clip.times[-1] - t0) + (1.0 / clip.frame_rate if clip.frame_rate > 0 else 0.033)
    while True:
        for i in range(clip.n_frames):
            t = float(clip.times[i]) - t0 + offset
            delay = start + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            f = clip.frame(i)
            yield SkeletonFrame(joint_set=f.joint_set, time=t, positions=f.positions, valid=f.valid)
        if not loop:
            return
        offset += span


class _SourceFrames:
    """The frames of a running ``core.sources`` source (:func:`_drain`), with the source kept for its counters."""

    def __init__(self, source) -> None:
        self.source = source
        self._frames = _drain(source)

    def __iter__(self) -> "_SourceFrames":
        return self

    def __next__(self) -> SkeletonFrame:
        return next(self._frames)

    def close(self) -> None:
        self._frames.close()


def _drain(source) -> Iterator[SkeletonFrame]:
    """Frames of a running ``core.sources`` source as they arrive; closes it when the consumer stops."""
    try:
        while not source.finished:
            if source.buffer.wait(0.1):
                for item in source.buffer.drain():
                    yield item.frame
            else:
                yield None  # nothing arrived: let the feed thread check for stop
        if source.error is not None:
            raise source.error
    finally:
        source.close()


def _open_demo(argument: str) -> tuple[Iterator[SkeletonFrame], str]:
    """The demo through the core's registry, so the GUI takes every ``demo://`` option the CLI does.

    ``script=gestures`` (the game's scripted performer), ``noise``, ``rate``, ``loop``... A bare
    ``?key=value`` query is taken as a demo address; the demo loops unless ``loop=0``.
    """
    from core.sources.registry import open_source as open_registered

    url = argument.strip() or "demo://"
    if "://" not in url:
        url = "demo://" + url
    if not url.lower().startswith("demo://"):
        raise SourceUnavailable(f"demo source: {argument!r} is not a demo:// address (e.g. demo://?script=gestures)")
    try:
        source = open_registered(url)
    except UPGError as exc:
        raise SourceUnavailable(str(exc)) from None
    return _SourceFrames(source), source.url


def open_source(kind: str, argument: str = "") -> tuple[Iterator[SkeletonFrame], str]:
    """Frames of a source kind, paced in real time, and a label for the UI.

    Parameters
    ----------
    kind : str
        One of :data:`SOURCE_KINDS`.
    argument : str
        ``demo``: a ``demo://`` URL with any of the core's demo options (optional); ``file``: the
        skeleton file path, or a ``file://PATH?joint_map=MAP.toml&up=z`` address (options as for the core's sources);
        ``osc`` / ``udp``: ``host:port``; ``camera``: device index.

    Raises
    ------
    SourceUnavailable
        Unknown kind, or a live source whose module is not installed.
    """
    if kind == "demo":
        return _open_demo(argument)
    if kind == "file":
        if not argument:
            raise SourceUnavailable("file source: choose a skeleton file first")
        from core.io.formats import load_skeleton

        if argument.startswith("file://"):
            # The core's address, with its options (joint_map, up for BVH rigs; docs/sources.md).
            from core.sources.file import open_file_source
            from core.sources.registry import parse_source

            try:
                clip = open_file_source(parse_source(argument)).clip
            except UPGError as exc:
                raise SourceUnavailable(str(exc)) from None
        else:
            clip = load_skeleton(argument)
        return _replay(clip), str(argument)
    if kind in ("osc", "udp", "camera"):
        try:
            from core.sources import open_source as open_live
        except ImportError as exc:
            raise SourceUnavailable(f"{kind} source is not available ({exc}); use the demo or a file") from None
        url = argument if "://" in argument else f"{kind}://{argument}"
        try:
            source = open_live(url)
        except UPGError as exc:
            raise SourceUnavailable(str(exc)) from None
        return _SourceFrames(source), url
    raise SourceUnavailable(f"unknown source kind {kind!r}; choose one of {', '.join(SOURCE_KINDS)}")


class LiveFeed:
    """Runs one frame source in a thread; the GUI polls :meth:`latest`.

    Parameters
    ----------
    profile : RobotProfile
        Retargets the tracked human angles to robot joints.
    on_error : callable ``(message, detail)``, optional
        Called from the feed thread if the source fails (the app posts it to the GUI).
    """

    def __init__(self, profile: RobotProfile, on_error: Callable[[str, str], None] | None = None):
        self.profile = profile
        self.on_error = on_error
        self.kind = ""
        self.argument = ""
        self.label = ""
        self._lock = threading.Lock()
        self._latest: FeedSample | None = None
        self._recording: list[SkeletonFrame] | None = None
        #: Host time (time.monotonic) the take's first frame arrived (None before it).
        self.recording_t0: float | None = None
        self._arrivals: deque[float] = deque(maxlen=120)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.live_targets = None  # a core.playback.targets.LiveTargets while mirroring
        self._source = None

    def source_stats(self):
        """The live source's counters (:class:`core.sources.base.SourceStats`), or None (a file replay)."""
        source = self._source
        return source.stats() if source is not None else None

    # --- control (any thread; never blocks) -------------------------------------
    def start(self, kind: str = "demo", argument: str = "") -> None:
        """Switch to a source; raises SourceUnavailable before touching the running one."""
        frames, label = open_source(kind, argument)
        self.stop()
        self.kind, self.argument, self.label = kind, argument, label
        self._source = getattr(frames, "source", None)     # a live core source: its counters
        self._stop = threading.Event()
        with self._lock:
            self._latest = None
            self._arrivals.clear()
        self._thread = threading.Thread(target=self._run, args=(frames, self._stop), name=f"feed:{kind}",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Ask the thread to end after its current frame (no join: the GUI must not wait)."""
        self._stop.set()

    def join(self, timeout: float = 1.0) -> None:
        """Wait for the thread to end (shutdown only)."""
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive() and not self._stop.is_set()

    def start_recording(self) -> None:
        with self._lock:
            self._recording = []
            self.recording_t0 = None

    @property
    def recording(self) -> bool:
        return self._recording is not None

    def recorded_frames(self) -> int:
        with self._lock:
            return 0 if self._recording is None else len(self._recording)

    def stop_recording(self) -> SkeletonClip | None:
        """End the take; the clip recorded (times from 0), or None if fewer than 2 frames."""
        with self._lock:
            frames, self._recording = self._recording, None
        if not frames or len(frames) < 2:
            return None
        t0 = frames[0].time
        shifted = [SkeletonFrame(joint_set=f.joint_set, time=f.time - t0, positions=f.positions, valid=f.valid)
                   for f in frames]
        return clip_from_frames(shifted, source=self.label)

    # --- reading (GUI timer) ---------------------------------------------------
    def latest(self) -> FeedSample | None:
        return self._latest

    def frame_rate(self) -> float:
        """Frames per second over the last second of arrivals."""
        with self._lock:
            times = list(self._arrivals)
        now = time.monotonic()
        recent = [t for t in times if now - t <= 1.0]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / max(recent[-1] - recent[0], 1e-6)

    def tracking_state(self) -> str:
        """``off``, ``stalled`` (no frame lately), ``lost`` (last frame had no joint) or ``tracking``."""
        sample = self._latest
        if not self.running:
            return "off"
        if sample is None or time.monotonic() - sample.wall_time > STALE_AFTER_S:
            return "stalled"
        return "lost" if sample.frame.lost else "tracking"

    # --- feed thread -------------------------------------------------------------
    def _run(self, frames: Iterator[SkeletonFrame], stop: threading.Event) -> None:
        from core.capture.live import LiveAngleTracker
        from core.capture.live_robot import LiveRetargeter

        tracker = retargeter = tracked = None
        try:
            for frame in frames:
                if stop.is_set():
                    break
                if frame is None:
                    continue
                if tracker is None or frame.joint_set is not tracked:
                    tracked = frame.joint_set
                    tracker = LiveAngleTracker(frame.joint_set)
                    # The robot's targets come from the object `mirror` uses (the arm-chain solver,
                    # its One Euro filters and speed bound), so mirroring from the control room
                    # sends what `python -m core mirror` would; the human angles are for the panels.
                    retargeter = LiveRetargeter(self.profile, frame.joint_set)
                human = tracker.update(frame)
                robot = retargeter.update(frame)
                now = time.monotonic()
                sample = FeedSample(frame, human, robot, now)
                with self._lock:
                    self._latest = sample  # one reference assignment: readers never see half a sample
                    self._arrivals.append(now)
                    if self._recording is not None:
                        if not self._recording:
                            self.recording_t0 = now
                        self._recording.append(frame)
                live = self.live_targets
                if live is not None and np.isfinite(robot).any():
                    live.put(robot)
        except Exception as exc:  # a failing source must reach the user, not kill the process silently
            import traceback

            if self.on_error is not None:
                self.on_error(f"live source {self.label}: {exc}", traceback.format_exc())
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()  # a core.sources source releases its socket / camera here
