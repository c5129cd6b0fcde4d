"""Autosave of recordings not yet saved, and their recovery after a crash.

A :class:`RecordingAutosaver` keeps a folder per recording session::

    <dir>/rec-<utc time>-<random>/header.json         joint set, name, start time
    <dir>/rec-<utc time>-<random>/chunk-000000.upgchunk  frames 0..k-1
    <dir>/rec-<utc time>-<random>/chunk-000001.upgchunk  the frames after those ...

Every ``interval_s`` (checked on each appended frame, and by a background
thread if :meth:`RecordingAutosaver.start` was called) the frames that arrived
since the last write go into a new chunk, written atomically in the library's
container format (checksummed .npy arrays), so a crash loses at most the
last interval. Writing only the new frames keeps each write small however long
the recording gets. :func:`recover` rebuilds every session left in the folder.
"""

from __future__ import annotations

import json
import secrets
import shutil
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from core.errors import InputFormatError, LibraryError
from core.io.atomic import atomic_write_bytes, atomic_write_text
from core.io.input_limits import decode_text, parse_json, read_bytes_limited
from core.io.library import format as fmt
from core.io.library.codec import encode_joint_set
from core.io.library.motion import now_iso
from core.io.library.validate import decode_joint_set
from core.skeleton import JointSet, SkeletonClip, SkeletonFrame

AUTOSAVE_FORMAT = "upg-puppetry-autosave"
_HEADER = "header.json"
_CHUNK_INDEX = "chunk.json"
_MAX_HEADER_BYTES = 2**20  # a header is a few hundred bytes (a custom joint set a few KB)
_MEMBERS = {"times": "arrays/chunk/times.npy", "positions": "arrays/chunk/positions.npy",
            "valid": "arrays/chunk/valid.npy"}


class RecordingAutosaver:
    """Crash-safe incremental copy of a recording in progress.

    Parameters
    ----------
    directory : str or Path
        Autosave folder (created if missing); one sub-folder per session.
    joint_set : JointSet
        Joint set of the frames that will be appended.
    interval_s : float
        Longest time (s) new frames stay unsaved.
    name : str
        Motion name proposed when the recording is recovered.
    source : str
        Where the frames come from, kept in the recovered clip.
    """

    def __init__(self, directory: str | Path, joint_set: JointSet, interval_s: float = 2.0,
                 name: str = "recording", source: str = ""):
        if not interval_s > 0:
            raise ValueError("interval_s must be positive")
        self.joint_set = joint_set
        self.interval_s = float(interval_s)
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
        self.session_dir = Path(directory) / f"rec-{stamp}-{secrets.token_hex(4)}"
        self.session_dir.mkdir(parents=True, exist_ok=False)
        header = {"format": AUTOSAVE_FORMAT, "version": 1, "name": name, "source": source,
                  "started": now_iso(), "joint_set": encode_joint_set(joint_set)}
        atomic_write_text(self.session_dir / _HEADER, json.dumps(header, indent=1))
        self._lock = threading.Lock()
        self._times: list[float] = []
        self._positions: list[np.ndarray] = []
        self._valid: list[np.ndarray] = []
        self._saved = 0  # frames already in chunks
        self._chunks = 0
        self._last_flush = time.monotonic()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        #: Why the last autosave failed (None after a successful one), for the GUI to show.
        self.last_error: str | None = None

    @property
    def n_frames(self) -> int:
        return len(self._times)

    @property
    def n_unsaved(self) -> int:
        """Frames not yet written to a chunk."""
        return len(self._times) - self._saved

    def append(self, frame: SkeletonFrame) -> None:
        """Add one frame (times must increase); writes a chunk when the interval has passed."""
        self.append_arrays(frame.time, frame.positions, frame.valid)

    def append_arrays(self, t: float, positions: np.ndarray, valid: np.ndarray) -> None:
        """Add one frame from arrays: ``positions`` (n_joints, 3) metres, ``valid`` (n_joints,) bool."""
        j = self.joint_set.n_joints
        positions = np.asarray(positions, dtype=np.float64).reshape(j, 3)
        valid = np.asarray(valid, dtype=bool).reshape(j)
        with self._lock:
            if self._times and not t > self._times[-1]:
                raise ValueError(f"frame time {t} does not follow {self._times[-1]}")
            self._times.append(float(t))
            self._positions.append(positions.copy())
            self._valid.append(valid.copy())
        if time.monotonic() - self._last_flush >= self.interval_s:
            self.flush()

    def flush(self) -> int:
        """Write the unsaved frames as a new chunk now; return how many were written.

        A failed write is not raised (the recording must not stop): it returns
        0, leaves the frames unsaved for the next try, and sets :attr:`last_error`.
        """
        with self._lock:
            start, stop = self._saved, len(self._times)
            self._last_flush = time.monotonic()
            if stop == start:
                return 0
            arrays = {_MEMBERS["times"]: np.array(self._times[start:stop]),
                      _MEMBERS["positions"]: np.stack(self._positions[start:stop]),
                      _MEMBERS["valid"]: np.stack(self._valid[start:stop])}
            doc = {"format": AUTOSAVE_FORMAT, "chunk": self._chunks, "first_frame": start, "frames": stop - start}
            data = fmt.pack(doc, arrays, index_name=_CHUNK_INDEX)
            try:
                atomic_write_bytes(self.session_dir / f"chunk-{self._chunks:06d}.upgchunk", data)
            except OSError as exc:
                # The recording itself must go on (a full disk, a removed folder): keep the
                # frames unsaved, say why, and try again at the next interval.
                self.last_error = f"{self.session_dir}: autosave failed ({exc.strerror or exc})"
                return 0
            self.last_error = None
            self._chunks += 1
            self._saved = stop
            return stop - start

    def clip(self) -> SkeletonClip:
        """Everything appended so far as a clip."""
        with self._lock:
            return _clip(self.joint_set, self._times, self._positions, self._valid, str(self.session_dir))

    def start(self) -> None:
        """Also flush from a background thread every ``interval_s`` (frames may stop arriving)."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="recording-autosave", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s / 2):
            if time.monotonic() - self._last_flush >= self.interval_s:
                self.flush()

    def stop(self) -> None:
        """Stop the background thread (if any) and write what is unsaved."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        self.flush()

    def discard(self) -> None:
        """Delete the session folder: call once the recording is safely in a library."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        shutil.rmtree(self.session_dir, ignore_errors=True)


def _clip(joint_set: JointSet, times, positions, valid, source: str) -> SkeletonClip:
    j = joint_set.n_joints
    if not times:
        return SkeletonClip(joint_set, np.zeros(0), np.zeros((0, j, 3)), np.zeros((0, j), bool), source=source)
    return SkeletonClip(joint_set, np.array(times), np.stack(positions), np.stack(valid), source=source)


@dataclass
class RecoveredRecording:
    """A recording found in an autosave folder.

    Attributes
    ----------
    session_dir : Path
    name : str
        Name proposed by the recorder.
    started : str
        ISO 8601 UTC start time.
    clip : SkeletonClip
        Frames of every whole chunk up to the first damaged or missing one.
    problems : list of str
        Chunks that could not be read (their frames and any after them are lost).
    """

    session_dir: Path
    name: str
    started: str
    clip: SkeletonClip
    problems: list[str] = field(default_factory=list)

    def discard(self) -> None:
        """Delete the session folder (after saving the clip, or to throw it away)."""
        shutil.rmtree(self.session_dir, ignore_errors=True)


def recover(directory: str | Path) -> list[RecoveredRecording]:
    """Unsaved recordings left in an autosave folder, oldest first.

    Sessions whose header cannot be read are skipped (a crash before the first
    write leaves no frames to recover); damaged chunks end a session's clip
    and are listed in ``problems``.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    for session in sorted(p for p in directory.iterdir() if p.is_dir() and p.name.startswith("rec-")):
        path = session / _HEADER
        try:  # size, encoding and nesting checked first: a damaged header is skipped, never a traceback
            header = parse_json(decode_text(read_bytes_limited(path, _MAX_HEADER_BYTES, "autosave header"), path,
                                            "autosave header"), path, "autosave header")
            if not isinstance(header, dict) or header.get("format") != AUTOSAVE_FORMAT:
                continue
            joint_set = decode_joint_set(header.get("joint_set"), str(path))
        except (InputFormatError, LibraryError):
            continue
        found.append(_recover_session(session, header, joint_set))
    return found


