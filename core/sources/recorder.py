"""Recording from any live source into a skeleton clip, a file or a motion library.

Frame times are arrival times (``received_at``) relative to the first frame,
the one clock every live source shares. Lost tracking is kept, not hidden:
frames with no valid joint stay in the clip (all joints invalid) and
``clip.meta["lost_spans"]`` lists each run of them as ``[start_s, end_s]``
(times of its first and last lost frame), with ``lost_frames`` their indices.
A gap in arrivals longer than ``gap_s`` (the source went silent, also at
the end of the recording unless the source itself ended) is recorded as one
lost frame just after the last frame before it, so silence is a lost span too. Frames of another joint set than the first one are dropped
(counted in ``meta["dropped_other_joint_set"]``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from core.errors import UPGError
from core.skeleton import JointSet, SkeletonClip
from core.sources.base import SkeletonSource

#: Arrival gaps longer than this count as lost tracking (seconds).
DEFAULT_GAP_S = 0.5


class RecordError(UPGError):
    """Nothing was recorded, or the recording cannot be written where asked."""


def lost_spans(times: np.ndarray, lost: np.ndarray) -> list[list[float]]:
    """Runs of lost frames as ``[first_time, last_time]`` pairs.

    Parameters
    ----------
    times : ndarray, shape (n_frames,)
    lost : ndarray of bool, shape (n_frames,)
    """
    spans: list[list[float]] = []
    start = None
    for i, is_lost in enumerate(lost):
        if is_lost and start is None:
            start = i
        if not is_lost and start is not None:
            spans.append([float(times[start]), float(times[i - 1])])
            start = None
    if start is not None:
        spans.append([float(times[start]), float(times[-1])])
    return spans


class Recorder:
    """Collect a source's frames in a background thread.

    Parameters
    ----------
    source : SkeletonSource
        Opened by :meth:`start` if it is not running yet.
    autosave_dir : str or Path, optional
        Keep a crash-safe copy there (:class:`core.io.library.autosave.RecordingAutosaver`).
    autosave_interval_s : float
    name : str
        Proposed motion name (autosave header, library entry).
    gap_s : float
        Arrival gap that counts as lost tracking.
    """

    def __init__(self, source: SkeletonSource, autosave_dir: str | Path | None = None,
                 autosave_interval_s: float = 2.0, name: str = "recording", gap_s: float = DEFAULT_GAP_S):
        self.source = source
        self.autosave_dir = autosave_dir
        self.autosave_interval_s = float(autosave_interval_s)
        self.name = name
        self.gap_s = float(gap_s)
        self.autosaver = None
        self.joint_set: JointSet | None = None
        self._times: list[float] = []
        self._positions: list[np.ndarray] = []
        self._valid: list[np.ndarray] = []
        self._t0: float | None = None
        self._last_arrival: float | None = None
        self.dropped_other_joint_set = 0
        self.silent_gaps = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def start(self) -> "Recorder":
        if not self.source.running and not self.source.finished:
            self.source.open()
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self.source.wait(0.05)
                for item in self.source.drain():
                    self._add(item.frame.joint_set, item.received_at, item.frame.positions, item.frame.valid)
                if self.source.finished and not len(self.source.buffer):
                    break
        except BaseException as exc:  # noqa: BLE001 - reported by stop()
            self.error = exc

    def _add(self, js: JointSet, arrival: float, positions: np.ndarray, valid: np.ndarray) -> None:
        if self.joint_set is None:
            self.joint_set = js
            self._t0 = arrival
            if self.autosave_dir is not None:
                from core.io.library.autosave import RecordingAutosaver

                self.autosaver = RecordingAutosaver(self.autosave_dir, js, self.autosave_interval_s,
                                                    name=self.name, source=self.source.url)
        elif js is not self.joint_set:
            self.dropped_other_joint_set += 1
            return
        if self._last_arrival is not None and arrival - self._last_arrival > self.gap_s:
            # The source went silent: mark the silence as lost tracking.
            self.silent_gaps += 1
            self._append(self._last_arrival + 1e-3, np.full_like(positions, np.nan), np.zeros_like(valid))
        self._last_arrival = arrival
        self._append(arrival, positions, valid)

    def _append(self, arrival: float, positions: np.ndarray, valid: np.ndarray) -> None:
        t = arrival - (self._t0 or 0.0)
        with self._lock:
            if self._times and t <= self._times[-1]:
                t = self._times[-1] + 1e-6      # two frames taken off one datagram: keep times increasing
            self._times.append(t)
            self._positions.append(np.array(positions, dtype=np.float64))
            self._valid.append(np.array(valid, dtype=bool))
        if self.autosaver is not None:
            self.autosaver.append_arrays(t, positions, valid)

    @property
    def n_frames(self) -> int:
        return len(self._times)

    def stop(self, timeout: float = 2.0) -> SkeletonClip:
        """Stop recording; the clip of everything received.

        Raises
        ------
        RecordError
            No frame arrived (the message says from where).
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        last = self._last_arrival
        if last is not None and not self.source.finished and time.monotonic() - last > self.gap_s \
                and self._positions:
            # The source went silent before the end of the recording: that is lost tracking too.
            self.silent_gaps += 1
            self._append(last + 1e-3, np.full_like(self._positions[-1], np.nan), np.zeros_like(self._valid[-1]))
        if self.autosaver is not None:
            self.autosaver.flush()
        return self.clip()

    @property
    def t0(self) -> float | None:
        """Arrival time (``time.monotonic``) of the first recorded frame: the take's time 0."""
        return self._t0

    def wait_finished(self, timeout: float | None) -> bool:
        """Wait for a play-once source to end (True) or ``timeout``."""
        if self._thread is None:
            return False
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def clip(self) -> SkeletonClip:
        """Everything recorded so far, with ``meta`` listing the lost spans."""
        with self._lock:
            if not self._times or self.joint_set is None:
                raise RecordError(f"nothing was recorded from {self.source.url} "
                                  f"({self.source.stats().summary()})")
            times = np.array(self._times)
            positions = np.stack(self._positions)
            valid = np.stack(self._valid)
        lost = ~valid.any(axis=1)
        stats = self.source.stats()
        meta = {"format": "recording", "source_url": self.source.url, "name": self.name,
                "lost_frames": [int(i) for i in np.flatnonzero(lost)], "lost_spans": lost_spans(times, lost),
                "silent_gaps": self.silent_gaps, "dropped_other_joint_set": self.dropped_other_joint_set,
                "source_dropped": {"malformed": stats.dropped_malformed, "out_of_order": stats.dropped_out_of_order,
                                   "overflow": stats.dropped_overflow}}
        return SkeletonClip(joint_set=self.joint_set, times=times, positions=positions, valid=valid,
                            source=self.source.url, meta=meta)

    def discard_autosave(self) -> None:
        """Remove the autosave copy (call once the recording is safely saved)."""
        if self.autosaver is not None:
            self.autosaver.stop()
            self.autosaver.discard()


