"""Builders and comparisons shared by the tests/test_library_*.py files (no tests here)."""

from __future__ import annotations

import numpy as np

from core.io.library import Library, Motion
from core.joint_sets import bvh_joint_set
from core.skeleton import SkeletonClip
from core.trajectory import HUMAN_ANGLES, JointTrajectory
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

ROBOT_JOINTS = ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow", "l_shoulder_pitch")


def synthetic_trajectory(rng: np.random.Generator, n: int, joints=HUMAN_ANGLES, source: str = "synthetic") -> JointTrajectory:
    """Random angles with some invalid (NaN) and repaired entries."""
    times = np.cumsum(rng.uniform(0.03, 0.04, n))
    angles = rng.normal(0, 40, (n, len(joints)))
    valid = rng.random((n, len(joints))) > 0.1
    angles[~valid] = np.nan
    repaired = valid & (rng.random((n, len(joints))) > 0.9)
    return JointTrajectory(times=times, angles=angles, joints=tuple(joints), valid=valid, repaired=repaired,
                           source=source, meta={"smoothed": True, "cutoff_hz": 4.0})


def synthetic_model(rng: np.random.Generator, joints=ROBOT_JOINTS, seed: int = 7) -> LearnedMotion:
    """A model with goal schedules and 0-3 oscillators per joint, meta as a learner would fill it."""
    models = []
    for name in joints:
        k = int(rng.integers(1, 5))
        # knots at least 0.05 s apart (core.upg.limits.MIN_KNOT_SPACING_S is 0.01 s)
        goal_times = np.concatenate([[0.0], 0.1 + np.cumsum(rng.uniform(0.05, 0.9, k - 1))])
        m = int(rng.integers(0, 4))
        ka = int(rng.integers(1, 4))
        amp_times = np.concatenate([[0.0], 0.1 + np.cumsum(rng.uniform(0.05, 0.9, ka - 1))])
        models.append(JointModel(
            name,
            DiscretePart(y0=float(rng.normal()), goal_times=goal_times, goals=rng.normal(0, 30, k),
                         b=float(rng.uniform(5, 30)), d=float(rng.uniform(2, 20))),
            RhythmicPart(freq_ratio=np.arange(1, m + 1, dtype=float), phase=rng.uniform(-np.pi, np.pi, m),
                         amp_times=amp_times, amplitudes=rng.uniform(0, 20, (m, ka)),
                         a=float(rng.uniform(1, 20)), c=float(rng.uniform(1, 10))),
        ))
    return LearnedMotion(joints=tuple(models), omega=float(rng.uniform(1, 10)), duration=3.5, dt=0.005,
                         meta={"robot_profile": "bioloid", "optimiser": "cma-es",
                               "settings": {"sigma0": 0.3, "popsize": 12}, "seed": seed,
                               "metrics": {"rmse_deg": float(rng.uniform(1, 5)), "jerk": None}})


def bvh_like_clip(rng: np.random.Generator, n: int = 30) -> SkeletonClip:
    """A clip with a custom (BVH) joint set and orientations: stored in full, not by name."""
    names = ["Hips", "Spine", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand",
             "RightArm", "RightForeArm", "RightHand"]
    parents = [-1, 0, 1, 2, 1, 4, 5, 1, 7, 8]
    js = bvh_joint_set(names, parents, name="bvh")
    valid = rng.random((n, len(names))) > 0.05
    q, _ = np.linalg.qr(rng.normal(size=(n, len(names), 3, 3)))
    return SkeletonClip(joint_set=js, times=np.arange(n) / 120.0, positions=rng.normal(size=(n, len(names), 3)),
                        valid=valid, source="synthetic.bvh", orientations=q, meta={"format": "bvh", "fps": 120.0})


def rich_library(clips: list[SkeletonClip], seed: int = 0) -> Library:
    """Motions of every shape: full, recording only, model only, custom joint set, empty."""
    rng = np.random.default_rng(seed)
    lib = Library()
    for i, clip in enumerate(clips):
        n = clip.n_frames
        human = synthetic_trajectory(rng, n)
        robot = synthetic_trajectory(rng, n, joints=ROBOT_JOINTS)
        model = synthetic_model(rng, seed=i)
        m = Motion.from_model(f"motion {i} \u00e9t\u00e9", model, trajectories={"human": human, "robot": robot},
                              recording=clip)
        m.tags = ["wave", f"take-{i}"]
        m.notes = f"take {i}\nsecond line"
        lib.add(m)
    lib.add(Motion(name="recording only", recording=clips[0]))
    lib.add(Motion.from_model("model only", synthetic_model(rng)))
    lib.add(Motion(name="bvh clip", recording=bvh_like_clip(rng), tags=["bvh"]))
    lib.add(Motion(name="empty"))
    return lib


def assert_arrays_identical(a: np.ndarray | None, b: np.ndarray | None, what: str) -> None:
    assert (a is None) == (b is None), what
    if a is None:
        return
    assert a.dtype == b.dtype and a.shape == b.shape, what
    assert a.tobytes() == b.tobytes(), f"{what}: arrays differ"


def assert_motions_equal(a: Motion, b: Motion) -> None:
    """Every field equal, every array bit-for-bit."""
    for field in ("name", "tags", "notes", "created", "modified", "robot_profile", "optimiser",
                  "optimiser_settings", "seed", "metrics"):
        assert getattr(a, field) == getattr(b, field), f"{a.name}: {field}"
    assert (a.recording is None) == (b.recording is None)
    if a.recording is not None:
        ra, rb = a.recording, b.recording
        assert ra.joint_set == rb.joint_set and ra.source == rb.source and ra.meta == rb.meta
        for attr in ("times", "positions", "valid", "orientations"):
            assert_arrays_identical(getattr(ra, attr), getattr(rb, attr), f"{a.name}: recording.{attr}")
    assert list(a.trajectories) == list(b.trajectories)
    for label, ta in a.trajectories.items():
        tb = b.trajectories[label]
        assert ta.joints == tb.joints and ta.source == tb.source and ta.meta == tb.meta
        for attr in ("times", "angles", "valid", "repaired"):
            assert_arrays_identical(getattr(ta, attr), getattr(tb, attr), f"{a.name}: {label}.{attr}")
    assert (a.model is None) == (b.model is None)
    if a.model is not None:
        assert a.model.to_dict() == b.model.to_dict()


def assert_libraries_equal(a: Library, b: Library) -> None:
    assert a.names() == b.names()
    for ma, mb in zip(a, b):
        assert_motions_equal(ma, mb)
