"""Gesture recogniser: the descriptor of :mod:`core.game.features` and a ridge classifier.

Method (chosen by measurement, docs/game.md): each labelled take becomes one
fixed-length descriptor; the descriptors are standardised and a one-vs-all
ridge classifier (scikit-learn ``RidgeClassifier``) is fitted. Ridge was the
best of the linear and non-linear classifiers we compared on the same
descriptor (logistic regression, linear and RBF SVMs, random forests, extra
trees, 1-NN) and also the cheapest: one linear solve, so a vocabulary trains
in well under a second on one core and a clip is classified with one matrix
product. scikit-learn does the heavy part because it is well kept, exact and
already the reference implementation of these estimators.

The model itself is never stored: the vocabulary stores its takes (see
:mod:`core.game.vocabulary`) and the recogniser is refitted from them, so a
stored vocabulary cannot hold a model that disagrees with its takes.

Confidences are ``softmax(TEMPERATURE * decision)`` over the classes: a
monotone score in [0, 1] that sums to 1, not a calibrated probability.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

from core.errors import CancelledError, UPGError
from core.game.features import FeatureError, descriptor, mirror_points, point_roles, take_points
from core.skeleton import SkeletonClip

#: Ridge penalty on standardised descriptors (fixed before any measurement on the test subjects' data).
RIDGE_ALPHA = 1000.0
#: Scale of the decision values before the softmax (decisions are about -1 .. 1).
TEMPERATURE = 8.0
#: Label of the null class (idle, random motion) when the vocabulary has null takes.
NULL_CLASS = "_null"

Progress = Callable[[int, int], object]


class RecogniserError(UPGError, ValueError):
    """A vocabulary that cannot be learned (too few classes or takes, no usable take)."""


@dataclass(frozen=True)
class Classification:
    """The recogniser's answer for one clip.

    Attributes
    ----------
    name : str
        Best class (may be :data:`NULL_CLASS`).
    confidence : float
        Its softmax score in [0, 1].
    scores : dict of str to float
        Softmax score of every class (sums to 1).
    """

    name: str
    confidence: float
    scores: dict[str, float] = field(default_factory=dict)


class GestureRecogniser:
    """Learns gesture classes from labelled takes and classifies segmented clips.

    Parameters
    ----------
    alpha : float
        Ridge penalty.
    """

    def __init__(self, alpha: float = RIDGE_ALPHA) -> None:
        self.alpha = float(alpha)
        self.roles: tuple[str, ...] = ()
        self.classes: tuple[str, ...] = ()
        self.train_time_s = 0.0
        self.n_takes = 0
        self._mean: np.ndarray | None = None
        self._scale: np.ndarray | None = None
        self._coef: np.ndarray | None = None
        self._intercept: np.ndarray | None = None

    # -- learning -----------------------------------------------------------------------------
    def fit(self, takes: Sequence[tuple[str, SkeletonClip]], symmetric: Iterable[str] = (),
            progress: Progress | None = None) -> "GestureRecogniser":
        """Learn from labelled takes.

        Parameters
        ----------
        takes : sequence of (str, SkeletonClip)
            Class name and take. Use :data:`NULL_CLASS` for idle / random motion.
        symmetric : iterable of str
            Classes whose mirror image is the same gesture (a wave with either
            hand): their takes are also learned mirrored.
        progress : callable (done, total) -> object, optional
            Called after each take; returning ``False`` cancels.

        Raises
        ------
        RecogniserError
            Fewer than 2 classes, or a take that cannot be described (names it).
        CancelledError
            ``progress`` returned False.
        """
        from sklearn.linear_model import RidgeClassifier

        if not takes:
            raise RecogniserError("no takes to learn from")
        t0 = time.perf_counter()
        self.roles = point_roles(takes[0][1].joint_set)
        sym = set(symmetric)
        rows: list[np.ndarray] = []
        labels: list[str] = []
        for i, (name, clip) in enumerate(takes):
            try:
                pts = take_points(clip, self.roles)
            except FeatureError as exc:
                raise RecogniserError(f"take {i + 1} of {name!r} ({clip.source or 'unnamed'}): {exc}") from None
            rows.append(descriptor(pts, self.roles))
            labels.append(name)
            if name in sym:
                rows.append(descriptor(mirror_points(pts, self.roles), self.roles))
                labels.append(name)
            if progress is not None and progress(i + 1, len(takes)) is False:
                raise CancelledError("gesture training cancelled")
        if len(set(labels)) < 2:
            raise RecogniserError(f"need at least 2 classes to tell apart, got {sorted(set(labels))}")
        x = np.stack(rows)
        self._mean = x.mean(axis=0)
        scale = x.std(axis=0)
        self._scale = np.where(scale > 1e-9, scale, 1.0)
        model = RidgeClassifier(alpha=self.alpha).fit((x - self._mean) / self._scale, labels)
        self.classes = tuple(str(c) for c in model.classes_)
        coef = np.atleast_2d(model.coef_)
        intercept = np.atleast_1d(model.intercept_)
        if len(self.classes) == 2:  # sklearn keeps one column for two classes: make it one-vs-all
            coef = np.vstack([-coef, coef])
            intercept = np.array([-intercept[0], intercept[0]])
        self._coef, self._intercept = coef, intercept
        self.n_takes = len(takes)
        self.train_time_s = time.perf_counter() - t0
        return self

    @property
    def fitted(self) -> bool:
        return self._coef is not None

    @property
    def n_parameters(self) -> int:
        """Numbers the fitted model holds (weights, intercepts, standardisation)."""
        if self._coef is None:
            return 0
        return int(self._coef.size + self._intercept.size + self._mean.size + self._scale.size)

    # -- classifying --------------------------------------------------------------------------
    def decision(self, points: np.ndarray) -> np.ndarray:
        """Decision value per class for body-frame points (n_frames, P, 3) -> shape (n_classes,)."""
        if self._coef is None:
            raise RecogniserError("the recogniser has not been trained")
        z = (descriptor(points, self.roles) - self._mean) / self._scale
        # Elementwise, not a BLAS product: a multithreaded gemv costs more than it saves at this size.
        return (self._coef * z).sum(axis=1) + self._intercept

    def classify_points(self, points: np.ndarray) -> Classification:
        """Classify body-frame points of one take, shape (n_frames, len(roles), 3)."""
        d = TEMPERATURE * self.decision(points)
        p = np.exp(d - d.max())
        p /= p.sum()
        k = int(np.argmax(p))
        return Classification(self.classes[k], float(p[k]), dict(zip(self.classes, p.tolist())))

    def classify(self, clip: SkeletonClip) -> Classification:
        """Classify one segmented take.

        Raises
        ------
        FeatureError
            The clip has fewer than 3 tracked frames or no torso.
        """
        return self.classify_points(take_points(clip, self.roles))
