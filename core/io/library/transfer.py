"""Moving motions in and out of libraries: recordings in; angles CSV and model JSON out.

Also :func:`save_motion_to_library`, the ``LIB::NAME`` target of
``python -m core train ... -o LIB::NAME``.
"""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

from core.errors import InputFormatError, LibraryError, UPGError
from core.io.atomic import atomic_write_text
from core.io.library.library import Library
from core.io.library.lock import DEFAULT_TIMEOUT_S, library_lock
from core.io.library.motion import Motion
from core.skeleton import SkeletonClip
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion

if TYPE_CHECKING:
    from core.robot import RobotProfile

#: Separator between library file and motion name in a target spec.
SPEC_SEPARATOR = "::"


def read_recording(path: str | Path, joint_map: Mapping[str, str] | None = None, up: str = "auto") -> SkeletonClip:
    """Read a skeleton recording (MSR text, BVH, skeleton CSV, ``demo://`` address).

    Uses ``core.io.formats.load_skeleton`` (format detected from the content);
    without that module, reads MSR ``.txt`` and skeleton ``.csv`` files directly.
    ``joint_map`` (role -> joint name) and ``up`` apply to BVH files, as for
    ``angles --joint-map / --up``.

    Raises
    ------
    LibraryError
        The file is missing, unreadable, malformed (the message keeps the
        reader's file and line) or of an unsupported kind.
    """
    try:
        formats = importlib.import_module("core.io.formats")
    except ModuleNotFoundError as exc:
        if exc.name != "core.io.formats":
            raise
        formats = None
    try:
        if formats is not None:
            return formats.load_skeleton(path, joint_map=dict(joint_map) if joint_map else None, up=up)
        path = Path(path)
        if not path.is_file():
            raise LibraryError(f"{path}: no such recording")
        suffix = path.suffix.lower()
        if suffix == ".txt":
            from core.io.msr import read_msr

            return read_msr(path)
        if suffix == ".csv":
            from core.io.skeleton_csv import read_skeleton_csv

            return read_skeleton_csv(path)
    except InputFormatError as exc:
        raise LibraryError(f"cannot import recording: {exc}") from None
    raise LibraryError(f"{path}: cannot import recordings of type {path.suffix or '(none)'!r} "
                       "(MSR .txt and skeleton .csv are supported)")


def human_angles(clip: SkeletonClip) -> JointTrajectory:
    """Human joint angles of a recording, by the capture pipeline (repaired, smoothed)."""
    from core.capture.pipeline import clip_to_angles

    return clip_to_angles(clip)


def import_recording(library: Library, path: str | Path, name: str | None = None, angles: bool = True,
                     on_clash: str = "rename", joint_map: Mapping[str, str] | None = None, up: str = "auto",
                     require_angles: bool = False) -> Motion:
    """Add a recording file to ``library`` as a new motion.

    Parameters
    ----------
    library : Library
    path : str or Path
        MSR, BVH or skeleton-CSV file.
    name : str, optional
        Motion name; defaults to the file name without extensions
        (``a01_s01_e01`` for ``a01_s01_e01_skeleton3D.txt``).
    angles : bool
        Also store the human joint angles (label ``"human"``). If they cannot
        be computed (a skeleton without arms), the recording is stored alone
        and a warning is issued.
    on_clash : str
        See :meth:`Library.add`; by default a taken name gets a suffix.
    joint_map, up
        BVH rigs: see :func:`read_recording`.
    require_angles : bool
        Fail instead of warning when the angles cannot be computed; a rig whose
        arm joints are not recognised raises :class:`~core.joint_roles.JointRoleError`
        (the joints found and the nearest candidates per role) and the library is unchanged.

    Returns
    -------
    Motion
        The motion added (its ``name`` is the one it got).
    """
    from core.joint_roles import require_roles

    clip = read_recording(path, joint_map=joint_map, up=up)
    if angles and require_angles:
        require_roles(clip.joint_set, path)
    base = name if name is not None else _default_name(Path(str(path)))
    motion = Motion(name=base, recording=clip)
    if angles:
        try:
            motion.trajectories["human"] = human_angles(clip)
        except (UPGError, ValueError, KeyError) as exc:
            if require_angles:
                raise LibraryError(f"{path}: no joint angles could be computed from this recording ({exc})") \
                    from None
            warnings.warn(f"{path}: recording stored without angles ({exc})", stacklevel=2)
    library.add(motion, on_clash=on_clash)
    return motion


