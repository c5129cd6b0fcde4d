"""Offline rendering of a target stream to PNG / MP4 through the MuJoCo preview.

The playback is simulated tick by tick at the engine rate (default 100 Hz):
each tick asks the target source for the next targets, sets them and steps
the physics by one tick, exactly as the real-time engine drives the
:class:`~core.io.mujoco_sink.MujocoSink`; frames are taken at the video rate.
Files are written atomically: a temporary file in the target's folder, then
``os.replace``, so a failed render never leaves a half-written file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Iterator, Sequence

import cv2
import numpy as np

from core.errors import UPGError
from core.io.atomic import atomic_write_bytes
from core.io.mujoco_preview import MujocoPreview

#: step(dt) -> targets, shape (n_joints,) degrees: one engine tick of a target source.
TargetStepper = Callable[[float], np.ndarray]


class RenderError(UPGError):
    """A frame file could not be encoded or written."""


def iter_frames(preview: MujocoPreview, step_targets: TargetStepper, seconds: float,
                frame_times: Sequence[float], rate_hz: float = 100.0) -> Iterator[tuple[float, np.ndarray]]:
    """Play ``seconds`` of targets through ``preview``, yielding frames at ``frame_times``.

    Parameters
    ----------
    preview : MujocoPreview
        Reset first to the source's starting pose, ``step_targets(0.0)``, so
        playback starts without a jump.
    step_targets : callable
        ``step_targets(dt) -> ndarray (n_joints,)``: the next tick's targets,
        degrees; ``dt = 0`` gives the current targets without advancing.
    seconds : float
        Playback length.
    frame_times : sequence of float
        Increasing times (s, within ``[0, seconds]``) at which to render; a time
        falls on the first tick at or after it.
    rate_hz : float
        Engine tick rate.

    Yields
    ------
    (float, ndarray of uint8, shape (H, W, 3))
        Tick time and RGB frame.
    """
    if not (seconds > 0 and rate_hz > 0):
        raise ValueError("seconds and rate_hz must be positive")
    times = list(frame_times)
    dt = 1.0 / rate_hz
    n_ticks = max(1, int(round(seconds * rate_hz)))
    preview.reset(np.asarray(step_targets(0.0), dtype=np.float64))
    k_frame = 0
    # Frames due at t = 0 show the start pose, before any tick.
    while k_frame < len(times) and times[k_frame] <= 1e-9:
        yield 0.0, preview.render()
        k_frame += 1
    for tick in range(1, n_ticks + 1):
        preview.set_targets(step_targets(dt))
        preview.step(dt)
        t = tick * dt
        while k_frame < len(times) and (times[k_frame] <= t + 1e-9 or tick == n_ticks):
            yield t, preview.render()
            k_frame += 1
        if k_frame >= len(times):
            return


def encode_png(frame: np.ndarray) -> bytes:
    """RGB frame (H, W, 3) uint8 -> PNG bytes."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(frame[:, :, ::-1]))
    if not ok:
        raise RenderError("PNG encoding failed")
    return buf.tobytes()


def write_png(path: str | Path, frame: np.ndarray) -> None:
    """Write an RGB frame (H, W, 3) uint8 as PNG, atomically."""
    try:
        atomic_write_bytes(path, encode_png(frame))
    except OSError as exc:
        raise RenderError(f"{path}: cannot write PNG ({exc.strerror or exc})") from None


