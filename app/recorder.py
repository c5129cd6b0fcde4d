"""The recorder: takes from the live feed and imported recordings become motions in the library.

The skeleton-to-angles work (about a second per take) runs in a worker; the
motion joins the library document, selected, when it is done.

With :attr:`Recorder.audio_input` set (``mic``, ``mic:DEVICE``, ``file:PATH``
or a phone's ``http://.../audio.wav``), a take also records the sound, on the
host clock, aligned to the take's first frame (:mod:`core.sound.take_audio`,
as ``core record --audio-input`` does); it becomes the motion's soundtrack.
An input that cannot be opened is reported and the take goes on without sound.
"""

from __future__ import annotations

import time
from pathlib import Path

from PySide6.QtCore import QObject, Signal

from core.errors import UPGError
from core.io.library import Library, Motion


class Recorder(QObject):
    """Parameters: the hub (errors, workers), the robot profile, the live feed, the library document.

    Signals
    -------
    recordingChanged(bool)
    rigNotRecognised(str, str)
        An imported BVH's arm joints were not recognised: the file and what was found
        (the joints, the nearest candidates per role). The library panel offers a joint map.
    """

    recordingChanged = Signal(bool)
    rigNotRecognised = Signal(str, str)

    def __init__(self, hub, profile, feed, document, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._hub = hub
        self.profile = profile
        self.feed = feed
        #: Sound recorded beside each take (None: none); see the module docstring.
        self.audio_input: str | None = None
        self._audio = None
        self._take = None
        self.document = document

    @property
    def recording(self) -> bool:
        return bool(self.feed.recording)

    def start_recording(self) -> None:
        heard = ""
        if self.audio_input:
            heard = self._start_audio(self.audio_input)
        self.feed.start_recording()
        self.recordingChanged.emit(True)
        self._hub.statusMessage.emit(f"recording from {self.feed.label}{heard}")

    def _start_audio(self, spec: str) -> str:
        from core.sound.inputs import open_audio_input
        from core.sound.take_audio import AudioTake

        try:
            audio = open_audio_input(spec)
            take = AudioTake(audio.samplerate)
            audio.add_listener(take.listener)
            audio.start()
        except Exception as exc:  # noqa: BLE001 - any input that fails to open: said, the take goes on
            self._hub.report_error(f"record: the sound input {spec!r} cannot be opened ({exc}); "
                                   "recording the skeleton without sound")
            return ""
        self._audio, self._take = audio, take
        return f" and {audio.name}"

    def stop_recording(self) -> None:
        """End the take; its angles are computed in a worker, then it joins the library."""
        t0 = self.feed.recording_t0
        clip = self.feed.stop_recording()
        audio, take = self._audio, self._take
        self._audio = self._take = None
        self.recordingChanged.emit(False)
        if clip is None:
            if audio is not None:
                audio.stop()
                take.close()
            self._hub.report_error("record: the take has fewer than 2 frames (is the source running?)")
            return
        taken = set(self.document.library.names())
        k = 1
        while f"take {k}" in taken:
            k += 1
        name, profile = f"take {k}", self.profile

        def job(progress):
            from core.capture.pipeline import clip_to_angles, clip_to_robot

            # the sound first: its input is stopped a moment after the last frame, not after the angles
            heard = _finish_sound(audio, take, t0, clip.duration + 1.0 / max(clip.frame_rate, 1.0))
            motion = Motion(name=name, recording=clip, robot_profile=profile.name, tags=["recorded"])
            try:
                motion.trajectories["human"] = clip_to_angles(clip)
                # The robot's angles from the positions, as `train`, `bench capture` and the live feed get them
                # (the human angles alone lose the forearm's plane: see app/training.robot_trajectory).
                motion.trajectories["robot"] = clip_to_robot(clip, profile)
            except (UPGError, ValueError) as exc:
                # The take is kept as a recording whatever its angles do (a rig without arms, all lost).
                motion.trajectories.clear()
                return motion, heard, f"record: {name} is kept without angles ({exc})"
            return motion, heard, None

        def done(result):
            motion, (sound, audio_error), no_angles = result
            if no_angles:
                self._hub.report_error(no_angles)
            if audio_error:
                self._hub.report_error(f"record: the sound input failed ({audio_error}); the take has no sound")
            final = self.document.add_motion(motion)
            if sound is not None:
                self.document.library.set_sound(final, sound)
                self.document.libraryChanged.emit()

        self._hub.run_worker(job, f"record {name}", done)

    def import_file(self, path: str | Path, joint_map: str | Path | None = None) -> None:
        """Import a recording (MSR, BVH, skeleton CSV) in a worker (the angles take a second),
        or a robot joint-angle CSV (a motion of robot angles, no recording).

        ``joint_map``: a TOML joint map for a BVH rig the name matching does not know
        (``role = "JointName"`` lines, as ``angles --joint-map``). A rig that does not
        match emits :attr:`rigNotRecognised` instead of an error; a bad joint map or
        recording is reported as an error naming the file. The library changes only
        when the import succeeds.
        """
        from app.training import robot_trajectory
        from core.io.library import import_angles_csv, import_recording
        from core.io.trajectory_csv import is_joint_angle_csv
        from core.joint_roles import JointRoleError, load_joint_map

        profile = self.profile

        def job(progress):
            if is_joint_angle_csv(path):    # robot angles (what `angles` writes, edited or exported): as they are
                return import_angles_csv(Library(), path, profile)
            mapping = load_joint_map(joint_map) if joint_map else None
            scratch = Library()
            try:
                motion = import_recording(scratch, path, joint_map=mapping, require_angles=True)
            except JointRoleError as exc:
                return _RigNotRecognised(str(path), str(exc))
            motion.trajectories["robot"] = robot_trajectory(motion, profile)
            motion.robot_profile = profile.name
            return motion

        def done(result) -> None:
            name = Path(str(path)).name
            how = f" with joint map {Path(str(joint_map)).name}" if joint_map else ""
            if isinstance(result, _RigNotRecognised):
                # with a map: it was applied, and still leaves roles unmapped (the question says which)
                self._hub.statusMessage.emit(f"import {name}{how}: its joints were not recognised"
                                             + (" (the map leaves some roles unmapped)" if joint_map else ""))
                self.rigNotRecognised.emit(result.path, result.message)
            else:
                self.document.add_motion(result)
                self._hub.statusMessage.emit(f"imported {name} as {result.name!r}{how}")

        self._hub.run_worker(job, f"import {Path(str(path)).name}", done)


class _RigNotRecognised:
    """A worker's answer: the recording's arm joints were not recognised (not an error: the user can map them)."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message


def _finish_sound(audio, take, t0: float | None, seconds: float):
    """Worker thread: stop the take's sound input a moment after its last frame and align it.

    Returns (soundtrack or None, the input's error or None).
    """
    if audio is None:
        return None, None
    from core.sound.take_audio import AUDIO_LINGER_S

    try:
        time.sleep(AUDIO_LINGER_S)       # off the GUI thread: the last blocks are still on their way
        audio.stop()
        audio.join()
        if audio.error or t0 is None:
            return None, audio.error
        return take.finish(t0, seconds), None
    finally:
        take.close()
