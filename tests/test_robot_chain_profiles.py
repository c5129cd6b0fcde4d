"""A robot's own arm chains: arms of different joint counts live as in batch, chains that cannot aim refused.

Each test writes a small upper-body puppet (a profile and its MJCF, protocol
2.0) into ``tmp_path``: it faces +y, its left is -x, z up; each arm is
shoulder roll then pitch (optionally an upper-arm twist) then the elbow.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.capture.live_robot import LiveRetargeter
from core.capture.retarget import clip_to_robot
from core.demo import DemoPerformer
from core.errors import ProfileError
from core.robot import ROBOTS_DIR, load_profile
from core.robot_chain import MIN_AXIS_ANGLE_DEG, shoulder_spread

#: name, servo id, min, max, rest, source, scale (the axes are the model's, below).
_JOINTS = {
    "r_shoulder_roll": (11, -10.0, 120.0, 0.0, "right_shoulder_roll", 1.0),
    "r_shoulder_pitch": (12, -45.0, 170.0, 0.0, "right_shoulder_pitch", 1.0),
    "r_twist": (14, -90.0, 80.0, 0.0, None, 1.0),
    "r_elbow": (13, 0.0, 135.0, 5.0, "right_elbow", 1.0),
    "l_shoulder_roll": (21, -5.0, 110.0, 0.0, "left_shoulder_roll", 1.0),
    "l_shoulder_pitch": (22, -40.0, 160.0, 0.0, "left_shoulder_pitch", 1.0),
    "l_elbow": (23, -130.0, 0.0, -5.0, "left_elbow", -1.0),
}
_AXES = {"r_shoulder_roll": "0 -1 0", "r_shoulder_pitch": "1 0 0", "r_twist": "0 0 1", "r_elbow": "1 0 0",
         "l_shoulder_roll": "0 1 0", "l_shoulder_pitch": "1 0 0", "l_elbow": "-1 0 0"}


def _body(name: str, pos: str, joint: str, inner: str, axes: dict[str, str], geom: str = "") -> str:
    lo, hi = _JOINTS[joint][1:3]
    return (f'<body name="{name}" pos="{pos}"><joint name="{joint}" axis="{axes[joint]}" range="{lo:g} {hi:g}"/>'
            f'<geom type="sphere" size="0.012" mass="0.05"/>{geom}{inner}</body>')


def _mjcf(joints: list[str], axes: dict[str, str]) -> str:
    capsule = '<geom type="capsule" fromto="0 0 0 0 0 -0.09" size="0.01" mass="0.04"/>'
    r_fore = _body("r_fa", "0 0 -0.05" if "r_twist" in joints else "0 0 -0.1", "r_elbow",
                   '<site name="r_wrist" pos="0 0 -0.09" size="0.005"/>', axes, capsule)
    if "r_twist" in joints:
        r_fore = _body("r_tw", "0 0 -0.05", "r_twist", r_fore, axes)
    r_upper = _body("r_ua", "0.02 0 0", "r_shoulder_pitch", r_fore, axes)
    right = _body("r_sh", "0.09 0 0.07", "r_shoulder_roll", r_upper, axes)
    l_fore = _body("l_fa", "0 0 -0.1", "l_elbow", '<site name="l_wrist" pos="0 0 -0.09" size="0.005"/>', axes, capsule)
    l_upper = _body("l_ua", "-0.02 0 0", "l_shoulder_pitch", l_fore, axes)
    left = _body("l_sh", "-0.09 0 0.07", "l_shoulder_roll", l_upper, axes)
    actuators = "".join(f'<position name="{j}" joint="{j}" ctrlrange="{math.radians(_JOINTS[j][1]):.10f} '
                        f'{math.radians(_JOINTS[j][2]):.10f}"/>' for j in joints)
    return f"""<mujoco model="puppet">
  <compiler angle="degree" autolimits="true"/>
  <default><joint damping="0.02" armature="0.001"/><geom contype="0" conaffinity="0"/>
    <position kp="30" kv="0.5" forcerange="-4 4"/></default>
  <worldbody>
    <body name="chest" pos="0 0 0.4"><geom type="box" size="0.07 0.04 0.09" mass="0.5"/>
      {right}
      {left}
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>
"""


def _profile_text(name: str, right: list[str], left: list[str], joints: list[str]) -> str:
    out = [f"""[robot]
name = "{name}"
description = "Arms-only puppet, XM430-W350, protocol 2.0"
protocol = 2.0
baudrate = 1000000
servo_model = "XM430-W350"
retarget_mode = "direct"
mjcf = "{name}.xml"

[retarget]
method = "chain"
torso_body = "chest"
forward = "+y"
left = "-x"
up = "+z"

[[retarget.arms]]
side = "right"
joints = {right!r}
wrist_site = "r_wrist"

[[retarget.arms]]
side = "left"
joints = {left!r}
wrist_site = "l_wrist"

[servo_models.XM430-W350]
resolution = 4096
range_deg = 360.0
center = 2048
max_speed_dps = 276.0
""".replace("'", '"')]
    for j in joints:
        sid, lo, hi, rest, source, scale = _JOINTS[j]
        out.append(f"""
