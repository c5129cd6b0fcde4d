"""Geometry of the human angles: known poses, body-frame invariance, pitch wrap, scalar == vectorised."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.capture.angles import (COL, PHYSICAL_RANGES, PITCH_LOW, positions_to_angles, torso_roles,
                                 unwrap_pitch)
from core.capture.live import FrameAngles
from core.joint_sets import KINECT_V1, OPENNI
from core.skeleton import JointSet, SkeletonClip
from core.trajectory import HUMAN_ANGLES

J = {name: i for i, name in enumerate(KINECT_V1.joints)}


def arm_direction(pitch: float, roll: float, side: float, L, U, F) -> np.ndarray:
    """Upper-arm unit vector for the documented chain a = R_L(p) R_F(r) (-U)."""
    p, r = math.radians(pitch), math.radians(roll)
    return math.cos(r) * (math.cos(p) * -U + math.sin(p) * F) + math.sin(r) * side * L


def pose_positions(arms: dict[str, tuple[float, float, float]], lean: float = 0.0,
                   yaw: float = 0.0, origin=(0.0, 0.0, 2.5)) -> np.ndarray:
    """Kinect v1 joint positions (20, 3) for known (pitch, roll, elbow) per side.

    The person stands at ``origin`` turned by ``yaw`` about +y (0: facing the
    sensor, i.e. forward = -z in the camera frame, left = +x... as MSR) and leans
    forward by ``lean`` degrees.
    """
    y = math.radians(yaw)
    F0 = np.array([math.sin(y), 0.0, -math.cos(y)])  # facing the sensor at yaw 0
    U0 = np.array([0.0, 1.0, 0.0])
    L = np.cross(U0, F0)  # F = L x U  =>  L = U x F
    lam = math.radians(lean)
    U = math.cos(lam) * U0 + math.sin(lam) * F0
    F = np.cross(L, U)
    pos = np.zeros((20, 3))
    hip = np.asarray(origin, dtype=float)
    pos[J["hip_center"]] = hip
    pos[J["spine"]] = hip + 0.2 * U
    neck = hip + 0.5 * U
    pos[J["neck"]] = neck
    pos[J["head"]] = neck + 0.25 * U
    for side_name, side in (("left", 1.0), ("right", -1.0)):
        sh = neck + side * 0.18 * L - 0.03 * U
        pitch, roll, elbow = arms[side_name]
        a = arm_direction(pitch, roll, side, L, U, F)
        # Any direction perpendicular to a works for the forearm's bend.
        n = np.cross(a, L if abs(np.dot(a, L)) < 0.9 else F)
        n /= np.linalg.norm(n)
        e = math.radians(elbow)
        f = math.cos(e) * a + math.sin(e) * n
        el = sh + 0.28 * a
        wr = el + 0.26 * f
        pos[J[f"{side_name}_shoulder"]], pos[J[f"{side_name}_elbow"]] = sh, el
        pos[J[f"{side_name}_wrist"]] = wr
        pos[J[f"{side_name}_hand"]] = wr + 0.07 * f
        pos[J[f"{side_name}_hip"]] = hip + side * 0.1 * L - 0.06 * U
        pos[J[f"{side_name}_knee"]] = pos[J[f"{side_name}_hip"]] - 0.44 * U0
        pos[J[f"{side_name}_ankle"]] = pos[J[f"{side_name}_knee"]] - 0.42 * U0
        pos[J[f"{side_name}_foot"]] = pos[J[f"{side_name}_ankle"]] + 0.1 * F0
    return pos


POSES = [
    {"left": (0.0, 0.0, 0.0), "right": (0.0, 0.0, 0.0)},
    {"left": (90.0, 0.0, 90.0), "right": (30.0, 20.0, 45.0)},
    {"left": (170.0, 10.0, 10.0), "right": (-40.0, 5.0, 120.0)},
    {"left": (45.0, 60.0, 150.0), "right": (200.0, -10.0, 30.0)},
    {"left": (120.0, -20.0, 70.0), "right": (60.0, 80.0, 5.0)},
]


@pytest.mark.parametrize("lean, yaw", [(0.0, 0.0), (20.0, 35.0), (-10.0, -120.0)])
def test_known_poses_are_recovered(lean: float, yaw: float) -> None:
    pos = np.stack([pose_positions(p, lean=lean, yaw=yaw) for p in POSES])
    got = positions_to_angles(pos, KINECT_V1)
    for k, pose in enumerate(POSES):
        for side in ("left", "right"):
            pitch, roll, elbow = pose[side]
            assert got[k, COL[f"{side}_shoulder_pitch"]] == pytest.approx(pitch, abs=1e-6)
            assert got[k, COL[f"{side}_shoulder_roll"]] == pytest.approx(roll, abs=1e-6)
            assert got[k, COL[f"{side}_elbow"]] == pytest.approx(elbow, abs=1e-6)
        assert got[k, COL["torso_lean"]] == pytest.approx(lean, abs=1e-6)
    assert np.isnan(got[:, COL["head_yaw"]]).all()  # no orientations: invalid, not garbage


def test_rigid_motion_of_the_whole_skeleton_changes_nothing() -> None:
    rng = np.random.default_rng(7)
    pos = np.stack([pose_positions(p, lean=5.0) for p in POSES])
    base = positions_to_angles(pos, KINECT_V1)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        moved = pos @ R.T + rng.normal(size=3) * 3.0
        got = positions_to_angles(moved, KINECT_V1)
        arm_cols = [COL[n] for n in HUMAN_ANGLES if "shoulder" in n or "elbow" in n]
        np.testing.assert_allclose(got[:, arm_cols], base[:, arm_cols], atol=1e-6)
    # A pure translation keeps the lean too (it is measured against the source's vertical).
    np.testing.assert_allclose(positions_to_angles(pos + [1.0, -0.5, 3.0], KINECT_V1), base, atol=1e-9)


def test_left_and_right_are_the_persons_own() -> None:
    pose = pose_positions({"left": (90.0, 0.0, 0.0), "right": (0.0, 0.0, 0.0)})
    got = positions_to_angles(pose[None], KINECT_V1)[0]
    assert got[COL["left_shoulder_pitch"]] == pytest.approx(90.0, abs=1e-6)
    assert got[COL["right_shoulder_pitch"]] == pytest.approx(0.0, abs=1e-6)
    # Abduction reads positive on both sides (mirror-symmetric convention).
    pose = pose_positions({"left": (0.0, 40.0, 0.0), "right": (0.0, 40.0, 0.0)})
    got = positions_to_angles(pose[None], KINECT_V1)[0]
    assert got[COL["left_shoulder_roll"]] == pytest.approx(40.0, abs=1e-6)
    assert got[COL["right_shoulder_roll"]] == pytest.approx(40.0, abs=1e-6)


def test_pitch_past_overhead_reads_above_180_not_negative() -> None:
    pose = pose_positions({"left": (190.0, 0.0, 0.0), "right": (260.0, 0.0, 0.0)})
    got = positions_to_angles(pose[None], KINECT_V1)[0]
    assert got[COL["left_shoulder_pitch"]] == pytest.approx(190.0, abs=1e-6)
    assert got[COL["right_shoulder_pitch"]] == pytest.approx(260.0, abs=1e-6)
    back = positions_to_angles(pose_positions({"left": (-80.0, 0.0, 0.0), "right": (0.0, 0, 0)})[None], KINECT_V1)
    assert back[0, COL["left_shoulder_pitch"]] == pytest.approx(-80.0, abs=1e-6)


def test_unwrap_keeps_pitch_continuous_across_the_cut() -> None:
    # Arm swinging backwards past the cut at -90: one-frame values jump to ~ +265.
    true = np.array([-60.0, -75.0, -88.0, -95.0, -100.0, -92.0, -80.0])
    one_frame = np.where(true < PITCH_LOW, true + 360.0, true)
    assert one_frame.max() > 260.0
    np.testing.assert_allclose(unwrap_pitch(one_frame), true)
    # A NaN in the middle is skipped and stays NaN.
    with_gap = one_frame.copy()
    with_gap[3] = np.nan
    out = unwrap_pitch(with_gap)
    assert np.isnan(out[3])
    np.testing.assert_allclose(np.delete(out, 3), np.delete(true, 3))
    # Two columns at once give the same as one by one.
    both = np.stack([one_frame, one_frame[::-1]], axis=1)
    np.testing.assert_allclose(unwrap_pitch(both)[:, 1], unwrap_pitch(one_frame[::-1]))


def test_a_glitch_read_as_a_whole_turn_is_folded_back() -> None:
    # 20 -> 200 -> 20: np.unwrap alone would read 200 as -160 and then keep
    # going; the fold keeps every value inside the physical range.
    x = np.array([20.0, 25.0, 205.0, 30.0, 35.0])
    out = unwrap_pitch(x)
    lo, hi = PHYSICAL_RANGES["left_shoulder_pitch"]
    assert np.all((out >= lo) & (out < hi))
    np.testing.assert_allclose(out[[0, 1, 3, 4]], x[[0, 1, 3, 4]])


def test_lost_joints_give_nan_not_garbage() -> None:
    pos = np.stack([pose_positions(p) for p in POSES])
    pos[1, J["left_wrist"]] = np.nan
    pos[2] = np.nan
    pos[3, J["right_shoulder"]] = np.nan
    got = positions_to_angles(pos, KINECT_V1)
    assert np.isnan(got[1, COL["left_elbow"]]) and np.isfinite(got[1, COL["left_shoulder_pitch"]])
    assert np.isnan(got[2]).all()
    # No shoulder line: no torso frame, so no shoulder angles; the left elbow
    # needs only its own arm and stays valid, the right one lost its shoulder.
    shoulder_cols = [COL[n] for n in HUMAN_ANGLES if "shoulder" in n]
    assert np.isnan(got[3, shoulder_cols]).all() and np.isnan(got[3, COL["torso_lean"]])
    assert np.isnan(got[3, COL["right_elbow"]]) and got[3, COL["left_elbow"]] == pytest.approx(150.0)
    assert np.isfinite(got[[0, 4]][:, [0, 1, 2, 3, 4, 5, 7]]).all()


def test_scalar_live_angles_match_the_vectorised_ones() -> None:
    rng = np.random.default_rng(3)
    pos = np.stack([pose_positions(p, lean=8.0, yaw=20.0) for p in POSES])
    pos = pos + rng.normal(scale=0.01, size=pos.shape)
    ref = positions_to_angles(pos, KINECT_V1)
    scalar = FrameAngles(KINECT_V1)
    got = np.array([scalar(p) for p in pos])
    np.testing.assert_allclose(got, ref, atol=1e-9, equal_nan=True)
    lost = np.full((20, 3), np.nan)
    assert all(math.isnan(v) for v in scalar(lost))
    # Partly lost frames: the same angles survive on both paths.
    partial = pos.copy()
    partial[0, J["left_wrist"]] = np.nan
    partial[1, J["right_shoulder"]] = np.nan
    partial[2, J["hip_center"]] = np.nan
    ref = positions_to_angles(partial, KINECT_V1)
    np.testing.assert_allclose(np.array([scalar(p) for p in partial]), ref, atol=1e-9, equal_nan=True)


def test_torso_up_axis_falls_back_when_hips_are_missing() -> None:
    # OpenNI maps no hip_center: the spine ("torso") joint is the bottom of U.
    ls, rs, top, bottom = torso_roles(OPENNI)
    assert OPENNI.joints[bottom] == "torso" and OPENNI.joints[top] == "neck"
    no_torso = JointSet("arms_only", ("head", "neck", "ls", "le", "lw", "rs", "re", "rw"),
                        {"head": "head", "neck": "neck", "left_shoulder": "ls", "left_elbow": "le",
                         "left_wrist": "lw", "right_shoulder": "rs", "right_elbow": "re", "right_wrist": "rw"})
    _, _, top, bottom = torso_roles(no_torso)
    assert (no_torso.joints[top], no_torso.joints[bottom]) == ("head", "neck")
    broken = JointSet("broken", ("a",), {"head": "a"})
    with pytest.raises(ValueError, match="does not map"):
        torso_roles(broken)


def test_clip_of_zero_frames_is_fine() -> None:
    clip = SkeletonClip(KINECT_V1, np.zeros(0), np.zeros((0, 20, 3)), np.zeros((0, 20), bool))
    assert positions_to_angles(clip.positions, clip.joint_set).shape == (0, len(HUMAN_ANGLES))
