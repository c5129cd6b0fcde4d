"""Gesture descriptor invariances and the recogniser on real recordings (cross-subject)."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import CancelledError
from core.game.dataset import load_msr_folder
from core.game.features import FeatureError, descriptor, mirror_points, point_roles, take_points
from core.game.recogniser import GestureRecogniser, RecogniserError
from core.io.msr import read_msr
from core.joint_sets import KINECT_V1
from core.skeleton import SkeletonClip

ROLES = point_roles(KINECT_V1)


def _moved(clip: SkeletonClip, yaw_deg: float = 0.0, scale: float = 1.0, shift=(0.0, 0.0, 0.0)) -> SkeletonClip:
    th = np.radians(yaw_deg)
    rot = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    pos = (clip.positions @ rot.T) * scale + np.asarray(shift)
    return SkeletonClip(clip.joint_set, clip.times, pos, clip.valid, source="moved")


@pytest.mark.needs_data
def test_descriptor_ignores_where_the_player_stands_and_their_size(msr_files):
    clip = read_msr(msr_files[0])
    base = descriptor(take_points(clip, ROLES), ROLES)
    moved = _moved(clip, yaw_deg=35.0, scale=1.2, shift=(0.8, -0.1, 1.0))
    assert np.allclose(descriptor(take_points(moved, ROLES), ROLES), base, atol=1e-9)


@pytest.mark.needs_data
def test_descriptor_of_a_mirrored_take_differs_and_mirroring_twice_is_identity(msr_files):
    pts = take_points(read_msr(msr_files[0]), ROLES)   # a01: high arm wave, right hand
    twice = mirror_points(mirror_points(pts, ROLES), ROLES)
    assert np.allclose(twice, pts)
    assert not np.allclose(descriptor(mirror_points(pts, ROLES), ROLES), descriptor(pts, ROLES))


def test_a_take_without_tracked_frames_is_refused_with_its_name():
    n = 10
    clip = SkeletonClip(KINECT_V1, np.arange(n) / 30.0, np.zeros((n, 20, 3)), np.zeros((n, 20), bool),
                        source="empty.txt")
    with pytest.raises(FeatureError, match="empty.txt"):
        take_points(clip, ROLES)
    with pytest.raises(RecogniserError, match="take 1 of 'wave'"):
        GestureRecogniser().fit([("wave", clip), ("clap", clip)])


@pytest.mark.needs_data
def test_one_class_is_not_a_vocabulary(msr_files):
    clip = read_msr(msr_files[0])
    with pytest.raises(RecogniserError, match="at least 2 classes"):
        GestureRecogniser().fit([("wave", clip), ("wave", clip)])


@pytest.mark.needs_data
def test_cancel_stops_training(msr_files):
    takes = [("a", read_msr(msr_files[0])), ("b", read_msr(msr_files[-1]))]
    with pytest.raises(CancelledError):
        GestureRecogniser().fit(takes, progress=lambda done, total: False)


@pytest.mark.needs_data
def test_recogniser_tells_unseen_subjects_distinct_actions_apart(msr_dir):
    # Clap, bend, forward kick, jogging, golf swing: learned from subjects 1, 3, 5, judged on 2 and 4 (unseen).
    keep = {"a10", "a13", "a14", "a16", "a19"}
    train = [t for t in load_msr_folder(msr_dir, [1, 3, 5]) if t.label in keep]
    test = [t for t in load_msr_folder(msr_dir, [2, 4]) if t.label in keep]
    rec = GestureRecogniser().fit([(t.label, t.clip) for t in train])
    got = [rec.classify(t.clip) for t in test]
    accuracy = np.mean([g.name == t.label for g, t in zip(got, test)])
    assert len(test) >= 20 and accuracy >= 0.9
    for g in got:
        assert set(g.scores) == keep and abs(sum(g.scores.values()) - 1.0) < 1e-9
        assert g.confidence == max(g.scores.values())


@pytest.mark.needs_data
def test_two_class_vocabulary_scores_both_classes(msr_dir):
    takes = [t for t in load_msr_folder(msr_dir, [1, 3]) if t.label in ("a10", "a14")]
    rec = GestureRecogniser().fit([(t.label, t.clip) for t in takes])
    test = [t for t in load_msr_folder(msr_dir, [5]) if t.label in ("a10", "a14")]
    assert all(rec.classify(t.clip).name == t.label for t in test)


@pytest.mark.needs_data
def test_symmetric_gesture_is_recognised_with_the_other_hand(msr_dir):
    # High arm wave (right hand) vs forward kick; a mirrored wave is a left-hand wave.
    train = [t for t in load_msr_folder(msr_dir, [1, 3]) if t.label in ("a01", "a14")]
    probe = next(t for t in load_msr_folder(msr_dir, [5]) if t.label == "a01").clip
    left = SkeletonClip(probe.joint_set, probe.times, probe.positions * np.array([-1.0, 1.0, 1.0]), probe.valid)
    # The x-flip makes a left-handed wave whose labels still say right: swap the labelled sides back.
    idx = {n: i for i, n in enumerate(KINECT_V1.joints)}
    order = [idx.get(n.replace("left_", "R_").replace("right_", "left_").replace("R_", "right_"), i)
             for i, n in enumerate(KINECT_V1.joints)]
    left = SkeletonClip(probe.joint_set, probe.times, left.positions[:, order], probe.valid[:, order])
    sym = GestureRecogniser().fit([(t.label, t.clip) for t in train], symmetric={"a01"})
    assert sym.classify(left).name == "a01"
    assert sym.classify(probe).name == "a01"


def test_ridge_matches_scikit_learn():
    sklearn_linear = pytest.importorskip("sklearn.linear_model")
    from core.game.recogniser import fit_ridge

    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 120))
    y = np.r_[rng.integers(0, 4, size=30), np.full(10, 3)]  # unbalanced: class 3 is a "null" class
    coef, intercept = fit_ridge(x, y, 4, alpha=7.0)
    ref = sklearn_linear.RidgeClassifier(alpha=7.0).fit(x, y)
    assert np.allclose(coef, ref.coef_, atol=1e-8) and np.allclose(intercept, ref.intercept_, atol=1e-8)
