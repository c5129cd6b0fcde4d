"""Library document + arrays -> motions, checking every field (the reading half).

Every problem raises :class:`LibraryError` naming the file, the motion and the
field; nothing is returned unless the whole document is valid.
"""

from __future__ import annotations

import re
from datetime import datetime
from typing import Mapping

import numpy as np

from core.errors import LibraryError
from core.io.library.codec import LABEL_RX
from core.io.library.motion import Motion, name_problem
from core.joint_sets import JOINT_SETS
from core.skeleton import JointSet, SkeletonClip
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion

_ID_RX = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_MOTION_KEYS = {"id", "name", "tags", "notes", "created", "modified", "robot_profile", "optimiser",
                "optimiser_settings", "seed", "metrics", "recording", "trajectories", "model"}
#: Fields a motion entry may leave out (added without a schema change; absent means empty).
_OPTIONAL_MOTION_KEYS = {"trims"}
_RECORDING_KEYS = {"frames", "joint_set", "source", "meta", "times", "positions", "valid", "orientations"}
_TRAJECTORY_KEYS = {"frames", "joints", "source", "meta", "times", "angles", "valid", "repaired"}
# Numeric leaves of LearnedMotion.to_dict(); from_dict would accept booleans there.
_MODEL_NUMBERS = {"omega", "duration", "dt", "y0", "b", "d", "a", "c"}
_MODEL_LISTS = {"goal_times", "goals", "ramps", "freq_ratio", "phase", "amp_times", "amplitudes"}


class _Ctx:
    """Where we are (for messages) and which array members were used."""

    def __init__(self, label: str, arrays: Mapping[str, np.ndarray]):
        self.label = label
        self.arrays = arrays
        self.used: set[str] = set()

    def fail(self, where: str, message: str) -> LibraryError:
        return LibraryError(f"{self.label}: {where}: {message}")

    def array(self, where: str, obj: dict, key: str, dtype: str, shape: tuple) -> np.ndarray:
        """The array member named by ``obj[key]``, checked for dtype and shape (None = any size)."""
        member = obj.get(key)
        if not isinstance(member, str):
            raise self.fail(where, f"field {key!r} must name an array member, got {member!r}")
        if member not in self.arrays:
            raise self.fail(where, f"field {key!r}: array {member!r} is not in the file")
        if member in self.used:
            raise self.fail(where, f"field {key!r}: array {member!r} is used twice")
        self.used.add(member)
        a = self.arrays[member]
        if a.dtype.str != dtype:
            raise self.fail(where, f"field {key!r}: dtype {a.dtype.str}, expected {dtype}")
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise self.fail(where, f"field {key!r}: shape {a.shape}, expected {want}")
        return a if a.flags.writeable else a.copy()


def decode_library(doc: dict, arrays: Mapping[str, np.ndarray], label: str) -> list[Motion]:
    """Validate a current-version document and build its motions.

    Parameters
    ----------
    doc : dict
        Parsed ``library.json`` already migrated to the current schema.
    arrays : mapping of str to ndarray
        Member name -> array, as checked by :func:`format.decode_arrays`.
    label : str
        File name for messages.
    """
    ctx = _Ctx(label, arrays)
    motions_raw = doc.get("motions")
    if not isinstance(motions_raw, list):
        raise ctx.fail("document", f"field 'motions' must be a list, got {type(motions_raw).__name__}")
    motions, names, ids = [], set(), set()
    for i, raw in enumerate(motions_raw):
        motion = _decode_motion(ctx, raw, i, ids)
        if motion.name in names:
            raise ctx.fail(f"motions[{i}]", f"name {motion.name!r} is used by two motions")
        names.add(motion.name)
        motions.append(motion)
    unused = sorted(set(arrays) - ctx.used)
    if unused:
        raise ctx.fail("document", f"array {unused[0]!r} belongs to no motion")
    return motions


