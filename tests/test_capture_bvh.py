"""A BVH file with known joint rotations gives back the known angles (within 1 degree)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.capture.angles import COL
from core.capture.pipeline import clip_to_angles
from core.io.bvh import read_bvh

# Frames: (left pitch, roll, elbow), (right pitch, roll, elbow), head yaw, torso lean, body yaw.
FRAMES = [
    ((0, 0, 0), (0, 0, 0), 0, 0, 0),
    ((90, 0, 90), (30, 20, 45), 30, 10, 40),
    ((170, 10, 10), (-30, 5, 120), -45, -5, -90),
    ((45, 60, 140), (200, -10, 30), 10, 25, 170),
    ((120, -20, 70), (60, 75, 5), -20, 0, 15),
]


def _euler_zxy(matrix: np.ndarray) -> tuple[float, float, float]:
    """Channel values for 'Zrotation Xrotation Yrotation' (R = Rz Rx Ry), degrees."""
    with warnings.catch_warnings():
        # At X = +-90 the split between Z and Y is not unique; any split gives the same matrix.
        warnings.simplefilter("ignore", UserWarning)
        z, x, y = Rotation.from_matrix(matrix).as_euler("ZXY", degrees=True)
    np.testing.assert_allclose(Rotation.from_euler("ZXY", [z, x, y], degrees=True).as_matrix(), matrix, atol=1e-9)
    return float(z), float(x), float(y)


def _rx(deg: float) -> np.ndarray:
    return Rotation.from_euler("x", deg, degrees=True).as_matrix()


def _ry(deg: float) -> np.ndarray:
    return Rotation.from_euler("y", deg, degrees=True).as_matrix()


def _rz(deg: float) -> np.ndarray:
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


# CMU-like hierarchy in centimetres, rest pose facing +z with arms hanging:
# the person's left is +x, up +y, forward +z (F = L x U).
HIERARCHY = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 95 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 20 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT Chest
\t\t{
\t\t\tOFFSET 0 25 0
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tJOINT Neck
\t\t\t{
\t\t\t\tOFFSET 0 5 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT Head
\t\t\t\t{
\t\t\t\t\tOFFSET 0 10 0
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tEnd Site
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET 0 15 0
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
{arms}
\t\t}
\t}
}
"""

ARM = """\t\t\tJOINT {S}Collar
\t\t\t{
\t\t\t\tOFFSET {x1} 3 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT {S}Arm
\t\t\t\t{
\t\t\t\t\tOFFSET {x2} 0 0
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tJOINT {S}ForeArm
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET 0 -28 0
\t\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\t\tJOINT {S}Hand
\t\t\t\t\t\t{
\t\t\t\t\t\t\tOFFSET 0 -26 0
\t\t\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\t\t\tEnd Site
\t\t\t\t\t\t\t{
\t\t\t\t\t\t\t\tOFFSET 0 -8 0
\t\t\t\t\t\t\t}
\t\t\t\t\t\t}
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
"""


def _arm_rotation(pitch: float, roll: float, side: float) -> np.ndarray:
    # a = R_L(p) R_F(r) (-U): with L = +x, F = +z, pitch forward is a rotation by -p about x,
    # and roll away from the body is +r about z for the left arm (-r for the right).
    return _rx(-pitch) @ _rz(side * roll)


def _frame_values(frame) -> list[float]:
    (lp, lr, le), (rp, rr, re), head, lean, body_yaw = frame
    zero = [0.0, 0.0, 0.0]
    root = _euler_zxy(_ry(body_yaw) @ _rx(lean))
    values = [3.0, 0.0, -2.0, *root]
    values += zero + zero + zero  # Spine, Chest, Neck
    values += list(_euler_zxy(_ry(head)))  # Head
    for pitch, roll, elbow, side in ((lp, lr, le, 1.0), (rp, rr, re, -1.0)):
        values += zero  # Collar
        values += list(_euler_zxy(_arm_rotation(pitch, roll, side)))
        values += list(_euler_zxy(_rx(-elbow)))  # forearm flexes forward about the arm's x axis
        values += zero  # Hand
    return values


def write_known_bvh(path: Path) -> None:
    arms = ARM.replace("{S}", "Left").replace("{x1}", "6").replace("{x2}", "12") + \
        ARM.replace("{S}", "Right").replace("{x1}", "-6").replace("{x2}", "-12")
    text = HIERARCHY.replace("{arms}\n", arms)
    lines = [" ".join(f"{v:.6f}" for v in _frame_values(f)) for f in FRAMES]
    text += f"MOTION\nFrames: {len(FRAMES)}\nFrame Time: 0.033333\n" + "\n".join(lines) + "\n"
    path.write_text(text)


def test_bvh_with_known_rotations_recovers_the_angles(tmp_path: Path) -> None:
    path = tmp_path / "known.bvh"
    write_known_bvh(path)
    clip = read_bvh(path, scale=0.01)
    assert clip.joint_set.missing_required() == []
    traj = clip_to_angles(clip, smooth=False, repair=False)
    for k, ((lp, lr, le), (rp, rr, re), head, lean, _yaw) in enumerate(FRAMES):
        expected = {"left_shoulder_pitch": lp, "left_shoulder_roll": lr, "left_elbow": le,
                    "right_shoulder_pitch": rp, "right_shoulder_roll": rr, "right_elbow": re,
                    "head_yaw": head, "torso_lean": lean}
        for name, value in expected.items():
            assert traj.angles[k, COL[name]] == pytest.approx(value, abs=1.0), (k, name)
    assert traj.valid.all()


def test_bvh_head_yaw_follows_the_head_not_the_body(tmp_path: Path) -> None:
    # Turning the whole body (root yaw) leaves head yaw alone: it is relative to the torso.
    path = tmp_path / "known.bvh"
    write_known_bvh(path)
    clip = read_bvh(path, scale=0.01)
    traj = clip_to_angles(clip, smooth=False, repair=False)
    assert traj.angles[0, COL["head_yaw"]] == pytest.approx(0.0, abs=1e-6)
    assert traj.angles[3, COL["head_yaw"]] == pytest.approx(10.0, abs=1.0)  # body turned 170
