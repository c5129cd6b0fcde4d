"""``python -m core render MOTION -o OUT.png|OUT.mp4``: MuJoCo offscreen render of a playback.

MOTION is a learned-motion JSON (played by the UPG motion player), a
joint-angle trajectory CSV (``time`` then robot joint columns, degrees), a
library motion ``LIB::NAME`` (its learned model), or ``demo`` (a built-in arm
wave; for a robot without the wave's arm joints, a sweep of its own joints).
The playback runs through the same physics as the live preview, at the engine
rate, and frames are taken at ``--fps``.

An MP4 carries a sound: the library motion's soundtrack, or ``--sound FILE``
(WAV, FLAC, OGG, MP3), from the playback's start, cut to the video's length
(muxed by :mod:`core.io.mp4_sound`); ``--no-sound`` leaves it silent.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from core.errors import InputFormatError, UPGError
from core.robot import RobotProfile, load_profile
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion

DEMO_SECONDS = 4.0

# Frame side bounds (pixels). MuJoCo's offscreen buffer is a GL renderbuffer: at most GL_MAX_RENDERBUFFER_SIZE
# a side (16384 on Mesa llvmpipe, 32768 on NVIDIA), and a larger --width fails as "framebuffer is not complete".
# Memory bounds it sooner: with 4x anti-aliasing 4096x4096 took 1.3 GB and 2.4 s a frame on llvmpipe,
# 8192x8192 4.5 GB and 18 s, 16384x16384 would need about 18 GB. 4096 holds 4K video (3840x2160, 4096x2160).
# The lower bound is the preview's own (core/io/mujoco_preview.py).
MIN_FRAME_SIDE = 16
MAX_FRAME_SIDE = 4096


class FrameSide(argparse.Action):
    """``--width``/``--height``: refused by argparse (exit 2) outside MIN_FRAME_SIDE..MAX_FRAME_SIDE pixels."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, value: int,
                 option_string: str | None = None) -> None:
        if not MIN_FRAME_SIDE <= value <= MAX_FRAME_SIDE:
            size = "too large" if value > MAX_FRAME_SIDE else "too small"
            parser.error(f"{option_string} {value}: the frame size is {size}; width and height must be "
                         f"{MIN_FRAME_SIDE}-{MAX_FRAME_SIDE} pixels (MuJoCo's offscreen buffer; a larger one "
                         "takes gigabytes)")
        setattr(namespace, self.dest, value)


class DemoTargets:
    """The built-in demo as a target stepper: ``step(dt) -> (n_joints,)`` degrees.

    The arm wave for a profile with its joints (the Bioloid); another robot's
    joints each swing out from rest and back (``waves`` is then False and
    ``description`` says so).
    """

    def __init__(self, profile: RobotProfile):
        from core.io.mujoco_preview import demo_description, demo_has_wave, demo_wave_deg

        self._wave = demo_wave_deg
        self.profile = profile
        self.waves = demo_has_wave(profile)
        self.description = demo_description(profile)
        self.t = 0.0

    def step(self, dt: float) -> np.ndarray:
        self.t += dt
        return self._wave(self.profile, self.t)


class TrajectoryTargets:
    """A joint-angle trajectory replayed in time, linearly interpolated.

    Robot joints the trajectory lacks, and joints whose column has no valid
    sample, hold the rest pose; gaps (empty cells) are bridged between the
    neighbouring valid samples. After the last sample the pose holds.
    """

    def __init__(self, trajectory: JointTrajectory, profile: RobotProfile):
        self.profile = profile
        self.times = np.asarray(trajectory.times, dtype=np.float64)
        self.t = float(self.times[0])
        self.columns: list[tuple[int, np.ndarray, np.ndarray]] = []
        for name in trajectory.joints:
            if name not in profile.joint_names:
                continue
            col = np.asarray(trajectory.column(name), dtype=np.float64)
            ok = np.isfinite(col)
            if ok.any():
                self.columns.append((profile.joint_names.index(name), self.times[ok], col[ok]))
        self.rest = profile.rest_deg.copy()

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def at(self, t: float) -> np.ndarray:
        """Targets at trajectory time ``t`` (s), shape (n_joints,) degrees."""
        out = self.rest.copy()
        for k, ts, vs in self.columns:
            out[k] = np.interp(t, ts, vs)
        return out

    def step(self, dt: float) -> np.ndarray:
        self.t += dt
        return self.at(self.t)