def _decode_motion(ctx: _Ctx, raw: object, i: int, ids: set[str]) -> Motion:
    where = f"motions[{i}]"
    if not isinstance(raw, dict):
        raise ctx.fail(where, "must be an object")
    name = raw.get("name")
    problem = name_problem(name)
    if problem:
        raise ctx.fail(where, f"field 'name' {problem}")
    where = f"motion {name!r}"
    missing = sorted(_MOTION_KEYS - set(raw))
    if missing:
        raise ctx.fail(where, f"missing field {missing[0]!r}")
    unknown = sorted(set(raw) - _MOTION_KEYS - _OPTIONAL_MOTION_KEYS)
    if unknown:
        raise ctx.fail(where, f"unknown field {unknown[0]!r}")
    mid = raw["id"]
    if not isinstance(mid, str) or not _ID_RX.match(mid) or mid in ids:
        raise ctx.fail(where, f"field 'id' must be a unique simple identifier, got {mid!r}")
    ids.add(mid)
    tags = raw["tags"]
    if not isinstance(tags, list) or len(set(map(repr, tags))) != len(tags):
        raise ctx.fail(where, "field 'tags' must be a list of unique names")
    for tag in tags:
        problem = name_problem(tag)
        if problem:
            raise ctx.fail(where, f"tag {problem}")
    if not isinstance(raw["notes"], str):
        raise ctx.fail(where, "field 'notes' must be a string")
    for key in ("created", "modified"):
        _check_date(ctx, where, key, raw[key])
    for key in ("robot_profile", "optimiser"):
        if raw[key] is not None and not isinstance(raw[key], str):
            raise ctx.fail(where, f"field {key!r} must be a string or null")
    if not isinstance(raw["optimiser_settings"], dict):
        raise ctx.fail(where, "field 'optimiser_settings' must be an object")
    seed = raw["seed"]
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise ctx.fail(where, f"field 'seed' must be an integer or null, got {seed!r}")
    metrics = raw["metrics"]
    if not isinstance(metrics, dict):
        raise ctx.fail(where, "field 'metrics' must be an object")
    for k, v in metrics.items():
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
            raise ctx.fail(where, f"metric {k!r} must be a number or null, got {v!r}")
    recording = None if raw["recording"] is None else _decode_recording(ctx, where, raw["recording"], mid)
    trajectories = _decode_trajectories(ctx, where, raw["trajectories"], mid)
    model = None if raw["model"] is None else _decode_model(ctx, where, raw["model"])
    trims = {}
    if "trims" in raw:
        from core.upg.trims import trims_from_dict

        try:
            trims = trims_from_dict(raw["trims"])
        except ValueError as exc:
            raise ctx.fail(where, f"field 'trims': {exc}") from None
    return Motion(
        name=name, tags=list(tags), notes=raw["notes"], created=raw["created"], modified=raw["modified"],
        robot_profile=raw["robot_profile"], optimiser=raw["optimiser"],
        optimiser_settings=raw["optimiser_settings"], seed=seed,
        metrics={k: (None if v is None else float(v)) for k, v in metrics.items()},
        recording=recording, trajectories=trajectories, model=model, trims=trims,
    )


def _check_date(ctx: _Ctx, where: str, key: str, value: object) -> None:
    if not isinstance(value, str):
        raise ctx.fail(where, f"field {key!r} must be an ISO 8601 date string")
    try:
        datetime.fromisoformat(value)
    except ValueError:
        raise ctx.fail(where, f"field {key!r}: {value!r} is not an ISO 8601 date") from None


def _check_members_of(ctx: _Ctx, where: str, obj: dict, keys: tuple[str, ...], mid: str) -> None:
    # Arrays of a motion live in its own folder, so two motions can never share one.
    for key in keys:
        member = obj.get(key)
        if isinstance(member, str) and not member.startswith(f"arrays/{mid}/"):
            raise ctx.fail(where, f"field {key!r}: array {member!r} is outside arrays/{mid}/")