def save_recording(clip: SkeletonClip, out: str, name: str | None = None, sound=None) -> str:
    """Write a recording: ``.csv`` skeleton CSV, ``.txt`` MSR (Kinect v1 only),
    or ``LIB::NAME`` into a motion library (created if missing; a taken name gets a suffix).

    ``sound`` (a ``core.sound.soundtrack.Soundtrack`` recorded beside the take,
    aligned to it) becomes the library motion's soundtrack, or is written next
    to a file output as ``OUT.wav`` (atomically, as the recording is).

    Returns
    -------
    str
        Where it went (the file, or ``LIB::final name``).

    Raises
    ------
    RecordError, core.errors.LibraryError (a library that cannot be read or written)
    """
    from core.io.library.transfer import is_library_spec, parse_spec

    if is_library_spec(out):
        from core.io.library.library import Library
        from core.io.library.motion import Motion

        lib_path, motion_name = parse_spec(out)
        library = Library.open_or_create(lib_path)
        motion = Motion(name=motion_name, recording=clip, tags=["recording"])
        try:
            from core.capture.pipeline import clip_to_angles

            motion.trajectories["human"] = clip_to_angles(clip)
        except (UPGError, ValueError, KeyError):
            pass   # a skeleton without arms (or all lost): stored as a recording alone
        final = library.add(motion, on_clash="rename")
        if sound is not None:
            library.set_sound(final, sound)
        library.save()
        return f"{lib_path}::{final}"
    path = Path(out)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        # core.io.bvh.write_bvh needs joint rotations and a hierarchy; live frames carry positions only.
        raise RecordError(f"{out}: BVH output needs joint rotations and a skeleton hierarchy, which live frames "
                          "do not carry; write .csv (skeleton CSV) or LIB::NAME instead")
    if suffix == ".txt" and clip.joint_set.name != "kinect_v1":
        raise RecordError(f"{out}: MSR text holds Kinect v1 skeletons only (this source gives "
                          f"{clip.joint_set.name!r}); write .csv or LIB::NAME instead")
    if suffix not in (".csv", ".txt"):
        raise RecordError(f"{out}: unknown output type {suffix or '(none)'!r}; use .csv, .txt (MSR) or LIB::NAME")
    from core.io.formats import save_skeleton

    try:
        save_skeleton(clip, path)
        if sound is not None:
            from core.io.atomic import atomic_write_bytes

            atomic_write_bytes(path.with_suffix(".wav"), sound.data)
    except (OSError, ValueError) as exc:
        raise RecordError(f"{out}: cannot write the recording ({exc})") from None
    return str(path) if sound is None else f"{path} (sound: {path.with_suffix('.wav')})"


__all__ = ["Recorder", "RecordError", "save_recording", "lost_spans"]