def read_robot_angles_csv(path: str | Path, profile: RobotProfile) -> JointTrajectory:
    """A robot joint-angle CSV (``time`` plus robot joint columns, what ``angles`` writes), ready to learn.

    Returns
    -------
    JointTrajectory
        ``angles`` shape (n_rows, n_columns), degrees; at least 2 rows.

    Raises
    ------
    InputFormatError
        Malformed file, a column that is not a joint of ``profile``, or fewer than 2 rows (naming file and line).
    """
    from core.io.trajectory_csv import read_trajectory_csv

    trajectory = read_trajectory_csv(path, joints=profile.joint_names)
    if trajectory.n_frames < 2:
        raise InputFormatError("a joint-angle CSV needs at least 2 rows to learn from", path)
    return trajectory


def import_angles_csv(library: Library, path: str | Path, profile: RobotProfile, name: str | None = None,
                      on_clash: str = "rename") -> Motion:
    """Add a robot joint-angle CSV (:func:`read_robot_angles_csv`) as a motion.

    The motion holds the angles as its ``"robot"`` trajectory (what training learns) and no recording.
    """
    trajectory = read_robot_angles_csv(path, profile)
    motion = Motion(name=name if name is not None else Path(path).stem, trajectories={"robot": trajectory},
                    robot_profile=profile.name, tags=["angles"])
    library.add(motion, on_clash=on_clash)
    return motion


def _default_name(path: Path) -> str:
    if str(path).startswith("demo:"):
        return "demo"
    stem = path.name.split(".")[0]
    if stem.endswith("_skeleton3D"):
        stem = stem[: -len("_skeleton3D")]
    return stem or "recording"


def robot_angles(motion: Motion, profile: "RobotProfile") -> JointTrajectory | None:
    """The robot joint angles a motion is learned on, shape (n_frames, n_joints) degrees, or None.

    The stored ``"robot"`` trajectory, else the recording through the capture
    pipeline (the robot's arm chains solved on the positions: what ``train``,
    the benchmarks and the live feed use), else the ``"human"`` angles
    retargeted. The order matters: the paper's human angles hold no upper-arm
    twist, so a forearm rebuilt from them lies in another plane than the
    person's (on the Bandai waves and MSR clips the two paths differed by 2-14
    degrees median, up to 170).
    """
    if "robot" in motion.trajectories:
        return motion.trajectories["robot"]
    if motion.recording is not None and motion.recording.n_frames > 0:
        from core.capture.pipeline import clip_to_robot

        return clip_to_robot(motion.recording, profile)
    if "human" in motion.trajectories:
        return profile.retarget(motion.trajectories["human"])
    return None


def export_angles_csv(motion: Motion, out: str | Path, which: str | None = None,
                      profile: "RobotProfile | None" = None) -> str:
    """Write one of a motion's trajectories as CSV; return its label.

    ``which`` picks the label; by default ``"robot"``: the stored robot
    angles, else those :func:`robot_angles` computes from the recording (so
    an imported take exports angles that ``train`` and ``library add`` read
    back), else ``"human"``, else the only one there is. ``profile``: the
    robot the angles are computed for (default the motion's, else bioloid).
    """
    computable = "robot" in motion.trajectories or (motion.recording is not None and motion.recording.n_frames > 0)
    if not motion.trajectories and not computable:
        raise LibraryError(f"motion {motion.name!r} has no joint-angle trajectories to export")
    if which is None:
        which = "robot" if computable else ("human" if "human" in motion.trajectories
                                            else next(iter(motion.trajectories)))
    if which == "robot" and "robot" not in motion.trajectories:
        from core.robot import load_profile

        trajectory = robot_angles(motion, profile or load_profile(motion.robot_profile or "bioloid"))
    else:
        trajectory = motion.trajectories.get(which)
    if trajectory is None:
        raise LibraryError(f"motion {motion.name!r} has no trajectory {which!r} "
                           f"(it has {', '.join(motion.trajectories) or 'none'})")
    from core.io.trajectory_csv import write_trajectory_csv

    try:
        write_trajectory_csv(trajectory, out)
    except ValueError as exc:
        raise LibraryError(f"cannot export motion {motion.name!r} as CSV: {exc}") from None
    return which


def export_model_json(motion: Motion, out: str | Path) -> None:
    """Write a motion's learned model as JSON (``LearnedMotion.to_json``), atomically."""
    if motion.model is None:
        raise LibraryError(f"motion {motion.name!r} has no learned model to export")
    atomic_write_text(out, motion.model.to_json() + "\n")