def _exact_keys(ctx: _Ctx, where: str, obj: object, keys: set[str]) -> dict:
    if not isinstance(obj, dict):
        raise ctx.fail(where, "must be an object")
    missing = sorted(keys - set(obj))
    if missing:
        raise ctx.fail(where, f"missing field {missing[0]!r}")
    unknown = sorted(set(obj) - keys)
    if unknown:
        raise ctx.fail(where, f"unknown field {unknown[0]!r}")
    return obj


def _times(ctx: _Ctx, where: str, obj: dict) -> np.ndarray:
    times = ctx.array(where, obj, "times", "<f8", (None,))
    if not np.all(np.isfinite(times)):
        raise ctx.fail(where, "field 'times' holds non-finite values")
    if times.size > 1 and not np.all(np.diff(times) > 0):
        raise ctx.fail(where, "field 'times' must be strictly increasing")
    if obj.get("frames") != times.shape[0] or isinstance(obj.get("frames"), bool):
        raise ctx.fail(where, f"field 'frames' is {obj.get('frames')!r} but the arrays hold {times.shape[0]} frames")
    return times


def _decode_recording(ctx: _Ctx, where: str, raw: object, mid: str) -> SkeletonClip:
    where = f"{where}, recording"
    rec = _exact_keys(ctx, where, raw, _RECORDING_KEYS)
    _check_members_of(ctx, where, rec, ("times", "positions", "valid", "orientations"), mid)
    joint_set = _decode_joint_set(ctx, where, rec["joint_set"])
    if not isinstance(rec["source"], str):
        raise ctx.fail(where, "field 'source' must be a string")
    if not isinstance(rec["meta"], dict):
        raise ctx.fail(where, "field 'meta' must be an object")
    times = _times(ctx, where, rec)
    n, j = times.shape[0], joint_set.n_joints
    positions = ctx.array(where, rec, "positions", "<f8", (n, j, 3))
    valid = ctx.array(where, rec, "valid", "|b1", (n, j))
    if not np.all(np.isfinite(positions[valid])):
        raise ctx.fail(where, "field 'positions' holds non-finite values for valid joints")
    orientations = None
    if rec["orientations"] is not None:
        orientations = ctx.array(where, rec, "orientations", "<f8", (n, j, 3, 3))
        if not np.all(np.isfinite(orientations[valid])):
            raise ctx.fail(where, "field 'orientations' holds non-finite values for valid joints")
    try:
        return SkeletonClip(joint_set=joint_set, times=times, positions=positions, valid=valid,
                            source=rec["source"], orientations=orientations, meta=rec["meta"])
    except ValueError as exc:
        raise ctx.fail(where, str(exc)) from None


def _decode_joint_set(ctx: _Ctx, where: str, raw: object) -> JointSet:
    where = f"{where}, joint_set"
    if not isinstance(raw, dict) or not isinstance(raw.get("name"), str):
        raise ctx.fail(where, "must be an object with a string 'name'")
    if set(raw) == {"name"}:
        known = JOINT_SETS.get(raw["name"])
        if known is None:
            raise ctx.fail(where, f"unknown joint set {raw['name']!r} (known: {', '.join(JOINT_SETS)}); "
                                  "other joint sets must list joints, parents and canonical")
        return known
    js = _exact_keys(ctx, where, raw, {"name", "joints", "parents", "canonical"})
    joints, parents, canonical = js["joints"], js["parents"], js["canonical"]
    if not isinstance(joints, list) or not joints or not all(isinstance(x, str) and x for x in joints):
        raise ctx.fail(where, "field 'joints' must be a non-empty list of names")
    if not isinstance(parents, list) or not all(
            isinstance(p, int) and not isinstance(p, bool) and -1 <= p < len(joints) for p in parents):
        raise ctx.fail(where, f"field 'parents' must list indices in [-1, {len(joints)})")
    if not isinstance(canonical, dict) or not all(isinstance(v, str) for v in canonical.values()):
        raise ctx.fail(where, "field 'canonical' must map roles to joint names")
    try:
        return JointSet(name=js["name"], joints=tuple(joints), canonical=dict(canonical), parents=tuple(parents))
    except ValueError as exc:
        raise ctx.fail(where, str(exc)) from None