class MotionTargets:
    """A learned motion stepped by :class:`core.upg.player.MotionPlayer`, in profile joint order.

    Robot joints the motion does not model hold their rest pose.
    """

    def __init__(self, motion: LearnedMotion, profile: RobotProfile, loop: bool = True,
                 path: str | Path = "<motion>"):
        from core.upg.player import MotionPlayer

        unknown = [n for n in motion.joint_names if n not in profile.joint_names]
        if unknown:
            raise InputFormatError(f"motion joints {', '.join(unknown)} are not joints of robot "
                                   f"{profile.name!r} ({', '.join(profile.joint_names)})", path)
        rest = dict(zip(profile.joint_names, profile.rest_deg.tolist()))
        # the engine's settings (its speed-bounded steps), so the video shows what the robot plays
        self.player = MotionPlayer(motion, joint_names=profile.joint_names, loop=loop, rest=rest,
                                   max_speed_dps=profile.max_speed_dps)

    def step(self, dt: float) -> np.ndarray:
        return np.asarray(self.player.step(dt), dtype=np.float64)


def load_targets(motion: str, profile: RobotProfile, loop: bool = True, library=None):
    """MOTION argument -> (target stepper with ``step(dt) -> (n_joints,)`` degrees, natural length in s).

    Raises
    ------
    InputFormatError
        Missing file, unknown type, malformed content (the message names the file).
    """
    if motion == "demo":
        return DemoTargets(profile), DEMO_SECONDS
    from core.io.library.transfer import is_library_spec, library_model, load_library_motion

    if is_library_spec(motion):
        library, name = library or load_library_motion(motion)
        learned = library_model(library, name, motion)
        return MotionTargets(learned, profile, loop=loop, path=motion), float(learned.duration)
    path = Path(motion)
    if not path.exists():
        raise InputFormatError("no such file (MOTION is a learned-motion .json, a trajectory .csv, or 'demo')", path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        from core.io.trajectory_csv import read_trajectory_csv

        trajectory = read_trajectory_csv(path, joints=profile.joint_names)
        if trajectory.n_frames < 1:
            raise InputFormatError("trajectory has no rows", path)
        source = TrajectoryTargets(trajectory, profile)
        return source, max(source.duration, 1.0 / 30.0)
    if suffix == ".json":
        from core.io.motion_json import read_motion_json

        learned = read_motion_json(path)
        return MotionTargets(learned, profile, loop=loop, path=path), float(learned.duration)
    raise InputFormatError("unknown MOTION type: expected a .json learned motion, a .csv trajectory, or 'demo'", path)


def load_sound(args: argparse.Namespace, library=None):
    """The sound an MP4 gets: ``--sound FILE``, else a library motion's soundtrack, else None.

    ``library``: ``(Library, name)`` of a ``LIB::NAME`` MOTION, already loaded.
    """
    if args.no_sound or Path(args.output).suffix.lower() != ".mp4":
        return None
    from core.sound.soundtrack import Soundtrack

    if args.sound is not None:
        return Soundtrack.from_file(args.sound)
    if library is not None:
        lib, name = library
        return lib.sounds.get(name)
    return None


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("render", help="render a motion offscreen with MuJoCo to PNG or MP4",
                              description=__doc__.splitlines()[0])
    p.add_argument("motion", metavar="MOTION", help="learned-motion .json, trajectory .csv, LIB::NAME, or 'demo'")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="OUT.png (last frame or --sheet) or OUT.mp4")
    p.add_argument("--seconds", type=float, default=None, help="playback length (default: the motion's length)")
    p.add_argument("--width", type=int, default=320, action=FrameSide,
                   help=f"frame width, {MIN_FRAME_SIDE}-{MAX_FRAME_SIDE} pixels (default 320)")
    p.add_argument("--height", type=int, default=240, action=FrameSide,
                   help=f"frame height, {MIN_FRAME_SIDE}-{MAX_FRAME_SIDE} pixels (default 240)")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate (default 30)")
    p.add_argument("--rate", type=float, default=100.0, help="engine tick rate in Hz (default 100)")
    p.add_argument("--camera", default=None,
                   help="a camera of the robot's MJCF (the Bioloid's: front_side, front, side), or 'free' "
                        "(default: front_side if the model has it, else MuJoCo's free camera aimed at the robot)")
    p.add_argument("--robot", default="bioloid", help="robot profile name or path (default bioloid)")
    p.add_argument("--sheet", type=int, default=0, metavar="N", help="PNG: contact sheet of N frames")
    p.add_argument("--once", action="store_true", help="learned motion: play once, then hold (default: loop)")
    p.add_argument("--no-physics", action="store_true", help="pose the model kinematically (no servo lag or sag)")
    p.add_argument("--shadows", action="store_true", help="draw shadows and reflections (slower)")
    p.add_argument("--sound", metavar="FILE", default=None,
                   help="MP4: mux this sound file (WAV, FLAC, OGG, MP3) from the start (default: a library "
                        "motion's own soundtrack, if it has one)")
    p.add_argument("--no-sound", action="store_true", help="MP4: no sound, even for a motion that has one")
    p.set_defaults(func=run)


