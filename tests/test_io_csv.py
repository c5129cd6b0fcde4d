"""Skeleton CSV and joint-angle trajectory CSV: round trips, joint-set recognition, malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from core.demo import DemoPerformer
from core.errors import InputFormatError
from core.io.skeleton_csv import read_skeleton_csv, write_skeleton_csv
from core.io.trajectory_csv import read_trajectory_csv, write_trajectory_csv
from core.joint_sets import KINECT_V1, KINECT_V2, OPENNI, bvh_joint_set
from core.skeleton import SkeletonClip
from core.trajectory import HUMAN_ANGLES, JointTrajectory


def _clip(js, n=5, seed=0) -> SkeletonClip:
    rng = np.random.default_rng(seed)
    valid = rng.random((n, js.n_joints)) > 0.1
    valid[2] = False  # a lost frame
    return SkeletonClip(joint_set=js, times=np.arange(n) / 30.0, positions=rng.normal(0, 1, (n, js.n_joints, 3)),
                        valid=valid)


@pytest.mark.parametrize("js", [KINECT_V1, KINECT_V2, OPENNI], ids=lambda j: j.name)
def test_skeleton_round_trip_known_sets(tmp_path, js):
    clip = _clip(js)
    path = tmp_path / "s.csv"
    write_skeleton_csv(clip, path)
    back = read_skeleton_csv(path)
    assert back.joint_set is js
    np.testing.assert_array_equal(back.valid, clip.valid)
    np.testing.assert_allclose(back.positions, clip.positions, rtol=1e-9, equal_nan=True)
    np.testing.assert_allclose(back.times, clip.times, rtol=1e-9)
    assert back.lost_frames[2]


def test_skeleton_round_trip_demo_clip(tmp_path):
    clip = DemoPerformer(seed=1).clip()
    write_skeleton_csv(clip, tmp_path / "demo.csv")
    back = read_skeleton_csv(tmp_path / "demo.csv")
    np.testing.assert_allclose(back.positions, clip.positions, atol=1e-9, equal_nan=True)
    assert back.lost_frames.tolist() == clip.lost_frames.tolist()


def test_custom_joint_set_keeps_roles_and_parents(tmp_path):
    names = ["Hips", "Neck", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]
    js = bvh_joint_set(names, [-1, 0, 1, 2, 3, 1, 5, 6], name="bvh")
    clip = _clip(js)
    write_skeleton_csv(clip, tmp_path / "b.csv")
    back = read_skeleton_csv(tmp_path / "b.csv")
    assert back.joint_set == js
    assert back.joint_set.missing_required() == []


def test_joint_set_recognised_from_column_names_without_comment(tmp_path):
    cols = ",".join(f"{j}_{a}" for j in reversed(OPENNI.joints) for a in "xyz")
    row = ",".join(str(float(i)) for i in range(3 * OPENNI.n_joints))
    path = tmp_path / "o.csv"
    path.write_text(f"time,{cols}\n0.5,{row}\n")
    clip = read_skeleton_csv(path)
    assert clip.joint_set is OPENNI
    # Columns were in reverse order: the last triple is the first joint.
    np.testing.assert_array_equal(clip.positions[0, 0], [3 * 14, 3 * 14 + 1, 3 * 14 + 2])


def test_declared_set_may_be_a_subset(tmp_path):
    path = tmp_path / "k.csv"
    path.write_text("# joint_set=kinect_v1\ntime,head_x,head_y,head_z\n0,0,1,2\n0.1,,,\n")
    clip = read_skeleton_csv(path)
    assert clip.joint_set is KINECT_V1
    assert clip.valid[0].sum() == 1 and clip.valid[0, KINECT_V1.index("head")]
    assert clip.lost_frames.tolist() == [False, True]


def test_generic_names_are_matched_to_roles(tmp_path):
    names = ["neck", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist"]
    cols = ",".join(f"{j}_{a}" for j in names for a in "xyz")
    path = tmp_path / "g.csv"
    path.write_text(f"time,{cols}\n0,{','.join(['1'] * 21)}\n")
    clip = read_skeleton_csv(path)
    assert clip.joint_set.missing_required() == []
    assert clip.joint_set.canonical["left_elbow"] == "l_elbow"


def test_trajectory_round_trip_with_invalid_cells(tmp_path):
    truth = DemoPerformer(seed=0).true_angles()
    angles = truth.angles.copy()
    angles[10, 2] = np.nan
    traj = JointTrajectory(times=truth.times, angles=angles, joints=HUMAN_ANGLES)
    path = tmp_path / "t.csv"
    write_trajectory_csv(traj, path)
    assert path.read_text().splitlines()[0] == "time," + ",".join(HUMAN_ANGLES)
    back = read_trajectory_csv(path)
    assert back.joints == HUMAN_ANGLES
    np.testing.assert_allclose(back.angles, traj.angles, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert not back.valid[10, 2] and back.valid[11, 2]
    read_trajectory_csv(path, joints=HUMAN_ANGLES)  # all columns known


def test_trajectory_accepts_bom_crlf_spaces_and_comments(tmp_path):
    path = tmp_path / "w.csv"
    path.write_bytes(b"\xef\xbb\xbf# robot=bioloid\r\ntime, r_elbow ,r_shoulder_pitch\r\n0, 1.5,2\r\n\r\n0.5,,3\r\n")
    traj = read_trajectory_csv(path)
    assert traj.joints == ("r_elbow", "r_shoulder_pitch")
    assert traj.meta["robot"] == "bioloid"
    assert np.isnan(traj.angles[1, 0]) and traj.angles[1, 1] == 3.0


@pytest.mark.parametrize("sep", [";", "\t"])
def test_trajectory_from_a_spreadsheet_with_semicolons_and_decimal_commas(tmp_path, sep):
    # LibreOffice / Excel in a locale with a decimal comma save "CSV" like this
    path = tmp_path / "edited.csv"
    rows = ["# robot=bioloid", f"time{sep}r_elbow{sep}r_shoulder_pitch", f"0{sep}1,5{sep}2", f"0,5{sep}{sep}3,25"]
    path.write_text("\r\n".join(rows) + "\r\n")
    traj = read_trajectory_csv(path)
    assert traj.joints == ("r_elbow", "r_shoulder_pitch") and traj.meta["robot"] == "bioloid"
    np.testing.assert_allclose(traj.times, [0.0, 0.5])
    assert traj.angles[0, 0] == 1.5 and np.isnan(traj.angles[1, 0]) and traj.angles[1, 1] == 3.25
    path.write_text(f"time{sep}a\n0{sep}1\n0,1{sep}x\n")
    with pytest.raises(InputFormatError, match="non-numeric") as info:
        read_trajectory_csv(path)
    assert info.value.line == 3


def test_a_comma_file_keeps_commas_as_separators(tmp_path):
    # a header with commas decides: a semicolon inside a comma file is not a separator
    path = tmp_path / "w.csv"
    path.write_text("time,a\n0,1;5\n")
    with pytest.raises(InputFormatError, match="non-numeric"):
        read_trajectory_csv(path)


@pytest.mark.parametrize("text,line,message", [
    ("time,a,b\n0,1,2\n0.1,3\n", 3, "expected 3 cells"),
    ("time,a,b\n0,1,2\n0.1,3,4,5\n", 3, "expected 3 cells"),
    ("time,a,b\n0,1,2\n0.1,x,4\n", 3, "non-numeric"),
    ("time,a,b\n0,1,2\n0.1,nan,4\n", 3, "non-finite"),
    ("time,a,b\n0,1,2\n0.1,3,inf\n", 3, "non-finite"),
    ("time,a,b\n0,1,2\n0,3,4\n", 3, "does not increase"),
    ("time,a,b\n0.2,1,2\n0.1,3,4\n", 3, "does not increase"),
    ("time,a,b\n0,1,2\n,3,4\n", 3, "empty time"),
    ("t,a,b\n0,1,2\n", 1, "first column must be 'time'"),
    ("# c\ntime,a,a\n0,1,2\n", 2, "duplicate column"),
    ("time,a,b=c\n0,1,2\n", 1, "bad column name"),
    ("time,a,b\n", 1, "no data rows"),
])
def test_malformed_trajectory_csv(tmp_path, text, line, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputFormatError, match=message) as info:
        read_trajectory_csv(path)
    assert info.value.path == str(path) and info.value.line == line


def test_unknown_trajectory_joint(tmp_path):
    path = tmp_path / "j.csv"
    path.write_text("time,left_elbow,left_knee\n0,1,2\n")
    with pytest.raises(InputFormatError, match="unknown joint 'left_knee'") as info:
        read_trajectory_csv(path, joints=HUMAN_ANGLES)
    assert info.value.line == 1


@pytest.mark.parametrize("header,row,line,message", [
    ("time,head_x,head_y", "0,1,2", 1, "not a multiple of 3"),
    ("time,head_x,head_z,head_y", "0,1,2,3", 1, "expected columns head_x, head_y, head_z"),
    ("time,head,head_y,head_z", "0,1,2,3", 1, "should be '<joint>_x'"),
    ("time,head_x,head_y,head_z", "0,1,,3", 2, "some of x, y, z empty"),
])
def test_malformed_skeleton_csv(tmp_path, header, row, line, message):
    path = tmp_path / "bad.csv"
    path.write_text(f"{header}\n{row}\n")
    with pytest.raises(InputFormatError, match=message) as info:
        read_skeleton_csv(path)
    assert info.value.path == str(path) and info.value.line == line


def test_unknown_joint_for_declared_set(tmp_path):
    path = tmp_path / "u.csv"
    path.write_text("# joint_set=kinect_v1\ntime,head_x,head_y,head_z,tail_x,tail_y,tail_z\n0,1,2,3,4,5,6\n")
    with pytest.raises(InputFormatError, match="unknown joint 'tail'") as info:
        read_skeleton_csv(path)
    assert info.value.line == 2


def test_writer_refuses_names_that_cannot_be_columns(tmp_path):
    traj = JointTrajectory(times=[0.0], angles=[[1.0]], joints=("a,b",))
    with pytest.raises(ValueError):
        write_trajectory_csv(traj, tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()



def test_a_joint_angle_csv_is_told_by_its_header_and_its_bad_rows_are_named_by_the_reader(tmp_path):
    from core.io.trajectory_csv import is_joint_angle_csv

    path = tmp_path / "edited.csv"
    path.write_text("time,r_elbow\n0,10\n0.1,oops\n")
    assert is_joint_angle_csv(path)                       # an angle file with a bad row, not a skeleton
    with pytest.raises(InputFormatError, match="non-numeric") as info:
        read_trajectory_csv(path)
    assert info.value.line == 3
    path.write_text("time,r_elbow_x,r_elbow_y,r_elbow_z\n0,1,2,3\n")
    assert not is_joint_angle_csv(path)                   # position triples: a skeleton CSV