def contact_sheet(frames: Sequence[np.ndarray], labels: Sequence[str] | None = None,
                  columns: int | None = None) -> np.ndarray:
    """Tile frames (each (H, W, 3) uint8, same size) in a grid, optionally labelled.

    Returns
    -------
    ndarray of uint8, shape (rows * H, columns * W, 3)
    """
    if not frames:
        raise ValueError("no frames for a contact sheet")
    h, w = frames[0].shape[:2]
    cols = columns or int(np.ceil(np.sqrt(len(frames))))
    rows = int(np.ceil(len(frames) / cols))
    sheet = np.full((rows * h, cols * w, 3), 255, dtype=np.uint8)
    for i, f in enumerate(frames):
        r, c = divmod(i, cols)
        tile = np.ascontiguousarray(f).copy()
        if labels is not None:
            cv2.putText(tile, labels[i], (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    return sheet


def _new_file_mode(path: Path) -> int:
    """Mode the file at ``path`` has, or what a plain ``open`` would give it (umask)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


class Mp4Writer:
    """MP4 ('mp4v') video written to a temporary file, moved into place on :meth:`commit`.

    Use as a context manager: leaving the block normally commits; an exception
    removes the temporary file and leaves any existing ``path`` untouched.
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float):
        self.path = Path(path)
        directory = self.path.parent if str(self.path.parent) else Path(".")
        if not directory.is_dir():
            raise RenderError(f"{self.path}: folder {str(directory)!r} does not exist")
        # The codec picks the container from the suffix, so the temporary file keeps ".mp4".
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".mp4", dir=directory)
        os.close(fd)
        self.size = (int(width), int(height))
        self._writer = cv2.VideoWriter(self._tmp, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), self.size)
        if not self._writer.isOpened():
            self._discard()
            raise RenderError(f"{self.path}: OpenCV cannot open an 'mp4v' video writer")
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        """Append an RGB frame (height, width, 3) uint8."""
        if (frame.shape[1], frame.shape[0]) != self.size:
            raise RenderError(f"{self.path}: frame size {frame.shape[1]}x{frame.shape[0]} != video {self.size}")
        self._writer.write(np.ascontiguousarray(frame[:, :, ::-1]))
        self.frames += 1

    def commit(self) -> None:
        """Finish the file and move it to :attr:`path`."""
        self._writer.release()
        if self.frames == 0 or os.path.getsize(self._tmp) == 0:
            self._discard()
            raise RenderError(f"{self.path}: no video frames were written")
        with open(self._tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(self._tmp, _new_file_mode(self.path))   # mkstemp made it 0600
        os.replace(self._tmp, self.path)

    def _discard(self) -> None:
        try:
            os.unlink(self._tmp)
        except FileNotFoundError:
            pass

    def __enter__(self) -> "Mp4Writer":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self._writer.release()
            self._discard()


def render_to_file(path: str | Path, preview: MujocoPreview, step_targets: TargetStepper, seconds: float,
                   fps: float = 30.0, rate_hz: float = 100.0, sheet: int = 0, sound=None) -> dict:
    """Render a playback to ``path``: ``.mp4`` video, or ``.png`` image.

    Parameters
    ----------
    path : str or Path
        ``.png``: the last frame, or with ``sheet = N > 1`` a contact sheet of
        N frames evenly spaced from 0 to ``seconds``. ``.mp4``: every
        ``1/fps`` s from 0 to ``seconds``.
    preview, step_targets, seconds, rate_hz
        As in :func:`iter_frames`.
    fps : float
        Video frame rate.
    sheet : int
        Number of tiles of a PNG contact sheet (0 or 1: a single frame).
    sound : core.sound.soundtrack.Soundtrack, optional
        ``.mp4``: muxed in from the playback's start, cut to the video's length
        (:mod:`core.io.mp4_sound`). Ignored for ``.png``.

    Returns
    -------
    dict
        ``path``, ``frames``, ``width``, ``height``, ``seconds``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.parent.is_dir():   # named here: the writers would name the silent video beside it
        raise RenderError(f"{path}: folder {str(path.parent)!r} does not exist")
    if suffix == ".mp4":
        n = int(np.floor(seconds * fps + 1e-9)) + 1
        times = [k / fps for k in range(n)]
        # With a sound the frames go to a silent video beside the output first; the mux writes the
        # output atomically from it, so a failure anywhere leaves an existing output as it was.
        target = path if sound is None else path.with_name(f".{path.stem}.video.mp4")
        try:
            with Mp4Writer(target, preview.width, preview.height, fps) as video:
                for _, frame in iter_frames(preview, step_targets, seconds, times, rate_hz):
                    video.write(frame)
            if sound is not None:
                from core.io.mp4_sound import mux_sound

                mux_sound(target, sound.data, f".{sound.extension}", path, n / fps)
        finally:
            if sound is not None and target.exists():
                target.unlink()
        count = video.frames
        width, height = preview.width, preview.height
    elif suffix == ".png":
        if sheet > 1:
            times = list(np.linspace(0.0, seconds, sheet))
            shots = list(iter_frames(preview, step_targets, seconds, times, rate_hz))
            image = contact_sheet([f for _, f in shots], [f"t = {t:.2f} s" for t, _ in shots])
        else:
            shots = list(iter_frames(preview, step_targets, seconds, [seconds], rate_hz))
            image = shots[-1][1]
        write_png(path, image)
        count = len(shots)
        height, width = image.shape[:2]
    else:
        raise RenderError(f"{path}: output must end in .png or .mp4")
    return {"path": str(path), "frames": count, "width": width, "height": height, "seconds": seconds,
            "sound": sound is not None and suffix == ".mp4"}