#: Longest render (s), highest frame rate, and most pixels a contact sheet holds (its tiles are kept in
#: memory at 3 bytes a pixel: 64 Mpx is 192 MB). Past them a typo costs hours, disk or memory, not a video.
MAX_RENDER_SECONDS = 3600.0
MAX_FPS = 240.0
MAX_SHEET_PIXELS = 64 * 1024 * 1024


def check_render_size(args: argparse.Namespace) -> None:
    """Refuse a render that would run for hours or fill memory: ``--seconds``, ``--fps``, ``--sheet``.

    Raises
    ------
    UPGError
        Naming the option, its limit and why.
    """
    if args.seconds is not None and args.seconds > MAX_RENDER_SECONDS:
        raise UPGError(f"--seconds must be at most {MAX_RENDER_SECONDS:g} (an hour), got {args.seconds:g}")
    if args.fps > MAX_FPS:
        raise UPGError(f"--fps must be at most {MAX_FPS:g}, got {args.fps:g}")
    if args.sheet < 0:
        raise UPGError(f"--sheet must be >= 0, got {args.sheet}")
    pixels = args.sheet * args.width * args.height
    if pixels > MAX_SHEET_PIXELS:
        raise UPGError(f"--sheet {args.sheet} of {args.width}x{args.height} frames holds {pixels / 2**20:.0f} Mpx "
                       f"in memory; at most {MAX_SHEET_PIXELS / 2**20:.0f} Mpx: fewer or smaller frames")


def run(args: argparse.Namespace) -> int:
    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".mp4"):
        raise UPGError(f"{out}: output must end in .png or .mp4")
    for name in ("seconds", "fps", "rate"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UPGError(f"--{name} must be a positive number, got {value}")
    check_render_size(args)
    profile = load_profile(args.robot)
    from core.io.library.transfer import is_library_spec, load_library_motion

    library = load_library_motion(args.motion) if is_library_spec(args.motion) else None   # read once
    source, natural = load_targets(args.motion, profile, loop=not args.once, library=library)
    sound = load_sound(args, library)   # checked before the render starts: a bad file costs no render
    seconds = args.seconds if args.seconds is not None else natural
    from core.io.mujoco_preview import MujocoPreview
    from core.io.mujoco_render import render_to_file

    started = time.perf_counter()
    with MujocoPreview(profile, width=args.width, height=args.height, physics=not args.no_physics,
                       camera=args.camera, shadows=args.shadows, reflections=args.shadows,
                       multisample=4) as preview:
        if isinstance(source, DemoTargets) and not source.waves:   # said once the model is known to render
            print(f"note: {source.description}", file=sys.stderr, flush=True)
        info = render_to_file(out, preview, source.step, seconds, fps=args.fps, rate_hz=args.rate,
                              sheet=args.sheet, sound=sound)
    with_sound = f", with sound ({sound.filename or 'soundtrack'})" if info.get("sound") else ""
    print(f"wrote {info['path']}: {info['frames']} frame(s), {info['width']}x{info['height']}, "
          f"{seconds:.2f} s of playback{with_sound} in {time.perf_counter() - started:.1f} s")
    return 0
