"""Gesture recogniser: the descriptor of :mod:`core.game.features` and a ridge classifier.

Method (chosen by measurement, docs/game.md): each labelled take becomes one
fixed-length descriptor; the descriptors are standardised and a one-vs-all
ridge classifier is fitted (targets +1 for the class, -1 for the others, as
scikit-learn's ``RidgeClassifier``). Ridge was the best of the classifiers we
compared on the same descriptor (logistic regression, linear and RBF SVMs,
random forests, extra trees, 1-NN) and the cheapest: one linear solve, so a
vocabulary trains in well under a second and a clip is classified with one
matrix-vector product.

Written here (:func:`fit_ridge`, a dozen lines of numpy) rather than taken
from scikit-learn: importing scikit-learn costs 2-10 s on our loaded 2-core
machine, more than the whole training, and "Teach gesture" must be usable at
once. A test checks the weights against scikit-learn's ``RidgeClassifier``.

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


def fit_ridge(x: np.ndarray, y: np.ndarray, n_classes: int, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """One-vs-all ridge regression on +-1 targets with an unpenalised intercept.

    Parameters
    ----------
    x : ndarray, shape (n_samples, n_features)
    y : ndarray of int, shape (n_samples,)
        Class index per sample, 0 .. n_classes - 1.
    n_classes : int
    alpha : float
        Penalty on the weights.

    Returns
    -------
    coef : ndarray, shape (n_classes, n_features)
    intercept : ndarray, shape (n_classes,)

    Notes
    -----
    Solved in the dual, ``W = Xc^T (Xc Xc^T + alpha I)^-1 Yc`` with centred
    ``Xc`` and ``Yc``: a (n_samples x n_samples) system, small because takes
    are far fewer than descriptor entries. Unweighted: class-balanced weights
    (scikit-learn's ``class_weight="balanced"``) were tried for the spotter's
    large null class and did no better on the demo stream (docs/game.md).
    """
    targets = -np.ones((x.shape[0], n_classes))
    targets[np.arange(x.shape[0]), y] = 1.0
    x_mean, t_mean = x.mean(axis=0), targets.mean(axis=0)
    xc, tc = x - x_mean, targets - t_mean
    gram = xc @ xc.T
    gram[np.diag_indices_from(gram)] += alpha
    dual = np.linalg.solve(gram, tc)
    coef = (xc.T @ dual).T
    return coef, t_mean - coef @ x_mean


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
        self.classes = tuple(sorted(set(labels)))
        self._coef, self._intercept = fit_ridge((x - self._mean) / self._scale,
                                                np.array([self.classes.index(l) for l in labels]),
                                                len(self.classes), self.alpha)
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