def import_model_json(library: Library, path: str | Path, name: str | None = None,
                      on_clash: str = "rename") -> Motion:
    """Add a learned model from a JSON file (no recording) as a new motion."""
    from core.io.motion_json import read_motion_json

    path = Path(path)
    try:
        model = read_motion_json(path)
    except InputFormatError as exc:
        raise LibraryError(f"cannot import model: {exc}") from None
    motion = Motion.from_model(name or path.stem, model)
    library.add(motion, on_clash=on_clash)
    return motion


def parse_spec(spec: str) -> tuple[Path, str]:
    """Split ``"LIB::NAME"`` into the library path and the motion name."""
    if SPEC_SEPARATOR not in spec:
        raise LibraryError(f"library target {spec!r} must look like LIB{SPEC_SEPARATOR}NAME")
    lib, _, name = spec.rpartition(SPEC_SEPARATOR)
    if not lib or not name:
        raise LibraryError(f"library target {spec!r} must look like LIB{SPEC_SEPARATOR}NAME (both parts non-empty)")
    return Path(lib), name


def is_library_spec(text: str) -> bool:
    """Whether an ``-o`` argument names a library target (``LIB::NAME``)."""
    return SPEC_SEPARATOR in text


def load_library_motion(spec: str) -> tuple[Library, str]:
    """``"LIB::NAME"`` -> (the loaded library, NAME); a missing library or motion is an error naming both.

    Raises
    ------
    LibraryError
        Malformed spec, unreadable library, or no motion NAME in it (the message lists the names it has).
    """
    lib_path, name = parse_spec(spec)
    library = Library.load(lib_path)
    if name not in library:
        raise LibraryError(f"{lib_path}: no motion {name!r} (it has: {', '.join(library.names()) or 'none'})")
    return library, name


def library_model(library: Library, name: str, spec: str) -> LearnedMotion:
    """The learned model of motion ``name`` as it plays (its trims applied; ``spec`` names it in
    the message), or LibraryError if untrained or every joint is muted."""
    motion = library.get(name)
    if motion.model is None:
        raise LibraryError(f"{spec}: the motion has no learned model yet (train it first)")
    try:
        return motion.played_model()
    except ValueError as exc:
        raise LibraryError(f"{spec}: {exc}") from None


def save_motion_to_library(spec: str, motion: LearnedMotion,
                           trajectories: Mapping[str, JointTrajectory] | None = None,
                           clip: SkeletonClip | None = None, on_clash: str = "replace",
                           lock_timeout_s: float = DEFAULT_TIMEOUT_S, on_wait=None) -> str:
    """Store a trained model (and its data) as motion NAME of library LIB, saving atomically.

    The load, the edit and the save happen under LIB's advisory lock
    (:func:`~core.io.library.lock.library_lock`), so a concurrent save by the
    GUI or another command is neither overwritten nor overwrites this one.

    Parameters
    ----------
    spec : str
        ``"LIB::NAME"``; LIB is created if missing.
    motion : LearnedMotion
        The model; profile, optimiser, settings, seed and metrics are taken
        from ``motion.meta`` (see :meth:`Motion.from_model`).
    trajectories : mapping of str to JointTrajectory, optional
        E.g. ``{"human": ..., "robot": ...}``.
    clip : SkeletonClip, optional
        The raw recording.
    on_clash : str
        ``"replace"`` (default: retraining updates the motion, keeping its
        tags, notes and creation date; the old file stays in ``LIB.bak``),
        ``"rename"`` or ``"error"``.
    lock_timeout_s : float
        Longest wait (s) for another program's save of LIB.
    on_wait : callable, optional
        Called with a message if LIB is locked (e.g. print it).

    Returns
    -------
    str
        The motion's name in the library.
    """
    path, name = parse_spec(spec)
    with library_lock(path, lock_timeout_s, on_wait):
        library = Library.open_or_create(path)
        entry = Motion.from_model(name, motion, trajectories=dict(trajectories or {}), recording=clip)
        if on_clash == "replace" and name in library:
            old = library.get(name)
            entry.tags, entry.notes, entry.created = list(old.tags), old.notes, old.created
            if entry.recording is None:
                entry.recording = old.recording
            for label, traj in old.trajectories.items():
                entry.trajectories.setdefault(label, traj)
        final = library.add(entry, on_clash=on_clash)
        library.save(lock_timeout_s=lock_timeout_s)
    return final
