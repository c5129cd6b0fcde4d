"""The library document: the open motion library, the selected motion, and their edits
(open, save, new, add, rename, delete, trims).

Every load builds a new :class:`core.io.library.Library` first and replaces the
current one only when that succeeded, so a bad file changes nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from PySide6.QtCore import QObject, Signal

from core.io.library import Library, Motion, unique_name
from core.robot import RobotProfile

# The save runs on the GUI thread: wait at most this long (s) for another program's save of the same
# file (those take well under a second), then report it busy rather than freeze the window.
GUI_LOCK_TIMEOUT_S = 1.0


class LibraryDocument(QObject):
    """The open library and the selection; its state changes on the GUI thread only.

    Parameters
    ----------
    hub : app.hub.AppHub
        Errors and status messages.
    profile : RobotProfile
        Maps a motion's robot trajectory to the profile's joint order.

    Signals
    -------
    libraryChanged()
        Motions were added, removed, renamed, trained, trimmed, or another library opened.
    selectionChanged(str)
        The selected motion ("" for none).
    motionRenamed(str, str)
        A motion was renamed (old, new): what shows it by name follows.
    """

    libraryChanged = Signal()
    selectionChanged = Signal(str)
    motionRenamed = Signal(str, str)

    def __init__(self, hub, profile: RobotProfile, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._hub = hub
        self.profile = profile
        self.report_error = hub.report_error
        self.statusMessage = hub.statusMessage
        self.library = Library()
        self.selected: str | None = None
        self._demo_cache: dict = {}

    # --- reading ---------------------------------------------------------------
    @property
    def dirty(self) -> bool:
        return bool(self.library.dirty)

    def selected_motion(self) -> Motion | None:
        if self.selected is None or self.selected not in self.library:
            return None
        return self.library.get(self.selected)

    def select(self, name: str | None) -> None:
        if name is not None and name not in self.library:
            name = None
        if name != self.selected:
            self.selected = name
            self.selectionChanged.emit(name or "")

    def demonstration_at(self, name: str | None, t: float, section: str | None = None) -> np.ndarray | None:
        """The motion's robot trajectory (n_joints,) degrees at motion time ``t`` (looped), or None.

        ``section`` is the player's (:attr:`EngineState.section`): in a held loop the player's
        motion time runs on past the hold point while its clock turns, so the demonstration
        shown is the loop's at the same clock phase, whole periods back.
        """
        if name is None or name not in self.library:
            return None
        motion = self.library.get(name)
        traj = motion.trajectories.get("robot")
        if traj is None or traj.n_frames < 2:
            return None
        key = (name, id(traj), id(motion.model))
        cols = self._demo_cache.get(key)
        if cols is None:
            names = list(traj.joints)
            idx = [names.index(j) if j in names else -1 for j in self.profile.joint_names]
            angles = np.where(traj.valid, traj.angles, np.nan) if traj.valid is not None else traj.angles
            cols = (traj.times - traj.times[0], angles, idx, _held_fold(motion.model))
            self._demo_cache = {key: cols}
        times, angles, idx, fold = cols
        tt = float(t)
        if fold is not None and section == "loop" and tt > fold[0]:
            hold, period = fold
            tt -= np.ceil((tt - hold) / period) * period     # into (hold - period, hold]: inside the loop
        tt = tt % max(float(times[-1]), 1e-6)
        k = int(np.clip(np.searchsorted(times, tt), 0, len(times) - 1))
        row = angles[k]
        return np.array([row[i] if i >= 0 else np.nan for i in idx])

    # --- whole library --------------------------------------------------------------
    def new_library(self) -> None:
        self._replace(Library())

    def open_library(self, path: str | Path) -> bool:
        """Load ``path``; on any error report it and keep the current library. True on success."""
        try:
            lib = Library.load(path)
        except Exception as exc:
            self.report_error(f"open {path}: {exc}", repr(exc))
            return False
        self._replace(lib)
        self.statusMessage.emit(f"opened {path} ({len(lib)} motion{'' if len(lib) == 1 else 's'})")
        return True

    def save_library(self, path: str | Path | None = None) -> bool:
        """Save under the file's lock, merging in what another program (``train -o LIB::NAME``,
        ``record``, a second window) saved since this library was opened, so no update is lost."""
        try:
            written = self.library.save(path, on_disk_change="merge", lock_timeout_s=GUI_LOCK_TIMEOUT_S)
        except Exception as exc:
            self.report_error(f"save: {exc}", repr(exc))
            return False
        notes = self.library.merge_notes
        self.statusMessage.emit(f"saved {written}" + (f"; merged from disk: {'; '.join(notes)}" if notes else ""))
        self.libraryChanged.emit()
        if self.selected is not None and self.selected not in self.library:
            self.select(self.library.names()[0] if len(self.library) else None)
        return True

    def _replace(self, lib: Library) -> None:
        self.library = lib
        self._demo_cache = {}
        self.libraryChanged.emit()
        self.select(lib.names()[0] if len(lib) else None)

    # --- motions -------------------------------------------------------------------------
    def add_motion(self, motion: Motion) -> str:
        name = self.library.add(motion, on_clash="rename")
        self.libraryChanged.emit()
        self.select(name)
        return name

    def rename_motion(self, old: str, new: str) -> bool:
        try:
            self.library.rename(old, new)
        except Exception as exc:
            self.report_error(f"rename {old!r}: {exc}", repr(exc))
            return False
        if self.selected == old:
            self.selected = new
        self.motionRenamed.emit(old, new)
        self.libraryChanged.emit()
        self.selectionChanged.emit(self.selected or "")
        return True

    def delete_motion(self, name: str) -> None:
        try:
            self.library.remove(name)
        except Exception as exc:
            self.report_error(f"delete {name!r}: {exc}", repr(exc))
            return
        self.libraryChanged.emit()
        if self.selected == name:
            self.select(self.library.names()[0] if len(self.library) else None)

    def set_trim(self, joint: str, trim) -> bool:
        """Set the selected motion's trim of ``joint`` (a :class:`core.upg.trims.JointTrim`).

        Kept with the motion (saved in the library); a playing motion takes it the
        next time it is played. False (and an error shown) if nothing is selected.
        """
        motion = self.selected_motion()
        if motion is None:
            self.report_error("trim: select a motion first")
            return False
        if trim.neutral:
            motion.trims.pop(joint, None)
        else:
            motion.trims[joint] = trim
        motion.touch()
        self.library.mark_dirty()
        self.libraryChanged.emit()
        return True

    def clear_trims(self) -> None:
        motion = self.selected_motion()
        if motion is None or not motion.trims:
            return
        motion.trims.clear()
        motion.touch()
        self.library.mark_dirty()
        self.libraryChanged.emit()

    def take_name(self) -> str:
        return unique_name("take 1", self.library.names()) if "take 1" in self.library else "take 1"

    def trained(self) -> list[Motion]:
        """The motions that have a model, in library order."""
        return [m for m in self.library if m.model is not None]

    def store_result(self, name: str, result, seed: int, settings: dict, profile: RobotProfile) -> bool:
        """Put a training result into motion ``name`` (if it is still there); True if stored."""
        from app.training import robot_trajectory

        if name not in self.library:
            return False
        m = self.library.get(name)
        m.model = result.motion
        m.optimiser, m.seed = result.optimizer, seed
        m.optimiser_settings = settings
        m.metrics = {k: v for k, v in result.metrics.items() if v is not None}
        if "robot" not in m.trajectories:
            m.trajectories["robot"] = robot_trajectory(m, profile)
        m.touch()
        self.library.mark_dirty()
        self.libraryChanged.emit()
        return True


def _held_fold(model) -> tuple[float, float] | None:
    """(hold point, clock period) of a model with a loop, else None (:func:`core.upg.held.hold_point`)."""
    if model is None or model.loop_start is None:
        return None
    from core.upg.held import hold_point

    return float(hold_point(model)), float(2.0 * np.pi / model.omega)
