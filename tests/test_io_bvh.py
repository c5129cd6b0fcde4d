"""BVH reader/writer: hand-checked kinematics, a CMU-style hierarchy, round trips, malformed files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from core.errors import InputFormatError
from core.io.bvh import BvhData, BvhJoint, UNIT_SCALES, read_bvh, read_bvh_data, write_bvh


def _rx(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _ry(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


CHAIN = """HIERARCHY
ROOT Hips
{
  OFFSET 0.0 0.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftArm
  {
    OFFSET 20.0 0.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftForeArm
    {
      OFFSET 0.0 -30.0 0.0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 0.0 -25.0 0.0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
10.0 90.0 -5.0 30.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0 0.0
10.0 90.0 -5.0 30.0 20.0 -40.0 90.0 45.0 10.0 15.0 -60.0 25.0
"""


def _write(tmp_path: Path, text: str, name: str = "clip.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_forward_kinematics_matches_hand_computation(tmp_path):
    clip = read_bvh(_write(tmp_path, CHAIN), scale=0.01)
    assert clip.joint_set.joints == ("Hips", "LeftArm", "LeftForeArm", "LeftForeArm_end")
    np.testing.assert_allclose(clip.times, [0.0, 0.04])
    # Frame 1, by hand: channels are applied in the order listed.
    root_t = np.array([10.0, 90.0, -5.0])
    root_r = _rz(30) @ _rx(20) @ _ry(-40)
    arm_r = _rz(90) @ _rx(45) @ _ry(10)
    fore_r = _rx(15) @ _ry(-60) @ _rz(25)
    arm = root_t + root_r @ [20.0, 0, 0]
    fore = arm + root_r @ arm_r @ [0, -30.0, 0]
    end = fore + root_r @ arm_r @ fore_r @ [0, -25.0, 0]
    np.testing.assert_allclose(clip.positions[1], 0.01 * np.array([root_t, arm, fore, end]), atol=1e-12)
    np.testing.assert_allclose(clip.orientations[1, 2], root_r @ arm_r @ fore_r, atol=1e-12)
    np.testing.assert_allclose(clip.orientations[1, 3], clip.orientations[1, 2])  # end site: parent's frame
    # Frame 0: only the root's 30 degrees about z.
    np.testing.assert_allclose(clip.positions[0, 1], 0.01 * (root_t + _rz(30) @ [20.0, 0, 0]), atol=1e-12)


def test_channel_order_matters_and_position_channels_replace_the_offset(tmp_path):
    text = CHAIN.replace("CHANNELS 3 Zrotation Xrotation Yrotation",
                         "CHANNELS 6 Xposition Yposition Zposition Yrotation Zrotation Xrotation")
    lines = text.splitlines()
    lines[-1] = "10 90 -5 30 20 -40 21 1 2 10 90 45 15 -60 25"  # LeftArm now has 6 values
    lines[-2] = "10 90 -5 30 0 0 21 1 2 0 0 0 0 0 0"
    clip = read_bvh(_write(tmp_path, "\n".join(lines) + "\n"), scale=1.0)
    root_r = _rz(30) @ _rx(20) @ _ry(-40)
    arm = np.array([10.0, 90.0, -5.0]) + root_r @ [21.0, 1.0, 2.0]  # position channels, not OFFSET 20 0 0
    np.testing.assert_allclose(clip.positions[1, 1], arm, atol=1e-12)
    arm_r = _ry(10) @ _rz(90) @ _rx(45)  # Y, Z, X as listed
    np.testing.assert_allclose(clip.orientations[1, 1], root_r @ arm_r, atol=1e-12)


CMU_ARM = """{pad}JOINT {side}Shoulder
{pad}{{
{pad}  OFFSET 0.00000 0.00000 0.00000
{pad}  CHANNELS 3 Zrotation Yrotation Xrotation
{pad}  JOINT {side}Arm
{pad}  {{
{pad}    OFFSET {sx}3.36185 0.37909 -0.26136
{pad}    CHANNELS 3 Zrotation Yrotation Xrotation
{pad}    JOINT {side}ForeArm
{pad}    {{
{pad}      OFFSET {sx}5.24337 0.00000 0.00000
{pad}      CHANNELS 3 Zrotation Yrotation Xrotation
{pad}      JOINT {side}Hand
{pad}      {{
{pad}        OFFSET {sx}3.65431 0.00000 0.00000
{pad}        CHANNELS 3 Zrotation Yrotation Xrotation
{pad}        JOINT {side}FingerBase
{pad}        {{
{pad}          OFFSET {sx}0.69549 0.00000 0.00000
{pad}          CHANNELS 3 Zrotation Yrotation Xrotation
{pad}          JOINT {side}HandIndex1
{pad}          {{
{pad}            OFFSET {sx}0.69549 0.00000 0.00000
{pad}            CHANNELS 3 Zrotation Yrotation Xrotation
{pad}            End Site
{pad}            {{
{pad}              OFFSET {sx}0.56100 0.00000 0.00000
{pad}            }}
{pad}          }}
{pad}        }}
{pad}        JOINT {thumb}
{pad}        {{
{pad}          OFFSET 0.00000 0.00000 0.00000
{pad}          CHANNELS 3 Zrotation Yrotation Xrotation
{pad}          End Site
{pad}          {{
{pad}            OFFSET {sx}0.79372 0.00000 0.79372
{pad}          }}
{pad}        }}
{pad}      }}
{pad}    }}
{pad}  }}
{pad}}}
"""

CMU_LEG = """  JOINT {short}HipJoint
  {{
    OFFSET 0.00000 0.00000 0.00000
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT {side}UpLeg
    {{
      OFFSET {sx}1.36306 -1.79463 0.83929
      CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT {side}Leg
      {{
        OFFSET {sx}2.44811 -6.72613 0.00000
        CHANNELS 3 Zrotation Yrotation Xrotation
        JOINT {side}Foot
        {{
          OFFSET {sx}2.56220 -7.03959 0.00000
          CHANNELS 3 Zrotation Yrotation Xrotation
          JOINT {side}ToeBase
          {{
            OFFSET {sx}0.15764 -0.43311 2.32255
            CHANNELS 3 Zrotation Yrotation Xrotation
            End Site
            {{
              OFFSET 0.00000 -0.00000 1.18732
            }}
          }}
        }}
      }}
    }}
  }}
"""


def cmu_bvh_text(n_frames: int = 4) -> str:
    """A BVH text shaped like the CMU mocap conversions (31 joints, ZYX channels, CMU units)."""
    arms = "".join(CMU_ARM.format(pad="          ", side=side, sx=sx, thumb=thumb)
                   for side, sx, thumb in (("Left", "", "LThumb"), ("Right", "-", "RThumb")))
    spine = f"""  JOINT LowerBack
  {{
    OFFSET 0.00000 0.00000 0.00000
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT Spine
    {{
      OFFSET 0.02827 2.03559 -0.19338
      CHANNELS 3 Zrotation Yrotation Xrotation
      JOINT Spine1
      {{
        OFFSET 0.05672 2.04885 -0.04275
        CHANNELS 3 Zrotation Yrotation Xrotation
        JOINT Neck
        {{
          OFFSET 0.00000 0.00000 0.00000
          CHANNELS 3 Zrotation Yrotation Xrotation
          JOINT Neck1
          {{
            OFFSET -0.05417 1.74624 0.17202
            CHANNELS 3 Zrotation Yrotation Xrotation
            JOINT Head
            {{
              OFFSET 0.10407 1.76136 -0.12397
              CHANNELS 3 Zrotation Yrotation Xrotation
              End Site
              {{
                OFFSET 0.00000 0.00000 0.00000
              }}
            }}
          }}
        }}
{arms}      }}
    }}
  }}
"""
    legs = "".join(CMU_LEG.format(short=side[0], side=side, sx=sx) for side, sx in (("Left", ""), ("Right", "-")))
    body = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0.00000 0.00000 0.00000\n" \
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n" + legs + spine + "}\n"
    n_channels = 6 + 3 * 30
    rng = np.random.default_rng(0)
    rows = []
    for k in range(n_frames):
        values = rng.normal(0.0, 5.0, n_channels)
        values[:3] = (0.1 * k, 17.0, 0.2 * k)
        rows.append(" ".join(f"{v:.4f}" for v in values))
    return body + f"MOTION\nFrames: {n_frames}\nFrame Time: 0.008333\n" + "\n".join(rows) + "\n"


def test_cmu_style_hierarchy_parses_and_maps_to_canonical_joints(tmp_path):
    clip = read_bvh(_write(tmp_path, cmu_bvh_text()))
    js = clip.joint_set
    assert len(js.joints) == 31 + 7  # joints + end sites
    assert js.missing_required() == []
    expected = {
        "hip_center": "Hips", "head": "Head", "neck": "Neck", "spine": "Spine",
        "left_shoulder": "LeftArm", "left_elbow": "LeftForeArm", "left_wrist": "LeftHand",
        "right_shoulder": "RightArm", "right_elbow": "RightForeArm", "right_wrist": "RightHand",
        "left_hip": "LeftUpLeg", "right_hip": "RightUpLeg",
    }
    assert dict(js.canonical) == expected
    assert clip.meta["units"].startswith("cmu")
    assert clip.meta["scale"] == pytest.approx(0.0254 / 0.45)
    assert clip.frame_rate == pytest.approx(120.0, rel=1e-3)
    assert clip.orientations.shape == (4, 38, 3, 3)
    eye = np.einsum("nkij,nkil->nkjl", clip.orientations, clip.orientations)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)
    assert js.parents[js.index("LeftForeArm")] == js.index("LeftArm")


def test_units_guess_gives_a_human_sized_rest_pose(tmp_path):
    data = read_bvh_data(_write(tmp_path, cmu_bvh_text(1)))
    data.motion[:] = 0.0
    data.motion[0, 1] = 17.0
    rest = tmp_path / "rest.bvh"
    write_bvh(data, rest)
    clip = read_bvh(rest)
    j = clip.joint_set.index
    pos = clip.positions[0]
    hip_height = pos[j("Hips"), 1] - pos[:, 1].min()
    assert 0.85 < hip_height < 1.05
    upper_arm = np.linalg.norm(pos[j("LeftForeArm")] - pos[j("LeftArm")])
    assert 0.25 < upper_arm < 0.35
    assert pos[j("LeftHand"), 0] > pos[j("RightHand"), 0]  # CMU performers' left is +x
    # The same skeleton written in centimetres is recognised as centimetres.
    cm = read_bvh_data(rest)
    for joint in cm.joints:
        joint.offset = joint.offset * UNIT_SCALES["cmu (1/0.45 inch)"] * 100
    cm.motion[:, :3] *= UNIT_SCALES["cmu (1/0.45 inch)"] * 100
    write_bvh(cm, tmp_path / "cm.bvh")
    clip_cm = read_bvh(tmp_path / "cm.bvh")
    assert clip_cm.meta["units"] == "cm"
    np.testing.assert_allclose(clip_cm.positions, clip.positions, atol=1e-5)


def test_round_trip_write_then_read_is_equal(tmp_path):
    path = _write(tmp_path, cmu_bvh_text(6))
    data = read_bvh_data(path)
    out = tmp_path / "out.bvh"
    write_bvh(data, out)
    again = read_bvh_data(out)
    assert [(j.name, j.parent, j.channels, j.end_site) for j in again.joints] == \
        [(j.name, j.parent, j.channels, j.end_site) for j in data.joints]
    np.testing.assert_allclose([j.offset for j in again.joints], [j.offset for j in data.joints], atol=1e-6)
    np.testing.assert_allclose(again.motion, data.motion, atol=1e-6)
    assert again.frame_time == data.frame_time


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_clip_written_back_gives_the_same_poses(tmp_path, order):
    channels = " ".join(f"{a}rotation" for a in order)
    text = CHAIN.replace("Zrotation Xrotation Yrotation", channels).replace("Xrotation Yrotation Zrotation", channels)
    lines = text.splitlines()
    lines[-1] = "10 90 -5 170 89.9 -40 90 45 10 15 -60 25"  # includes a near-gimbal-lock middle angle
    src = read_bvh(_write(tmp_path, "\n".join(lines) + "\n"))
    out = tmp_path / "back.bvh"
    write_bvh(src, out)  # channels recovered from positions and orientations
    again = read_bvh(out)
    assert again.joint_set == src.joint_set and again.meta["scale"] == src.meta["scale"]
    np.testing.assert_allclose(again.positions, src.positions, atol=1e-6)
    np.testing.assert_allclose(again.orientations, src.orientations, atol=1e-6)
    json.dumps(src.meta)  # JSON-safe, so a clip can be stored in the motion library


def test_written_bvh_data_reads_back(tmp_path):
    joints = [
        BvhJoint("Root", -1, np.zeros(3),
                 ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation")),
        BvhJoint("Bip01 L UpperArm", 0, np.array([0.2, 0.5, 0.0]), ("Xrotation", "Zrotation", "Yrotation")),
        BvhJoint("Bip01 L UpperArm_end", 1, np.array([0.3, 0.0, 0.0]), (), end_site=True),
    ]
    motion = np.array([[0, 1, 0, 10, 20, 30, 40, 50, 60], [0.1, 1, 0, 11, 21, 31, 41, 51, 61]], dtype=float)
    path = tmp_path / "max.bvh"
    write_bvh(BvhData(joints=joints, frame_time=1 / 60, motion=motion), path)
    clip = read_bvh(path, scale=1.0)
    assert clip.joint_set.joints[1] == "Bip01 L UpperArm"  # names with spaces survive
    r = _ry(10) @ _rx(20) @ _rz(30)
    np.testing.assert_allclose(clip.positions[0, 1], [0, 1, 0] + r @ [0.2, 0.5, 0.0], atol=1e-9)
    assert clip.frame_rate == pytest.approx(60.0, rel=1e-6)


def _line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), start=1) if needle in ln)


@pytest.mark.parametrize("case", [
    "truncated", "short_line", "long_line", "nan", "text", "channel", "missing_brace", "extra_brace",
    "no_motion", "frames", "frame_time", "channel_count", "offset", "extra_line", "no_offset",
])
def test_malformed_files_raise_with_file_and_line(tmp_path, case):
    lines = CHAIN.splitlines()
    n = len(lines)
    if case == "truncated":
        text, line = "\n".join(lines[:-1]) + "\n", n - 1
    elif case == "short_line":
        lines[-1] = lines[-1].rsplit(" ", 1)[0]
        text, line = "\n".join(lines), n
    elif case == "long_line":
        lines[-2] += " 1.0"
        text, line = "\n".join(lines), n - 1
    elif case == "nan":
        lines[-1] = lines[-1].replace("45.0", "nan")
        text, line = "\n".join(lines), n
    elif case == "text":
        lines[-2] = lines[-2].replace("90.0", "abc", 1)
        text, line = "\n".join(lines), n - 1
    elif case == "channel":
        text = CHAIN.replace("Xrotation Yrotation Zrotation", "Xrotation Wrotation Zrotation")
        line = _line_of(text, "Wrotation")
    elif case == "missing_brace":
        idx = max(i for i, ln in enumerate(lines) if ln.strip() == "}")
        del lines[idx]
        text, line = "\n".join(lines), idx + 1  # MOTION now sits where the brace was
    elif case == "extra_brace":
        idx = lines.index("MOTION")
        lines.insert(idx, "}")
        text, line = "\n".join(lines), idx + 1
    elif case == "no_motion":
        text = "\n".join(lines[: lines.index("MOTION")])
        line = lines.index("MOTION")
    elif case == "frames":
        text = CHAIN.replace("Frames: 2", "Frames: two")
        line = _line_of(text, "Frames:")
    elif case == "frame_time":
        text = CHAIN.replace("Frame Time: 0.04", "Frame Time: 0")
        line = _line_of(text, "Frame Time")
    elif case == "channel_count":
        text = CHAIN.replace("CHANNELS 3 Xrotation Yrotation Zrotation", "CHANNELS 2 Xrotation Yrotation Zrotation")
        line = _line_of(text, "CHANNELS 2")
    elif case == "extra_line":
        lines.append(lines[-1])
        text, line = "\n".join(lines), n + 1
    elif case == "no_offset":
        text = CHAIN.replace("        OFFSET 0.0 -25.0 0.0\n", "")
        line = _line_of(text, "End Site") + 2  # the End Site's closing brace
    else:
        text = CHAIN.replace("OFFSET 0.0 -30.0 0.0", "OFFSET 0.0 -30.0")
        line = _line_of(text, "CHANNELS 3 Xrotation")  # the third number is missing; CHANNELS is found instead
    path = _write(tmp_path, text, f"{case}.bvh")
    with pytest.raises(InputFormatError) as info:
        read_bvh(path)
    assert info.value.path == str(path)
    assert info.value.line == line, str(info.value)
    assert str(path) in str(info.value) and f"line {line}" in str(info.value)


def test_two_roots(tmp_path):
    second = "ROOT Prop\n{\n  OFFSET 1 2 3\n  CHANNELS 3 Xposition Yposition Zposition\n" \
        "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\n"
    lines = CHAIN.splitlines()
    at = lines.index("MOTION")
    lines[at:at] = second.splitlines()
    lines[-2] += " 5 6 7"
    lines[-1] += " 5 6 7"
    clip = read_bvh(_write(tmp_path, "\n".join(lines) + "\n"), scale=1.0)
    js = clip.joint_set
    assert js.parents[js.index("Prop")] == -1
    np.testing.assert_allclose(clip.positions[1, js.index("Prop_end")], [5, 7, 7])


def test_not_a_bvh_file(tmp_path):
    path = _write(tmp_path, "0.1 0.2 0.3 0\n", "x.bvh")
    with pytest.raises(InputFormatError, match="HIERARCHY"):
        read_bvh(path)
    with pytest.raises(InputFormatError, match="not found"):
        read_bvh(tmp_path / "missing.bvh")
