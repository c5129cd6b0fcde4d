"""The built-in demo performer: a synthetic puppeteer, so everything works without a sensor.

:class:`DemoPerformer` synthesises a Kinect v1 (20-joint, MSR row order) skeleton
in the MSR camera frame (metres, +y up, +z away from the sensor; the person
stands about 2.5 m away facing the sensor, so the person's left is camera -x).
Default script (30 fps, 20 s; phases scale with ``seconds``):

====== ========== ==================================================
share  phase      what the arms do
====== ========== ==================================================
10 %   rest       hanging, slightly bent
10 %   raise      smooth (minimum-jerk) lift into the drumming pose
60 %   drum       alternate-hand drumming, tempo 0.8 -> 1.2 -> 1.0 Hz
10 %   lower      back to the rest pose
10 %   rest       hanging
====== ========== ==================================================

The skeleton is built kinematically from known angles, so the ground truth is
exact (:meth:`DemoPerformer.true_angles`). Conventions, in the body-centred
torso frame (``f`` forward, ``l`` the person's left, ``u`` up along
hip_center -> neck; ``out`` = ``l`` for the left arm, ``-l`` for the right):

* upper-arm direction ``a = cos(roll) * (cos(pitch) * (-u) + sin(pitch) * f) + sin(roll) * out``,
  so pitch 0 = hanging, 90 = forward horizontal, 180 = overhead; roll 0 = in
  the sagittal plane, + = lifted sideways away from the body;
* the forearm leaves the elbow at ``elbow`` degrees from ``a`` (0 = straight),
  bending toward ``n = cos(pitch) * f + sin(pitch) * u`` (rotated about ``a``
  by a small, unreported inward twist);
* torso lean = forward tilt of ``u`` from the vertical (about ``l``);
* head yaw is always 0 (the demo does not turn its head; Kinect v1 cannot see
  it anyway).

Imperfections, all seeded: about 1 cm Gaussian sensor noise per joint, slow
body sway (translation and lean), about 0.5 % lost frames (every joint
invalid) and an occasional 2-3 frame wrist glitch (wrist and hand jump
15-30 cm, as Kinect trackers do). Their frame indices are in ``clip().meta``.
"""

from __future__ import annotations

import time as _time
from typing import Iterator

import numpy as np

from core.joint_sets import KINECT_V1
from core.skeleton import SkeletonClip, SkeletonFrame
from core.trajectory import HUMAN_ANGLES, JointTrajectory

DEMO_FPS = 30.0
DEMO_SECONDS = 20.0
#: Phase boundaries as shares of the clip: rest, raise, drum, lower, rest.
_PHASES = (0.10, 0.10, 0.60, 0.10, 0.10)
#: Drumming tempo (Hz) in each third of the drumming phase.
_TEMPI = (0.8, 1.2, 1.0)

# Pose (pitch, roll, elbow) in degrees, and the drumming oscillation.
_REST = np.array([6.0, 8.0, 12.0])
_DRUM_MEAN = np.array([40.0, 15.0, 55.0])
_DRUM_AMP = np.array([12.0, 4.0, 20.0])
_TWIST_DEG = 20.0  # forearms turned in toward the midline, as drummers hold them

# Body dimensions of the reference performer (metres), close to MSR medians.
_BONES = {
    "spine": 0.22, "neck": 0.48, "head": 0.25, "shoulder_half": 0.19, "shoulder_drop": 0.03,
    "upper_arm": 0.27, "forearm": 0.27, "hand": 0.07, "hip_half": 0.10, "hip_drop": 0.06,
    "thigh": 0.44, "shin": 0.42, "foot": 0.10,
}
_J = {name: i for i, name in enumerate(KINECT_V1.joints)}


