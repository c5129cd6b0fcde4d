"""Skeleton CSV: ``time`` then ``<joint>_x,<joint>_y,<joint>_z`` per joint (metres).

Example (Kinect v1, first joints only)::

    # upg-puppetry skeleton csv v1
    # joint_set=kinect_v1
    time,left_shoulder_x,left_shoulder_y,left_shoulder_z,right_shoulder_x,...
    0,-0.21,0.54,2.48,0.18,...
    0.0333333333,,,,0.18,...

* The table rules (header, comments, empty cells, time) are those of
  :mod:`core.io.trajectory_csv`.
* A joint's three cells are all filled (valid joint) or all empty (the
  tracker lost it); a row with every cell empty is a lost frame.
* The joint set: a ``# joint_set=NAME`` comment naming ``kinect_v1``,
  ``kinect_v2`` or ``openni`` means those joints (any column order, a subset
  is allowed; missing joints read as invalid). Without the comment, columns
  that are exactly a known set's joints are recognised as that set. Any other
  joints form a custom set, whose canonical roles come from
  ``# canonical=role:joint;...`` (written by :func:`write_skeleton_csv`) or,
  failing that, from name matching (:func:`core.joint_sets.bvh_joint_set`);
  ``# parents=i j k ...`` keeps the drawing hierarchy.
* The version: a ``# upg-puppetry skeleton csv vN`` comment (optional) must
  say ``v1``; a later version is refused rather than misread.
* Errors: a column that is not ``<joint>_x|_y|_z``, a joint missing one of its
  three columns, a joint not in the declared set, partly empty joints, an
  unknown version, a ``# joint_set=`` naming no known set without the
  ``# canonical=`` roles a custom set is written with, and every table error
  raise :class:`~core.errors.InputFormatError` with file and line.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from core.errors import InputFormatError
from core.io.atomic import atomic_write_text
from core.io.input_limits import MAX_CSV_BYTES, decode_text, read_bytes_limited
from core.io.trajectory_csv import _NAME, read_csv_table, write_csv_text
from core.joint_sets import JOINT_SETS, bvh_joint_set
from core.skeleton import JointSet, SkeletonClip

MAGIC = "upg-puppetry skeleton csv v1"
_MAGIC_PREFIX, _VERSION = MAGIC.rsplit(" ", 1)
_AXES = ("x", "y", "z")


def _split_columns(columns: list[str], path: Path, line: int) -> list[str]:
    """Joint names in column order, checking the x/y/z triples."""
    joints: list[str] = []
    for k in range(0, len(columns), 3):
        triple = columns[k:k + 3]
        if not triple[0].endswith("_x"):
            raise InputFormatError(f"column {triple[0]!r} should be '<joint>_x' (columns come in x, y, z "
                                   "triples)", path, line)
        joint = triple[0][:-2]
        expected = [f"{joint}_{a}" for a in _AXES]
        if triple != expected:
            raise InputFormatError(f"joint {joint!r}: expected columns {', '.join(expected)}, found "
                                   f"{', '.join(triple)}", path, line)
        joints.append(joint)
    return joints


def _leading_comments(text: str) -> list[tuple[int, str]]:
    """(line number, text after '#') of the comment lines before the header, numbered as the CSV reader does."""
    found = []
    for number, raw in enumerate(io.StringIO(text.removeprefix("\ufeff"), newline=""), start=1):
        line = raw.strip()
        if not line:
            continue
        if not line.startswith("#"):
            break
        found.append((number, line.lstrip("#").strip()))
    return found


def _check_version(comments: list[tuple[int, str]], path: Path) -> None:
    """Refuse a skeleton CSV of another version: its columns or rules may mean something else."""
    for number, body in comments:
        if not body.lower().startswith(_MAGIC_PREFIX):
            continue
        version = body[len(_MAGIC_PREFIX):].strip()
        if version.lower() != _VERSION:
            raise InputFormatError(f"unknown skeleton CSV version {version or '(none)'!r} in {body!r}; this "
                                   f"program reads {MAGIC!r} only", path, number)


def _check_declared_set(comments: list[tuple[int, str]], table_comments: dict[str, str], path: Path) -> None:
    """Refuse ``# joint_set=NAME`` naming no known set unless the file gives a custom set's roles.

    ``write_skeleton_csv`` writes a custom set's name with its ``# canonical=`` roles; a name alone
    (a typo: ``kinect_v3``) would silently become a custom set guessed from the column names.
    """
    declared = table_comments.get("joint_set")
    if declared is None or declared in JOINT_SETS or "canonical" in table_comments:
        return
    # The reader keeps the last joint_set= comment: report that one's line.
    line = next((n for n, body in reversed(comments) if body.partition("=")[0].strip() == "joint_set"), 1)
    raise InputFormatError(f"unknown joint_set {declared!r}: known sets are {', '.join(JOINT_SETS)} (a custom "
                           "set also needs its '# canonical=role:joint;...' comment, as write_skeleton_csv "
                           "writes)", path, line)


def _custom_joint_set(joints: list[str], comments: dict[str, str], path: Path, line: int) -> JointSet:
    name = comments.get("joint_set", "csv")
    parents: tuple[int, ...] = ()
    if "parents" in comments:
        try:
            parents = tuple(int(p) for p in comments["parents"].split())
        except ValueError:
            raise InputFormatError(f"'# parents=' must be integers, found {comments['parents']!r}", path) from None
        if len(parents) != len(joints) or any(not -1 <= p < len(joints) for p in parents):
            raise InputFormatError(f"'# parents=' has {len(parents)} entries in -1..{len(joints) - 1} expected "
                                   f"for {len(joints)} joints", path)
    if "canonical" in comments:
        canonical: dict[str, str] = {}
        for pair in filter(None, (p.strip() for p in comments["canonical"].replace(",", ";").split(";"))):
            role, sep, joint = pair.partition(":")
            canonical[role.strip()] = joint.strip()
        try:
            return JointSet(name=name, joints=tuple(joints), canonical=canonical, parents=parents)
        except ValueError as exc:
            raise InputFormatError(f"'# canonical=': {exc}", path) from None
    # No recorded roles: match the names as for a BVH hierarchy (l_shoulder, LeftArm, ...).
    return bvh_joint_set(joints, parents, name=name)


def read_skeleton_csv(path: str | Path) -> SkeletonClip:
    """Read a skeleton CSV.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    SkeletonClip
        ``positions`` shape (n_rows, n_joints, 3) in metres, NaN and invalid
        where the cells were empty.

    Raises
    ------
    InputFormatError
        Malformed file; the message names the file and line.
    """
    path = Path(path)
    text = decode_text(read_bytes_limited(path, MAX_CSV_BYTES, "CSV file"), path, "CSV file")
    comments = _leading_comments(text)
    _check_version(comments, path)
    table = read_csv_table(path, text=text)
    _check_declared_set(comments, table.comments, path)
    if len(table.columns) % 3:
        raise InputFormatError(f"{len(table.columns)} columns after 'time' is not a multiple of 3 (x, y, z per "
                               "joint)", path, table.header_line)
    joints = _split_columns(table.columns, path, table.header_line)
    if len(set(joints)) != len(joints):
        raise InputFormatError("a joint appears twice in the header", path, table.header_line)
    xyz = table.values.reshape(len(table.times), len(joints), 3)
    filled = np.isfinite(xyz)
    partial = filled.any(axis=2) & ~filled.all(axis=2)
    if partial.any():
        row, j = np.argwhere(partial)[0]
        raise InputFormatError(f"joint {joints[j]!r} has some of x, y, z empty (all three or none)",
                               path, int(table.lines[row]))
    valid_cols = filled.all(axis=2)

    declared = table.comments.get("joint_set")
    known = JOINT_SETS.get(declared) if declared else None
    if known is None and declared is None:
        known = next((js for js in JOINT_SETS.values() if set(js.joints) == set(joints)), None)
    if known is not None:
        for j in joints:
            if j not in known.joints:
                raise InputFormatError(f"unknown joint {j!r} for joint_set={known.name} (its joints: "
                                       f"{', '.join(known.joints)})", path, table.header_line)
        joint_set = known
        positions = np.full((len(table.times), known.n_joints, 3), np.nan)
        valid = np.zeros((len(table.times), known.n_joints), dtype=bool)
        idx = [known.index(j) for j in joints]
        positions[:, idx] = xyz
        valid[:, idx] = valid_cols
    else:
        joint_set = _custom_joint_set(joints, table.comments, path, table.header_line)
        positions, valid = xyz, valid_cols
    meta = {"format": "csv", **{k: v for k, v in table.comments.items() if k not in ("parents", "canonical")}}
    return SkeletonClip(joint_set=joint_set, times=table.times, positions=positions, valid=valid,
                        source=str(path), meta=meta)


def skeleton_csv_text(clip: SkeletonClip) -> str:
    """The CSV text :func:`write_skeleton_csv` writes (invalid joints as empty cells)."""
    js = clip.joint_set
    comments = [MAGIC, f"joint_set={js.name}"]
    if js.name not in JOINT_SETS or JOINT_SETS[js.name] != js:
        if js.name in JOINT_SETS:
            raise ValueError(f"joint set named {js.name!r} differs from the built-in one; rename it")
        comments.append("canonical=" + ";".join(f"{r}:{j}" for r, j in js.canonical.items()))
        if js.parents:
            comments.append("parents=" + " ".join(str(p) for p in js.parents))
    for j in js.joints:
        if not _NAME.match(j) or j != j.strip():
            raise ValueError(f"joint name {j!r} cannot be a CSV column")
    header = [f"{j}_{a}" for j in js.joints for a in _AXES]
    values = np.where(clip.valid[..., None], clip.positions, np.nan).reshape(clip.n_frames, -1)
    return write_csv_text(header, clip.times, values, comments)


def write_skeleton_csv(clip: SkeletonClip, path: str | Path) -> None:
    """Write a clip as skeleton CSV (atomically).

    Parameters
    ----------
    clip : SkeletonClip
        ``positions`` shape (n_frames, n_joints, 3), metres.
    path : str or Path
    """
    atomic_write_text(path, skeleton_csv_text(clip))