def _decode_trajectories(ctx: _Ctx, where: str, raw: object, mid: str) -> dict[str, JointTrajectory]:
    if not isinstance(raw, dict):
        raise ctx.fail(where, "field 'trajectories' must be an object")
    out = {}
    for label, tr in raw.items():
        w = f"{where}, trajectory {label!r}"
        if not LABEL_RX.match(label):
            raise ctx.fail(w, "label must be 1-64 letters, digits, '_' or '-'")
        tr = _exact_keys(ctx, w, tr, _TRAJECTORY_KEYS)
        _check_members_of(ctx, w, tr, ("times", "angles", "valid", "repaired"), mid)
        joints = tr["joints"]
        if (not isinstance(joints, list) or not all(isinstance(x, str) and x for x in joints)
                or len(set(joints)) != len(joints)):
            raise ctx.fail(w, "field 'joints' must be a list of unique names")
        if not isinstance(tr["source"], str):
            raise ctx.fail(w, "field 'source' must be a string")
        if not isinstance(tr["meta"], dict):
            raise ctx.fail(w, "field 'meta' must be an object")
        times = _times(ctx, w, tr)
        shape = (times.shape[0], len(joints))
        angles = ctx.array(w, tr, "angles", "<f8", shape)
        valid = ctx.array(w, tr, "valid", "|b1", shape)
        repaired = ctx.array(w, tr, "repaired", "|b1", shape)
        if not np.all(np.isfinite(angles[valid])):
            raise ctx.fail(w, "field 'angles' holds non-finite values marked valid")
        out[label] = JointTrajectory(times=times, angles=angles, joints=tuple(joints), valid=valid,
                                     repaired=repaired, source=tr["source"], meta=tr["meta"])
    return out


def _decode_model(ctx: _Ctx, where: str, raw: object) -> LearnedMotion:
    where = f"{where}, model"
    _check_model_types(ctx, where, raw)
    try:
        model = LearnedMotion.from_dict(raw)
    except (ValueError, TypeError) as exc:
        raise ctx.fail(where, str(exc)) from None
    problem = model_problem(model)
    if problem:
        raise ctx.fail(where, problem)
    return model


def model_problem(model: LearnedMotion) -> str | None:
    """Why a learned motion that ``from_dict`` accepted cannot be stored or played, or None.

    A model with no joints moves nothing: ``play`` would "play" it for its whole
    duration and exit 0, so the user would never learn the file is useless.
    """
    if not model.joints:
        return "field 'joints' is empty: a learned motion must drive at least one joint"
    return None


def check_model(model: LearnedMotion, label: str) -> None:
    """Raise :class:`LibraryError` ``"LABEL: PROBLEM"`` if :func:`model_problem` finds one (``library add``)."""
    problem = model_problem(model)
    if problem:
        raise LibraryError(f"{label}: {problem}")


def _check_model_types(ctx: _Ctx, where: str, node: object, key: str = "") -> None:
    """Booleans where the model has numbers are errors (``from_dict`` would read True as 1.0)."""
    if key == "meta":
        if not isinstance(node, dict):
            raise ctx.fail(where, "field 'meta' must be an object")
        return
    if isinstance(node, dict):
        for k, v in node.items():
            _check_model_types(ctx, where, v, k)
    elif isinstance(node, list):
        if key in _MODEL_LISTS:
            flat = node if key != "amplitudes" else [x for row in node for x in (row if isinstance(row, list) else [row])]
            if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in flat):
                raise ctx.fail(where, f"field {key!r} must hold numbers only")
        else:
            for v in node:
                _check_model_types(ctx, where, v, key)
    elif key in _MODEL_NUMBERS and (isinstance(node, bool) or not isinstance(node, (int, float))):
        raise ctx.fail(where, f"field {key!r} must be a number, got {node!r}")


def decode_joint_set(raw: object, label: str) -> JointSet:
    """A joint set from its stored form (a registered name, or joints + parents + canonical)."""
    return _decode_joint_set(_Ctx(label, {}), "document", raw)
