"""Live gesture spotting: a sliding-window recogniser with a null class that says when a gesture completed.

Every :data:`HOP_S` of stream time the spotter classifies the windows that end
at the newest frame, one per window length (the shortest, median and longest
take of the vocabulary). The best gesture score over those windows rises while
a gesture is being performed and peaks when the window covers it exactly, that
is when it has just ended. An event is emitted when that peak is over: the
candidate's score has been at or above :data:`THRESHOLD` and has not improved
for :data:`PATIENCE` hops (or has fallen below the threshold). So the spotter
waits one or two hops after the gesture's end, never for a fixed long delay.

Rejection is a learned null class (idle, random arm motion, and the first and
last fifths of gesture takes, so a window on a gesture's onset or ending
alone counts as "no gesture yet") plus the threshold. After an event,
windows that overlap it are ignored (the same motion is not reported twice).

All times are the source's frame clock (``SkeletonFrame.time``), so the
spotter can be fed a recording as fast as it is read (tests, benchmarks) or
live frames as they come.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from core.game.features import FeatureError, window_points
from core.game.recogniser import NULL_CLASS, GestureRecogniser
from core.skeleton import SkeletonClip, SkeletonFrame

#: Stream time between two classifications (s).
HOP_S = 0.1
#: Lowest score of the best class for an event.
THRESHOLD = 0.6
#: Hops without a better score after which the candidate's peak counts as over.
PATIENCE = 2
#: Window lengths closer than this (s) are merged into one.
MERGE_S = 0.3
#: Least frames a window must hold to be classified.
MIN_FRAMES = 6
#: Share of a gesture take cut from its start and from its end as a null-class example. Until 24 Dec these
#: were halves, but half of a held gesture (``halt``: raise, hold, lower) carries most of its shape, so the
#: null class took most halts. Chosen on streams of seeds the benchmark does not use (teacher 200, players
#: 3, 4, 6; 115 gestures): halves 94 detected / 0 false, 0.4: 101 / 0, 0.3: 105 / 0, 0.2: 111 / 0, none: 107 / 1.
PARTIAL_FRACTION = 0.2


@dataclass(frozen=True)
class GestureEvent:
    """A gesture the player completed.

    Attributes
    ----------
    name : str
    confidence : float
        The recogniser's score for it at its peak, in [0, 1].
    start, end : float
        The window that scored best (s, source clock).
    emitted_at : float
        Source time of the frame after which the event was emitted.
    """

    name: str
    confidence: float
    start: float
    end: float
    emitted_at: float


def vocabulary_window_lengths(takes: list[tuple[str, SkeletonClip]]) -> tuple[float, ...]:
    """Window lengths (s): each gesture class's median take duration (null takes excluded).

    Lengths closer than :data:`MERGE_S` are merged (their mean is kept), so a
    vocabulary of similar gestures costs one window, not one per class.
    """
    by_class: dict[str, list[float]] = {}
    for name, clip in takes:
        if name != NULL_CLASS and clip.duration > 0:
            by_class.setdefault(name, []).append(clip.duration)
    if not by_class:
        raise ValueError("no gesture takes with a duration")
    medians = sorted(float(np.median(v)) for v in by_class.values())
    groups: list[list[float]] = [[medians[0]]]
    for m in medians[1:]:
        if m - groups[-1][0] < MERGE_S:
            groups[-1].append(m)
        else:
            groups.append([m])
    return tuple(round(float(np.mean(g)), 3) for g in groups)


def null_windows(takes: list[tuple[str, SkeletonClip]], lengths: tuple[float, ...],
                 rng: np.random.Generator | None = None) -> list[SkeletonClip]:
    """Extra null-class takes: each gesture's onset and ending (:data:`PARTIAL_FRACTION` of it), and windows
    of each spotter length cut from the null takes."""
    rng = rng or np.random.default_rng(0)
    out = []
    for name, clip in takes:
        n = clip.n_frames
        if name != NULL_CLASS:
            # at least a classifiable window: at 15 fps a fifth of a 1.5 s take is 4 frames
            k = max(MIN_FRAMES, int(round(PARTIAL_FRACTION * n)))
            if 2 * k <= n:
                out += [_cut(clip, 0, k), _cut(clip, n - k, n)]
            continue
        for length in lengths:
            k = int(round(length * clip.frame_rate)) if clip.frame_rate > 0 else 0
            if k < MIN_FRAMES or k > n:
                continue
            for start in rng.integers(0, n - k + 1, size=3):
                out.append(_cut(clip, int(start), int(start) + k))
    return out


def _cut(clip: SkeletonClip, a: int, b: int) -> SkeletonClip:
    return SkeletonClip(clip.joint_set, clip.times[a:b], clip.positions[a:b], clip.valid[a:b], source=clip.source)


def train_spotter_recogniser(takes: list[tuple[str, SkeletonClip]], symmetric=(), progress=None
                             ) -> tuple[GestureRecogniser, tuple[float, ...]]:
    """A recogniser for spotting (the takes plus the derived null windows) and its window lengths."""
    lengths = vocabulary_window_lengths(takes)
    extra = [(NULL_CLASS, c) for c in null_windows(takes, lengths)]
    return GestureRecogniser().fit(list(takes) + extra, symmetric, progress=progress), lengths


class GestureSpotter:
    """Feed frames in time order with :meth:`push`; collect :class:`GestureEvent` objects.

    Parameters
    ----------
    recogniser : GestureRecogniser
        Trained with a :data:`NULL_CLASS` (see :func:`train_spotter_recogniser`).
    lengths : tuple of float
        Window lengths (s).
    threshold, hop_s, patience : see the module constants.
    """

    def __init__(self, recogniser: GestureRecogniser, lengths: tuple[float, ...], threshold: float = THRESHOLD,
                 hop_s: float = HOP_S, patience: int = PATIENCE) -> None:
        if NULL_CLASS not in recogniser.classes:
            raise ValueError("the spotter needs a recogniser trained with a null class (idle / random takes)")
        self.recogniser = recogniser
        self.lengths = tuple(lengths)
        self.threshold = float(threshold)
        self.hop_s = float(hop_s)
        self.patience = int(patience)
        self._frames: collections.deque[SkeletonFrame] = collections.deque()
        self._next_hop: float | None = None
        self._candidate: tuple[str, float, float, float] | None = None  # name, score, start, end
        self._stale = 0
        self._quiet_until = -np.inf
        #: The latest class scores (best window per class), for displays.
        self.scores: dict[str, float] = {}

    def reset(self) -> None:
        """Forget the buffered frames and any candidate (a new player, a source switch)."""
        self._frames.clear()
        self._next_hop = None
        self._candidate = None
        self._stale = 0
        self._quiet_until = -np.inf
        self.scores = {}

    def push(self, frame: SkeletonFrame) -> list[GestureEvent]:
        """Add one frame; return the events completed with it (usually none)."""
        if self._frames and frame.time <= self._frames[-1].time:
            return []  # out of order or repeated: ignore, as the sources do
        self._frames.append(frame)
        horizon = frame.time - max(self.lengths) - 0.5
        while self._frames and self._frames[0].time < horizon:
            self._frames.popleft()
        if self._next_hop is None:
            self._next_hop = frame.time + self.hop_s
        if frame.time < self._next_hop:
            return []
        self._next_hop += self.hop_s * max(1, int((frame.time - self._next_hop) // self.hop_s) + 1)
        return self._step(frame.time)

    def _step(self, now: float) -> list[GestureEvent]:
        best = self._best_window(now)
        events = []
        if best is not None:
            name, score, start = best
            if self._candidate is None:
                if name != NULL_CLASS and score >= self.threshold and start >= self._quiet_until:
                    self._candidate, self._stale = (name, score, start, now), 0
            elif name == self._candidate[0] and score > self._candidate[1]:
                self._candidate, self._stale = (name, score, start, now), 0
            else:
                self._stale += 1
        elif self._candidate is not None:
            self._stale += 1
        if self._candidate is not None and self._stale >= self.patience:
            name, score, start, end = self._candidate
            events.append(GestureEvent(name, score, start, end, now))
            self._quiet_until = end
            self._candidate = None
        return events

    def _best_window(self, now: float) -> tuple[str, float, float] | None:
        """(class, score, window start) of the best-scoring window ending now; None without enough frames."""
        frames = list(self._frames)
        times = np.array([f.time for f in frames])
        best: tuple[str, float, float] | None = None
        scores: dict[str, float] = {}
        positions = None
        for length in self.lengths:
            first = int(np.searchsorted(times, now - length - 1e-9))
            if len(frames) - first < MIN_FRAMES or times[first] > now - 0.8 * length:
                continue
            if positions is None:
                positions = np.stack([f.positions for f in frames])
                valid = np.stack([f.valid for f in frames])
                positions = np.where(valid[..., None], positions, np.nan)
            window = positions[first:]
            if np.isnan(window).all(axis=(1, 2)).sum() > len(window) // 2:
                continue  # mostly lost: the player left
            try:
                got = self.recogniser.classify_points(window_points(window, frames[0].joint_set,
                                                                             self.recogniser.roles))
            except FeatureError:
                continue
            for k, v in got.scores.items():
                scores[k] = max(scores.get(k, 0.0), v)
            gesture = max(((k, v) for k, v in got.scores.items() if k != NULL_CLASS), key=lambda kv: kv[1])
            label = gesture if gesture[1] >= got.scores.get(NULL_CLASS, 0.0) else (NULL_CLASS, got.scores[NULL_CLASS])
            if best is None or (label[0] != NULL_CLASS and (best[0] == NULL_CLASS or label[1] > best[1])):
                best = (label[0], label[1], float(times[first]))
        if scores:
            self.scores = scores
        return best


def spot_clip(spotter: GestureSpotter, clip: SkeletonClip) -> list[GestureEvent]:
    """Feed a whole recording through the spotter, frame by frame; return every event."""
    events = []
    for i in range(clip.n_frames):
        events += spotter.push(clip.frame(i))
    return events
