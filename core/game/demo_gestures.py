"""The demo performer plays gestures: a scripted sequence with exact ground truth, so the game works without a sensor.

:class:`GesturePerformer` is the demo puppeteer of :mod:`core.demo` (same body,
sensor noise, sway and lost frames) whose arms follow a script of gestures,
idle spells and random arm motion instead of the drumming routine. Every
gesture is drawn fresh per occurrence (amplitude +-12 %, duration +-15 %,
seeded), so two takes of one gesture are never the same and teaching takes
differ from the ones the spotter later sees.

Gestures (arm angles in the demo's convention: pitch 0 hanging, 90 forward,
180 overhead; roll + sideways; elbow 0 straight):

============  =====================================================  =========
name          what the arms do                                       symmetric
============  =====================================================  =========
``wave``      right arm up and out, forearm waves twice              yes
``raise``     both arms straight up overhead and back down           no
``flap``      both arms lifted sideways and lowered, twice           no
``punch``     right fist driven forward from a bent elbow, once      yes
``halt``      right arm raised forward above the shoulder, held      yes
============  =====================================================  =========

``idle`` holds the rest pose; ``random`` moves both arms along smooth random
paths (never a gesture's shape on purpose, but nothing forbids a likeness).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.demo import DemoPerformer, _smoothstep5

#: Gesture name -> nominal duration (s).
GESTURES: dict[str, float] = {"wave": 2.0, "raise": 1.8, "flap": 2.0, "punch": 1.2, "halt": 1.5}
#: Gestures whose mirror image is the same gesture.
SYMMETRIC = frozenset({"wave", "punch", "halt"})
#: Non-gesture segment kinds.
FILLERS = ("idle", "random")
_REST = np.array([6.0, 8.0, 12.0])  # pitch, roll, elbow (degrees), the demo's rest pose


@dataclass(frozen=True)
class ScriptedEvent:
    """Ground truth: gesture ``name`` performed from ``start`` to ``end`` (s, performance clock)."""

    name: str
    start: float
    end: float


def _bump(u: np.ndarray) -> np.ndarray:
    """0 -> 1 -> 0 over u in [0, 1], minimum-jerk up over the first 30 %, down over the last 30 %."""
    return _smoothstep5(u / 0.3) * _smoothstep5((1.0 - u) / 0.3)


def gesture_arms(name: str, u: np.ndarray, amp: float = 1.0) -> np.ndarray:
    """Arm angles (pitch, roll, elbow) per arm along a gesture, shape (len(u), 2, 3), degrees.

    Parameters
    ----------
    name : str
        One of :data:`GESTURES`.
    u : ndarray
        Progress through the gesture, 0 .. 1.
    amp : float
        Scale of the excursion from rest.
    """
    env = _bump(u)
    out = np.broadcast_to(_REST, (u.size, 2, 3)).copy()
    right = 1
    if name == "wave":
        out[:, right] += env[:, None] * amp * np.array([125.0, 35.0, 20.0])
        out[:, right, 2] += env * amp * 35.0 * (1 - np.cos(2 * np.pi * 2 * np.clip((u - 0.25) / 0.5, 0, 1)))
    elif name == "raise":
        out[:, :] += env[:, None, None] * amp * np.array([165.0, 5.0, -8.0])
    elif name == "flap":
        flap = 0.5 * (1 - np.cos(2 * np.pi * 2 * u))
        out[:, :, 1] += amp * 75.0 * flap[:, None]
        out[:, :, 2] += amp * 10.0 * flap[:, None]
    elif name == "punch":
        out[:, right, 0] += env * amp * 84.0
        drive = _smoothstep5((u - 0.35) / 0.2) * _smoothstep5((0.85 - u) / 0.15)
        out[:, right, 2] += env * amp * 90.0 * (1.0 - drive)
    elif name == "halt":
        out[:, right] += env[:, None] * amp * np.array([115.0, 12.0, -10.0])
    else:
        raise ValueError(f"unknown gesture {name!r}; known: {', '.join(GESTURES)}")
    return out


def default_script(seconds: float = 60.0, seed: int = 0, fillers: tuple[str, ...] = FILLERS) -> list[tuple[str, float]]:
    """A seeded script: each gesture in turn (shuffled each round) between idle or random spells of 2-4 s.

    Returns
    -------
    list of (str, float)
        Segment kind (a gesture, ``idle`` or ``random``) and its duration.
    """
    rng = np.random.default_rng(seed)
    script: list[tuple[str, float]] = [("idle", 1.5)]
    total = 1.5
    while total < seconds:
        for g in rng.permutation(list(GESTURES)):
            d = GESTURES[str(g)] * rng.uniform(0.85, 1.15)
            gap = (str(rng.choice(fillers)), rng.uniform(2.0, 4.0))
            script += [(str(g), d), gap]
            total += d + gap[1]
            if total >= seconds:
                break
    return script


class GesturePerformer(DemoPerformer):
    """The demo performer following a gesture script.

    Parameters
    ----------
    script : list of (str, float)
        Segments (gesture name, ``idle`` or ``random``) and durations (s).
    seed : int
        Seeds the body, noise, amplitude and timing variation, random motion.
    mirror : set of str
        Gestures to perform with the other arm (mirror image).
    Other keyword arguments go to :class:`DemoPerformer`.
    """

    def __init__(self, script: list[tuple[str, float]], seed: int = 0, mirror: frozenset = frozenset(),
                 **kwargs) -> None:
        for kind, d in script:
            if kind not in GESTURES and kind not in FILLERS:
                raise ValueError(f"unknown script segment {kind!r}; use a gesture ({', '.join(GESTURES)}) "
                                 f"or {', '.join(FILLERS)}")
            if not d > 0:
                raise ValueError(f"segment {kind!r} has non-positive duration {d}")
        kwargs.setdefault("glitches", False)
        super().__init__(seed=seed, seconds=float(sum(d for _, d in script)), **kwargs)
        self.script = list(script)
        self.mirror = frozenset(mirror)
        self.truth: list[ScriptedEvent] = []

    def _arm_angles(self) -> np.ndarray:
        rng = np.random.default_rng(self.seed + 7919)
        t = self.times
        out = np.broadcast_to(_REST, (t.size, 2, 3)).copy()
        self.truth = []
        start = 0.0
        for kind, d in self.script:
            sel = (t >= start) & (t < start + d)
            u = (t[sel] - start) / d
            if kind in GESTURES:
                arms = gesture_arms(kind, u, amp=rng.uniform(0.88, 1.12))
                if kind in self.mirror:
                    arms = arms[:, ::-1]
                out[sel] = arms
                self.truth.append(ScriptedEvent(kind, start, start + d))
            elif kind == "random":
                out[sel] = _random_arms(u, d, rng)
            start += d
        return out

    @property
    def url(self) -> str:
        """A ``demo://`` address naming this performer (the default script of this length and seed)."""
        return f"demo://?script=gestures&seconds={self.seconds:g}&seed={self.seed}&fps={self.fps:g}"

    def events(self) -> list[ScriptedEvent]:
        """Ground truth of the script (builds the clip if needed)."""
        self.clip()
        return list(self.truth)

    def takes(self) -> list[tuple[str, "object"]]:
        """(segment kind, clip) for every segment: the labelled takes of a teaching session."""
        clip = self.clip()
        out = []
        start = 0.0
        for kind, d in self.script:
            sel = (clip.times >= start) & (clip.times < start + d)
            idx = np.flatnonzero(sel)
            if idx.size >= 3:
                out.append((kind, _slice(clip, idx[0], idx[-1] + 1)))
            start += d
        return out