def _recover_session(session: Path, header: dict, joint_set: JointSet) -> RecoveredRecording:
    times: list[float] = []
    positions: list[np.ndarray] = []
    valid: list[np.ndarray] = []
    problems: list[str] = []
    chunks = sorted(session.glob("chunk-*.upgchunk"))
    for k, path in enumerate(chunks):
        if path.name != f"chunk-{k:06d}.upgchunk":
            problems.append(f"{session / f'chunk-{k:06d}.upgchunk'}: missing; later frames dropped")
            break
        try:
            t, p, v = _read_chunk(path, joint_set, len(times))
        except LibraryError as exc:
            problems.append(f"{exc}; this and later frames dropped")
            break
        if times and t.size and not t[0] > times[-1]:
            problems.append(f"{path}: times do not follow the previous chunk; this and later frames dropped")
            break
        times.extend(t.tolist())
        positions.extend(p)
        valid.extend(v)
    name = header.get("name") if isinstance(header.get("name"), str) else "recording"
    started = header.get("started") if isinstance(header.get("started"), str) else ""
    source = header.get("source") if isinstance(header.get("source"), str) else ""
    clip = _clip(joint_set, times, positions, valid, source or str(session))
    return RecoveredRecording(session, name, started, clip, problems)


def _read_chunk(path: Path, joint_set: JointSet, first_frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    label = str(path)
    members = fmt.read_members(path, label)
    doc = fmt.parse_document(members, label, index_name=_CHUNK_INDEX)
    arrays = fmt.decode_arrays(doc.get("arrays"), members, label, index_name=_CHUNK_INDEX)
    if doc.get("first_frame") != first_frame or set(arrays) != set(_MEMBERS.values()):
        raise LibraryError(f"{label}: chunk does not continue the recording at frame {first_frame}")
    t, p, v = (arrays[_MEMBERS[k]] for k in ("times", "positions", "valid"))
    n, j = t.shape[0], joint_set.n_joints
    if (t.dtype.str, p.dtype.str, v.dtype.str) != ("<f8", "<f8", "|b1") or p.shape != (n, j, 3) or v.shape != (n, j):
        raise LibraryError(f"{label}: chunk arrays have the wrong shapes or dtypes for {j} joints")
    if not np.all(np.isfinite(t)) or (n > 1 and not np.all(np.diff(t) > 0)):
        raise LibraryError(f"{label}: chunk times are not finite and increasing")
    return t, p, v