[[joints]]
name = "{j}"
servo_id = {sid}
direction = 1
zero_offset_deg = 0.0
min_deg = {lo}
max_deg = {hi}
max_speed_dps = 150.0
rest_deg = {rest}
""" + (f'source = "{source}"\n' if source else "") + (f"scale = {scale}\n" if scale != 1.0 else ""))
    return "".join(out)


def _write(tmp_path: Path, name: str = "puppet", twist: bool = False, axes: dict[str, str] | None = None) -> Path:
    """A puppet's profile (and its MJCF beside it); ``twist`` gives the right arm a 4th joint."""
    right = ["r_shoulder_roll", "r_shoulder_pitch"] + (["r_twist"] if twist else []) + ["r_elbow"]
    left = ["l_shoulder_roll", "l_shoulder_pitch", "l_elbow"]
    joints = right + left
    (tmp_path / f"{name}.xml").write_text(_mjcf(joints, {**_AXES, **(axes or {})}))
    path = tmp_path / f"{name}.toml"
    path.write_text(_profile_text(name, right, left, joints))
    return path


def _unit_axis(angle_deg: float, base: np.ndarray, towards: np.ndarray) -> str:
    v = math.cos(math.radians(angle_deg)) * base + math.sin(math.radians(angle_deg)) * towards
    return " ".join(f"{x:.9f}" for x in v)


def _live(profile, clip, **options) -> np.ndarray:
    live = LiveRetargeter(profile, clip.joint_set, **options)
    return np.array([live.update_list(t, x) for t, x in zip(clip.times, clip.positions)])


# --- (A) arms of different joint counts ------------------------------------------------------

@pytest.fixture(scope="module")
def uneven(tmp_path_factory):
    return load_profile(_write(tmp_path_factory.mktemp("uneven"), "puppet4", twist=True))


@pytest.fixture(scope="module")
def even(tmp_path_factory):
    return load_profile(_write(tmp_path_factory.mktemp("even"), "puppet"))


@pytest.fixture(scope="module")
def demo_clip():
    return DemoPerformer(seed=1).clip()


def test_a_profile_with_a_four_and_a_three_joint_arm_builds_both_chains(uneven) -> None:
    arms = {a.chain.name: a.chain for a in uneven.arm_chains()}
    assert arms["right"].n_joints == 4 and arms["left"].n_joints == 3
    assert arms["right"].joints == ("r_shoulder_roll", "r_shoulder_pitch", "r_twist", "r_elbow")


def test_batch_and_live_give_the_same_angles_with_arms_of_different_joint_counts(uneven, demo_clip) -> None:
    # As tests/test_capture_chain.py checks for the Bioloid: without the filters, within 1 degree.
    cols = [uneven.joint_names.index(j) for a in uneven.arm_chains() for j in a.chain.joints]
    batch = clip_to_robot(demo_clip, uneven, smooth=False, repair=False)
    live = _live(uneven, demo_clip, smooth=False)  # stopped with "ArmsTracker needs chains with the same ..."
    both = batch.valid[:, cols] & np.isfinite(live[:, cols])
    assert both.mean() > 0.9
    assert np.max(np.abs(batch.angles[:, cols] - live[:, cols])[both]) < 1.0
    # The twist is driven (not held at its rest): the 4-joint arm is solved as a 4-joint arm.
    twist = uneven.joint_names.index("r_twist")
    assert np.ptp(live[:, twist][np.isfinite(live[:, twist])]) > 5.0
    # With the filters (zero-phase vs One Euro) they differ by the filters' lag only.
    smoothed = clip_to_robot(demo_clip, uneven)
    live_f = _live(uneven, demo_clip)
    ok = smoothed.valid[:, cols] & np.isfinite(live_f[:, cols])
    assert ok.mean() > 0.9
    assert np.median(np.abs(smoothed.angles[:, cols] - live_f[:, cols])[ok]) < 3.0


@pytest.mark.parametrize("smooth", [False, True])
def test_the_three_joint_arm_moves_as_it_does_beside_a_three_joint_arm(uneven, even, demo_clip, smooth) -> None:
    # One solver and one filter state per joint count: the left arm's joints do not depend on the right's size.
    left = ["l_shoulder_roll", "l_shoulder_pitch", "l_elbow"]
    a = _live(uneven, demo_clip, smooth=smooth)[:, [uneven.joint_names.index(j) for j in left]]
    b = _live(even, demo_clip, smooth=smooth)[:, [even.joint_names.index(j) for j in left]]
    np.testing.assert_allclose(a, b, atol=1e-9, equal_nan=True)
    assert np.isfinite(a).mean() > 0.9


def test_live_limits_and_at_limit_flags_cover_both_arms(uneven, demo_clip) -> None:
    live = LiveRetargeter(uneven, demo_clip.joint_set)
    for t, x in zip(demo_clip.times[:60], demo_clip.positions[:60]):
        out = live.update_list(t, x)
        ok = np.isfinite(out)
        assert np.all(out[ok] >= uneven.min_deg[ok] - 1e-9) and np.all(out[ok] <= uneven.max_deg[ok] + 1e-9)
    assert live.valid.shape == live.at_limit.shape == (len(uneven.joints),)


