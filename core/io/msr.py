"""MSR Action3D real-world skeleton text files (``aAA_sSS_eEE_skeleton3D.txt``).

Format: 20 lines per frame, each ``x y z c`` (metres; ``c`` is a tracker
confidence that is often 0 for good joints, so it is ignored). A frame whose 20
joints are all ``0 0 0`` is a lost frame. The files carry no timestamps; the
dataset was recorded at 15 frames per second.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from core.errors import InputFormatError
from core.io.input_limits import MAX_MSR_BYTES, read_bytes_limited
from core.joint_sets import KINECT_V1
from core.skeleton import SkeletonClip

MSR_FPS = 15.0
_JOINTS = KINECT_V1.n_joints


def read_msr(path: str | Path, fps: float = MSR_FPS) -> SkeletonClip:
    """Read one MSR Action3D skeleton file.

    Parameters
    ----------
    path : str or Path
    fps : float
        Frame rate used for the timestamps (the files have none).

    Returns
    -------
    SkeletonClip
        Kinect v1 joint set; lost frames are all-invalid.

    Raises
    ------
    InputFormatError
        Missing file, wrong column count, non-numeric or non-finite values,
        or a truncated file (line count not a multiple of 20); the message
        names file and line.
    """
    path = Path(path)
    data = read_bytes_limited(path, MAX_MSR_BYTES, "MSR skeleton file")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        raise InputFormatError(f"not an MSR skeleton text file (non-ASCII byte at offset {exc.start})", path,
                               data.count(b"\n", 0, exc.start) + 1) from None
    pos = _fast_parse(text)
    if pos is None:
        pos = _checked_parse(text, path)
    lost = np.all(pos == 0.0, axis=(1, 2))
    valid = np.repeat(~lost[:, None], _JOINTS, axis=1)
    times = np.arange(pos.shape[0]) / fps
    return SkeletonClip(joint_set=KINECT_V1, times=times, positions=pos, valid=valid, source=str(path),
                        meta={"format": "msr", "fps": fps, **_msr_name_meta(path.name)})


def _fast_parse(text: str) -> np.ndarray | None:
    """Vectorised parse of a well-formed file; None if anything looks off.

    The line-by-line parser below is the reference (it names the bad line);
    this path only accepts files it can prove well formed, so it never hides
    an error: every line must have exactly 4 finite numbers.
    """
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines or len(lines) % _JOINTS:
        return None
    try:
        values = np.array(text.split(), dtype=np.float64)
    except ValueError:
        return None
    if values.size != 4 * len(lines) or not np.all(np.isfinite(values)):
        return None
    # A total of 4 per line on average does not prove 4 on every line.
    if any(len(line.split()) != 4 for line in lines):
        return None
    return values.reshape(-1, _JOINTS, 4)[..., :3].copy()


def _checked_parse(text: str, path: Path) -> np.ndarray:
    rows: list[tuple[float, float, float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts:
            # Blank lines only appear at the end of some files; inside a frame they are an error.
            if len(rows) % _JOINTS:
                raise InputFormatError("blank line inside a frame", path, lineno)
            continue
        if len(parts) != 4:
            raise InputFormatError(f"expected 4 columns 'x y z c', found {len(parts)}", path, lineno)
        try:
            x, y, z, _c = (float(p) for p in parts)
        except ValueError:
            raise InputFormatError(f"non-numeric value in {line.strip()!r}", path, lineno) from None
        if not all(math.isfinite(v) for v in (x, y, z, _c)):
            raise InputFormatError(f"non-finite value in {line.strip()!r}", path, lineno)
        rows.append((x, y, z))
    if not rows:
        raise InputFormatError("file holds no frames", path)
    if len(rows) % _JOINTS:
        raise InputFormatError(
            f"truncated: {len(rows)} joint lines is not a multiple of {_JOINTS} (last frame incomplete)",
            path, len(text.splitlines()))
    return np.asarray(rows, dtype=np.float64).reshape(-1, _JOINTS, 3)


def _msr_name_meta(name: str) -> dict:
    """Action, subject and execution numbers from an MSR file name, if it has them."""
    import re

    m = re.match(r"a(\d+)_s(\d+)_e(\d+)_skeleton", name)
    if not m:
        return {}
    return {"action": int(m.group(1)), "subject": int(m.group(2)), "execution": int(m.group(3))}


def write_msr(clip: SkeletonClip, path: str | Path) -> None:
    """Write a Kinect v1 clip in MSR text format, atomically.

    Parameters
    ----------
    clip : SkeletonClip
        Kinect v1 joint set, positions shape (n_frames, 20, 3) in metres.
    path : str or Path

    Notes
    -----
    MSR has no per-joint validity: a lost frame is written as all zeros, and
    a single invalid joint in an otherwise valid frame is written as zeros too
    (which reads back as a valid joint at the origin). Times are not stored.
    """
    if clip.joint_set.name != KINECT_V1.name:
        raise ValueError("MSR files hold Kinect v1 (20-joint) skeletons only")
    pos = np.where(clip.valid[..., None], clip.positions, 0.0)
    lines = [f"{x:.6f} {y:.6f} {z:.6f} {1.0:.6f}" for x, y, z in pos.reshape(-1, 3)]
    from core.io.atomic import atomic_write_text

    atomic_write_text(path, "\n".join(lines) + "\n")