def _random_arms(u: np.ndarray, d: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth random arm paths (sums of slow sines) that start and end at rest, shape (len(u), 2, 3)."""
    out = np.broadcast_to(_REST, (u.size, 2, 3)).copy()
    env = _smoothstep5(u / 0.2) * _smoothstep5((1.0 - u) / 0.2)
    span = np.array([45.0, 25.0, 40.0])
    for k in range(3):
        f = rng.uniform(0.2, 0.7, size=(2, 2))  # Hz, two sines per channel per arm
        ph = rng.uniform(0, 2 * np.pi, size=(2, 2))
        tt = u[:, None] * d
        for arm in range(2):
            wave = np.sin(2 * np.pi * f[arm, 0] * tt[:, 0] + ph[arm, 0]) + np.sin(2 * np.pi * f[arm, 1] * tt[:, 0] + ph[arm, 1])
            out[:, arm, k] += env * span[k] * 0.5 * (1.0 + 0.5 * wave)
    return out


def _slice(clip, a: int, b: int):
    from core.skeleton import SkeletonClip

    return SkeletonClip(clip.joint_set, clip.times[a:b].copy(), clip.positions[a:b].copy(), clip.valid[a:b].copy(),
                        source=f"{clip.source}#{clip.times[a]:.2f}-{clip.times[b - 1]:.2f}")


def teaching_vocabulary(seed: int = 100, takes_per_gesture: int = 3):
    """A :class:`~core.game.vocabulary.GestureVocabulary` taught by the demo: 3 takes per gesture plus null takes.

    The takes come from a performer with its own seed (another body, other
    amplitudes and timings than the performances the spotter is tested on).
    """
    from core.game.vocabulary import GestureVocabulary

    script: list[tuple[str, float]] = []
    rng = np.random.default_rng(seed)
    for _ in range(takes_per_gesture):
        for g, d in GESTURES.items():
            script += [(g, d * rng.uniform(0.85, 1.15)), ("idle", 0.5)]
    script += [("random", 4.0), ("idle", 3.0), ("random", 4.0), ("idle", 3.0), ("random", 4.0)]
    performer = GesturePerformer(script, seed=seed, lost_rate=0.0)
    vocab = GestureVocabulary()
    for name in GESTURES:
        vocab.add_class(name, symmetric=name in SYMMETRIC)
    for kind, clip in performer.takes():
        if kind in GESTURES:
            vocab.add_take(kind, clip)
        elif clip.duration >= 2.5:
            vocab.null_takes.append(clip)
    return vocab