def _smoothstep5(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk ramp 0 -> 1 on x in [0, 1] (clipped outside)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class DemoPerformer:
    """A seeded synthetic puppeteer.

    Parameters
    ----------
    seed : int
        Seeds body size, facing, sway, noise, lost frames and glitches.
    seconds : float
        Clip length; the script's phases scale with it.
    fps : float
        Frame rate.
    noise_m : float
        Standard deviation of the per-axis sensor noise in metres (the default
        0.006 gives about 1 cm mean 3D error).
    lost_rate : float
        Fraction of lost frames (all joints invalid).
    glitches : bool
        Whether to add the 2-3 frame wrist jumps (one per 10 s).
    """

    def __init__(self, seed: int = 0, seconds: float = DEMO_SECONDS, fps: float = DEMO_FPS,
                 noise_m: float = 0.006, lost_rate: float = 0.005, glitches: bool = True) -> None:
        if not (seconds > 0 and fps > 0):
            raise ValueError(f"seconds and fps must be positive, got {seconds} and {fps}")
        if not 0.0 <= lost_rate < 0.5:
            raise ValueError(f"lost_rate must be in [0, 0.5), got {lost_rate}")
        self.seed = int(seed)
        self.seconds = float(seconds)
        self.fps = float(fps)
        self.noise_m = float(noise_m)
        self.lost_rate = float(lost_rate)
        self.glitches = bool(glitches)
        self.n_frames = max(2, int(round(self.seconds * self.fps)))
        self.times = np.arange(self.n_frames) / self.fps
        self._clip: SkeletonClip | None = None
        self._truth: np.ndarray | None = None

    # -- script -----------------------------------------------------------
    def _arm_angles(self) -> np.ndarray:
        """Ground-truth (pitch, roll, elbow) per arm, shape (n_frames, 2, 3), degrees."""
        t = self.times
        edges = np.cumsum((0.0,) + _PHASES) * self.seconds
        _, raise_, drum, lower, _ = (edges[i:i + 2] for i in range(5))
        # Tempo per third of the drum phase, blended over 0.5 s; integrating the
        # frequency keeps the phase continuous at each tempo change.
        third = (drum[1] - drum[0]) / 3.0
        freq = np.full_like(t, _TEMPI[0])
        for k in (1, 2):
            start = drum[0] + k * third
            freq += (_TEMPI[k] - _TEMPI[k - 1]) * _smoothstep5((t - start) / 0.5)
        phase = 2.0 * np.pi * np.concatenate(([0.0], np.cumsum(freq[:-1]) / self.fps))
        phase -= phase[min(int(np.searchsorted(t, drum[0])), t.size - 1)]  # beat 0 at the drum start
        # Amplitude fades in over the first beat and out over the last one.
        fade = min(1.0 / _TEMPI[0], (drum[1] - drum[0]) / 4.0)
        amp = _smoothstep5((t - drum[0]) / fade) * _smoothstep5((drum[1] - t) / fade)
        lift = _smoothstep5((t - raise_[0]) / (raise_[1] - raise_[0])) \
            - _smoothstep5((t - lower[0]) / (lower[1] - lower[0]))
        mean = _REST + lift[:, None] * (_DRUM_MEAN - _REST)  # (n, 3)
        out = np.empty((t.size, 2, 3))
        for side, offset in ((0, 0.0), (1, np.pi)):  # the hands alternate
            wave = np.sin(phase + offset)
            osc = np.stack([wave, np.cos(phase + offset), wave], axis=1)  # roll leads by a quarter beat
            out[:, side, :] = mean + amp[:, None] * _DRUM_AMP * osc
        return out

    # -- body ------------------------------------------------------------
    def _build(self) -> tuple[SkeletonClip, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        n, t = self.n_frames, self.times
        size = rng.uniform(0.95, 1.05)
        bone = {k: v * size for k, v in _BONES.items()}
        yaw = np.deg2rad(rng.uniform(-10.0, 10.0))  # not quite square to the sensor
        sway_f = rng.uniform(0.15, 0.3, size=3)
        sway_p = rng.uniform(0.0, 2.0 * np.pi, size=3)
        lean = np.deg2rad(4.0 + 2.0 * np.sin(2.0 * np.pi * sway_f[0] * t + sway_p[0]))  # (n,)
        arms = self._arm_angles()

        # Pelvis frame (upright, yawed): forward is toward the sensor (-z).
        f0 = np.array([np.sin(yaw), 0.0, -np.cos(yaw)])
        l0 = np.array([-np.cos(yaw), 0.0, -np.sin(yaw)])
        y = np.array([0.0, 1.0, 0.0])
        # Torso frame: lean tilts up toward forward about the left axis.
        cl, sl = np.cos(lean)[:, None], np.sin(lean)[:, None]
        u = cl * y + sl * f0
        f = cl * f0 - sl * y
        l = np.broadcast_to(l0, (n, 3))

        hip_center = np.array([0.0, 0.10, 2.5]) + np.stack([
            0.015 * np.sin(2 * np.pi * sway_f[1] * t + sway_p[1]),
            0.004 * np.sin(2 * np.pi * 2 * sway_f[1] * t + sway_p[2]),
            0.012 * np.sin(2 * np.pi * sway_f[2] * t + sway_p[2]),
        ], axis=1)
        pos = np.empty((n, KINECT_V1.n_joints, 3))
        pos[:, _J["hip_center"]] = hip_center
        pos[:, _J["spine"]] = hip_center + bone["spine"] * u
        neck = hip_center + bone["neck"] * u
        pos[:, _J["neck"]] = neck
        pos[:, _J["head"]] = neck + bone["head"] * u
        for side, sign in (("left", 1.0), ("right", -1.0)):
            out = sign * l
            k = 0 if side == "left" else 1
            pitch, roll, elbow = (np.deg2rad(arms[:, k, i])[:, None] for i in range(3))
            shoulder = neck + bone["shoulder_half"] * out - bone["shoulder_drop"] * u
            a = np.cos(roll) * (np.cos(pitch) * (-u) + np.sin(pitch) * f) + np.sin(roll) * out
            bend = np.cos(pitch) * f + np.sin(pitch) * u  # perpendicular to a, in the pitch plane
            # Unit normal of the pitch plane, turned to point away from the body.
            outward = _unit(np.cross(a, bend))
            outward *= np.sign(np.sum(outward * out, axis=1, keepdims=True) + 1e-12)
            tw = np.deg2rad(_TWIST_DEG)
            bend = np.cos(tw) * bend - np.sin(tw) * outward
            fore = np.cos(elbow) * a + np.sin(elbow) * bend
            elbow_p = shoulder + bone["upper_arm"] * a
            wrist = elbow_p + bone["forearm"] * fore
            pos[:, _J[f"{side}_shoulder"]] = shoulder
            pos[:, _J[f"{side}_elbow"]] = elbow_p
            pos[:, _J[f"{side}_wrist"]] = wrist
            pos[:, _J[f"{side}_hand"]] = wrist + bone["hand"] * fore
            # Legs hang from the pelvis, which does not lean.
            hip = hip_center + sign * bone["hip_half"] * l0 - bone["hip_drop"] * y
            knee = hip - bone["thigh"] * y
            ankle = knee - bone["shin"] * y
            pos[:, _J[f"{side}_hip"]] = hip
            pos[:, _J[f"{side}_knee"]] = knee
            pos[:, _J[f"{side}_ankle"]] = ankle
            pos[:, _J[f"{side}_foot"]] = ankle + bone["foot"] * f0 - 0.04 * size * y

        truth = np.zeros((n, len(HUMAN_ANGLES)))
        col = {name: i for i, name in enumerate(HUMAN_ANGLES)}
        for k, side in enumerate(("left", "right")):
            truth[:, col[f"{side}_shoulder_pitch"]] = arms[:, k, 0]
            truth[:, col[f"{side}_shoulder_roll"]] = arms[:, k, 1]
            truth[:, col[f"{side}_elbow"]] = arms[:, k, 2]
        truth[:, col["torso_lean"]] = np.rad2deg(lean)

        pos += rng.normal(0.0, self.noise_m, size=pos.shape)
        glitch_list = self._add_glitches(pos, rng)
        valid = np.ones((n, KINECT_V1.n_joints), dtype=bool)
        lost = self._pick_lost(rng, exclude={i for _j, s, g in glitch_list for i in range(s, s + g)})
        valid[lost] = False
        meta = {
            "format": "demo", "seed": self.seed, "fps": self.fps,
            "lost_frames": [int(i) for i in lost],
            "glitches": [{"joint": j, "start": s, "frames": g} for j, s, g in glitch_list],
            "phases_s": dict(zip(("rest", "raise", "drum", "lower", "rest_end"),
                                 (float(v) for v in np.cumsum(_PHASES) * self.seconds))),
        }
        clip = SkeletonClip(joint_set=KINECT_V1, times=self.times.copy(), positions=pos, valid=valid,
                            source=self.url, meta=meta)
        return clip, truth

    def _add_glitches(self, pos: np.ndarray, rng: np.random.Generator) -> list[tuple[str, int, int]]:
        """Move a wrist (and its hand) away for 2-3 frames, in the drumming phase."""
        if not self.glitches:
            return []
        n = self.n_frames
        count = max(1, int(round(self.seconds / 10.0)))
        lo = int(n * (_PHASES[0] + _PHASES[1]))
        hi = int(n * (1.0 - _PHASES[3] - _PHASES[4])) - 3
        if hi - lo < 10 * count:
            return []
        # Evenly spaced slots keep glitches apart, so each is an isolated jump.
        slots = np.linspace(lo, hi, count + 1)
        out = []
        for k in range(count):
            start = int(rng.integers(int(slots[k]), int(slots[k + 1]) - 3))
            length = int(rng.integers(2, 4))
            side = ("left", "right")[int(rng.integers(0, 2))]
            jump = _unit(rng.normal(size=3)) * rng.uniform(0.15, 0.30)
            for joint in (f"{side}_wrist", f"{side}_hand"):
                pos[start:start + length, _J[joint]] += jump
            out.append((f"{side}_wrist", start, length))
        return out

    def _pick_lost(self, rng: np.random.Generator, exclude: set[int]) -> np.ndarray:
        n = self.n_frames
        count = int(round(n * self.lost_rate))
        if count == 0 and self.lost_rate > 0 and n >= 100:
            count = 1
        candidates = np.array([i for i in range(5, n - 5) if i not in exclude and i - 1 not in exclude
                               and i + 1 not in exclude], dtype=int)
        if count == 0 or candidates.size == 0:
            return np.zeros(0, dtype=int)
        return np.sort(rng.choice(candidates, size=min(count, candidates.size), replace=False))

    # -- public ------------------------------------------------------------
    @property
    def url(self) -> str:
        """The ``demo://`` address that reproduces this performer."""
        return f"demo://?seconds={self.seconds:g}&seed={self.seed}&fps={self.fps:g}"

    def clip(self) -> SkeletonClip:
        """The whole performance, shape (n_frames, 20, 3) positions in metres.

        Returns
        -------
        SkeletonClip
            Kinect v1 joint set; ``meta`` holds ``lost_frames`` (indices),
            ``glitches`` (joint, start frame, frame count) and ``phases_s``
            (end time of each phase). A fresh copy on every call.
        """
        if self._clip is None:
            self._clip, self._truth = self._build()
        c = self._clip
        return SkeletonClip(joint_set=c.joint_set, times=c.times.copy(), positions=c.positions.copy(),
                            valid=c.valid.copy(), source=c.source, meta=dict(c.meta))

    def true_angles(self) -> JointTrajectory:
        """Ground-truth human angles (degrees) at the clip's frame times.

        Returns
        -------
        JointTrajectory
            Columns :data:`core.trajectory.HUMAN_ANGLES`, shape (n_frames, 8),
            valid everywhere (the truth exists in lost frames too); ``meta``
            repeats ``lost_frames`` and ``glitches`` so checks can skip them.
        """
        clip = self.clip()
        assert self._truth is not None
        return JointTrajectory(times=clip.times.copy(), angles=self._truth.copy(), joints=HUMAN_ANGLES,
                               source=self.url + "#truth",
                               meta={"lost_frames": clip.meta["lost_frames"], "glitches": clip.meta["glitches"]})

    def frames(self, realtime: bool = False, loop: bool = False) -> Iterator[SkeletonFrame]:
        """Yield the performance one :class:`SkeletonFrame` at a time.

        Parameters
        ----------
        realtime : bool
            Pace the frames at ``fps`` on ``time.monotonic()`` (sleeping between
            them); otherwise yield as fast as the consumer takes them.
        loop : bool
            Start over at the end, forever; times keep increasing by one
            frame period across the seam.

        Yields
        ------
        SkeletonFrame
            ``time`` is the performance clock in seconds (not wall time).
        """
        clip = self.clip()
        period = 1.0 / self.fps
        start = _time.monotonic()
        k = 0
        offset = 0.0
        while True:
            for i in range(clip.n_frames):
                if realtime:
                    delay = start + k * period - _time.monotonic()
                    if delay > 0:
                        _time.sleep(delay)
                yield SkeletonFrame(joint_set=clip.joint_set, time=float(clip.times[i] + offset),
                                    positions=clip.positions[i].copy(), valid=clip.valid[i].copy())
                k += 1
            if not loop:
                return
            offset += float(clip.times[-1]) + period


def demo_clip(seconds: float = DEMO_SECONDS, seed: int = 0, fps: float = DEMO_FPS) -> SkeletonClip:
    """Shortcut: ``DemoPerformer(seed, seconds, fps).clip()``."""
    return DemoPerformer(seed=seed, seconds=seconds, fps=fps).clip()
