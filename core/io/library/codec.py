"""Motions -> library document + arrays (the writing half of the format).

The reading half, with its validation, is :mod:`core.io.library.validate`.
"""

from __future__ import annotations

import math
import re
from typing import Iterable

import numpy as np

from core.errors import LibraryError
from core.io.library.format import FORMAT_ID
from core.io.library.motion import Motion
from core.joint_sets import JOINT_SETS
from core.skeleton import JointSet, SkeletonClip

#: Version of the library document this code writes (see core.io.library.migrate).
SCHEMA_VERSION = 1
#: Trajectory labels become part of member names, so they are kept simple.
LABEL_RX = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def motion_id(index: int) -> str:
    """Member-folder id of the motion at ``index`` (ids are not names: names may hold any text)."""
    return f"m{index:04d}"


def encode_library(motions: Iterable[Motion]) -> tuple[dict, dict[str, np.ndarray]]:
    """Document (without its array index) and arrays for :func:`format.pack`.

    Raises
    ------
    LibraryError
        A metadata value is not JSON-safe or a trajectory label is not simple;
        the message names the motion and field.
    """
    entries, arrays = [], {}
    for i, motion in enumerate(motions):
        entries.append(encode_motion(motion, motion_id(i), arrays))
    return {"format": FORMAT_ID, "schema_version": SCHEMA_VERSION, "motions": entries}, arrays


def encode_motion(motion: Motion, mid: str, arrays: dict[str, np.ndarray]) -> dict:
    """One motion's document entry; its arrays are added to ``arrays`` under ``arrays/<mid>/``."""
    where = f"motion {motion.name!r}"

    def put(name: str, array: np.ndarray, dtype) -> str:
        member = f"arrays/{mid}/{name}.npy"
        arrays[member] = np.ascontiguousarray(array, dtype=dtype)
        return member

    entry = {
        "id": mid,
        "name": motion.name,
        "tags": json_safe(list(motion.tags), f"{where}, field 'tags'"),
        "notes": motion.notes,
        "created": motion.created,
        "modified": motion.modified,
        "robot_profile": motion.robot_profile,
        "optimiser": motion.optimiser,
        "optimiser_settings": json_safe(motion.optimiser_settings, f"{where}, field 'optimiser_settings'"),
        "seed": json_safe(motion.seed, f"{where}, field 'seed'"),
        "metrics": {str(k): _metric_value(v, f"{where}, metric {k!r}") for k, v in motion.metrics.items()},
        "recording": None,
        "trajectories": {},
        "model": None,
    }
    if motion.recording is not None:
        entry["recording"] = encode_recording(motion.recording, put, where)
    for label, traj in motion.trajectories.items():
        if not isinstance(label, str) or not LABEL_RX.match(label):
            raise LibraryError(f"{where}: trajectory label {label!r} must be 1-64 letters, digits, '_' or '-'")
        entry["trajectories"][label] = {
            "frames": traj.n_frames,
            "joints": list(traj.joints),
            "source": traj.source,
            "meta": json_safe(traj.meta, f"{where}, field 'trajectories.{label}.meta'"),
            "times": put(f"traj.{label}.times", traj.times, np.float64),
            "angles": put(f"traj.{label}.angles", traj.angles, np.float64),
            "valid": put(f"traj.{label}.valid", traj.valid & np.isfinite(traj.angles), bool),
            "repaired": put(f"traj.{label}.repaired", traj.repaired, bool),
        }
    if motion.model is not None:
        entry["model"] = json_safe(motion.model.to_dict(), f"{where}, field 'model'")
    if motion.trims:
        # Optional: absent when empty, so a motion without trims is stored exactly as before.
        from core.upg.trims import trims_to_dict

        entry["trims"] = json_safe(trims_to_dict(motion.trims), f"{where}, field 'trims'")
    return entry


def encode_recording(clip: SkeletonClip, put, where: str, prefix: str = "recording.") -> dict:
    """A recorded clip's document entry.

    ``put(name, array, dtype)`` stores an array under the member name it
    returns; array names are ``prefix + "times"`` etc.; ``where`` names the
    owner (``"motion 'wave'"``) in messages.
    """
    return {
        "frames": clip.n_frames,
        "joint_set": encode_joint_set(clip.joint_set),
        "source": clip.source,
        "meta": json_safe(clip.meta, f"{where}, field '{prefix}meta'"),
        "times": put(prefix + "times", clip.times, np.float64),
        "positions": put(prefix + "positions", clip.positions, np.float64),
        # A joint marked valid without finite coordinates carries no data: stored as invalid,
        # so that one glitching frame can never make a library unsavable.
        "valid": put(prefix + "valid", clip.valid & np.isfinite(clip.positions).all(axis=-1), bool),
        "orientations": None if clip.orientations is None else put(prefix + "orientations", clip.orientations,
                                                                   np.float64),
    }


def encode_joint_set(joint_set: JointSet) -> dict:
    """A registered joint set (Kinect v1/v2, OpenNI) by name; any other in full."""
    known = JOINT_SETS.get(joint_set.name)
    if known is not None and known == joint_set:
        return {"name": joint_set.name}
    return {
        "name": joint_set.name,
        "joints": list(joint_set.joints),
        "parents": list(joint_set.parents),
        "canonical": dict(joint_set.canonical),
    }


def json_safe(value: object, where: str) -> object:
    """``value`` as plain JSON data (numpy scalars and arrays to numbers and lists, tuples to lists).

    Raises
    ------
    LibraryError
        NaN or infinity, a non-string dict key, or an object JSON cannot hold.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise LibraryError(f"{where}: {value!r} cannot be stored (use null for a missing number)")
        return float(value)
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [json_safe(v, where) for v in value]
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise LibraryError(f"{where}: key {k!r} must be a string")
            out[k] = json_safe(v, f"{where}.{k}")
        return out
    raise LibraryError(f"{where}: {type(value).__name__} values cannot be stored (not JSON data)")


def _metric_value(value: object, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LibraryError(f"{where}: must be a number or None, got {type(value).__name__}")
    return float(value) if math.isfinite(value) else None