# --- (B) chains that cannot aim the arm --------------------------------------------------------

def test_the_built_in_profiles_still_build_their_arms() -> None:
    for path in sorted(ROBOTS_DIR.glob("*.toml")):
        profile = load_profile(path)
        for arm in profile.arm_chains():
            assert shoulder_spread(arm.chain.axes[:arm.chain.n_upper], arm.chain.upper_rest) > 0.5, path.name


@pytest.mark.parametrize("angle", [0.0, 5.0])
def test_parallel_shoulder_axes_are_refused_naming_the_file_arm_joints_and_angle(tmp_path, angle) -> None:
    # The pitch axis mistyped onto the roll's (0 -1 0), or within a few degrees of it.
    axis = _unit_axis(angle, np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    path = _write(tmp_path, "same_axis", axes={"r_shoulder_pitch": axis})
    profile = load_profile(path)  # the table is fine; the model is read when the chains are built
    with pytest.raises(ProfileError) as err:
        profile.arm_chains()
    text = str(err.value)
    for part in ("same_axis.toml", "same_axis.xml", "arm 'right'", "'r_shoulder_roll'", "'r_shoulder_pitch'",
                 f"{angle:.1f} degrees", "parallel"):
        assert part in text, (part, text)
    with pytest.raises(ProfileError, match="parallel"):
        clip_to_robot(DemoPerformer(seed=0, seconds=1.0).clip(), profile)  # what `angles` runs


def test_the_elbow_axis_along_the_forearm_is_refused(tmp_path) -> None:
    path = _write(tmp_path, "elbow_along", axes={"r_elbow": "0 0 1"})
    with pytest.raises(ProfileError) as err:
        load_profile(path).arm_chains()
    text = str(err.value)
    for part in ("elbow_along.toml", "arm 'right'", "'r_elbow'", "0.0 degrees", "forearm"):
        assert part in text, (part, text)


def test_an_elbow_axis_near_the_forearm_is_refused_and_one_well_off_it_is_accepted(tmp_path) -> None:
    down, forward = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    near = _write(tmp_path, "elbow_near", axes={"r_elbow": _unit_axis(MIN_AXIS_ANGLE_DEG / 2, down, forward)})
    with pytest.raises(ProfileError, match=r"'r_elbow' is 5\.0 degrees from the forearm"):
        load_profile(near).arm_chains()
    # 30 degrees off the forearm: a skewed elbow, but it bends the arm.
    skew = _write(tmp_path, "elbow_skew", axes={"r_elbow": _unit_axis(60.0, np.array([1.0, 0.0, 0.0]), down)})
    assert len(load_profile(skew).arm_chains()) == 2


def test_a_shoulder_twist_below_the_only_other_shoulder_joint_is_refused(tmp_path) -> None:
    # Roll then a twist about the hanging upper arm: perpendicular axes, but the twist never moves the
    # upper arm, so the shoulder points it along one circle only.
    path = _write(tmp_path, "twist_below", axes={"r_shoulder_pitch": "0 0 1"})
    with pytest.raises(ProfileError) as err:
        load_profile(path).arm_chains()
    text = str(err.value)
    for part in ("twist_below.toml", "arm 'right'", "'r_shoulder_pitch'", "one line only"):
        assert part in text, (part, text)


def test_a_yaw_shoulder_the_hanging_arm_lies_along_is_accepted(tmp_path) -> None:
    # Yaw (about the hanging arm at the zero pose) then pitch: the pitch takes the arm off the yaw's line,
    # so the shoulder points it anywhere. Also a twist above the elbow of a 4-joint arm.
    yaw = load_profile(_write(tmp_path, "yaw", axes={"r_shoulder_roll": "0 0 1"})).arm_chains()
    twist = load_profile(_write(tmp_path, "twist4", twist=True)).arm_chains()
    assert len(yaw) == len(twist) == 2
    right = next(a.chain for a in yaw if a.chain.name == "right")
    assert shoulder_spread(right.axes[:2], right.upper_rest) > 0.9


def test_shoulder_spread_is_the_sine_of_the_angle_for_two_joints() -> None:
    upper = np.array([0.0, 0.0, -1.0])
    for angle in (0.0, 5.0, 20.0, 90.0):
        b = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle)), 0.0])
        spread = shoulder_spread(np.array([[1.0, 0.0, 0.0], b]), upper)
        assert spread == pytest.approx(math.sin(math.radians(angle)), abs=0.02)



def test_mirror_refuses_a_chain_that_cannot_work_before_its_engine_starts(tmp_path, capsys):
    from core.cli import main

    bad = _write(tmp_path, "same_axis", axes={"r_shoulder_pitch": _AXES["r_shoulder_roll"]})
    assert main(["mirror", "--source", "demo://", "--robot", str(bad), "--sink", "mujoco", "--seconds", "1"]) == 2
    out, err = capsys.readouterr()
    assert "parallel" in err and "mirroring" not in out
