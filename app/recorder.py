"""The recorder: takes from the live feed and imported recordings become motions in the library.

The skeleton-to-angles work (about a second per take) runs in a worker; the
motion joins the library document, selected, when it is done.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QObject, Signal

from core.io.library import Library, Motion


class Recorder(QObject):
    """Parameters: the hub (errors, workers), the robot profile, the live feed, the library document.

    Signals
    -------
    recordingChanged(bool)
    """

    recordingChanged = Signal(bool)

    def __init__(self, hub, profile, feed, document, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._hub = hub
        self.profile = profile
        self.feed = feed
        self.document = document

    @property
    def recording(self) -> bool:
        return bool(self.feed.recording)

    def start_recording(self) -> None:
        self.feed.start_recording()
        self.recordingChanged.emit(True)
        self._hub.statusMessage.emit(f"recording from {self.feed.label}")

    def stop_recording(self) -> None:
        """End the take; its angles are computed in a worker, then it joins the library."""
        clip = self.feed.stop_recording()
        self.recordingChanged.emit(False)
        if clip is None:
            self._hub.report_error("record: the take has fewer than 2 frames (is the source running?)")
            return
        taken = set(self.document.library.names())
        k = 1
        while f"take {k}" in taken:
            k += 1
        name, profile = f"take {k}", self.profile

        def job(progress):
            from core.capture.pipeline import clip_to_angles

            human = clip_to_angles(clip)
            motion = Motion(name=name, recording=clip, robot_profile=profile.name, tags=["recorded"])
            motion.trajectories["human"] = human
            motion.trajectories["robot"] = profile.retarget(human)
            return motion

        self._hub.run_worker(job, f"record {name}", self.document.add_motion)

    def import_file(self, path: str | Path) -> None:
        """Import a recording (MSR, BVH, skeleton CSV) in a worker (the angles take a second)."""
        from core.io.library import import_recording

        profile = self.profile

        def job(progress):
            scratch = Library()
            motion = import_recording(scratch, path)
            motion.trajectories["robot"] = profile.retarget(motion.trajectories["human"])
            motion.robot_profile = profile.name
            return motion

        self._hub.run_worker(job, f"import {Path(str(path)).name}", self.document.add_motion)
