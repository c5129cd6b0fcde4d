"""The MuJoCo preview with a user's own robot: an MJCF without cameras, joints other than the Bioloid's.

The preview's ``front_side`` camera is the Bioloid MJCF's; a user's model
without it is shown through MuJoCo's free camera aimed at the robot (a note,
not an error), while a camera asked for by name that the model lacks is an
error naming the MJCF file. The built-in demo moves the profile's own joints.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from core.cli import main  # noqa: E402
from core.io.mujoco_preview import MujocoPreview, PreviewError, demo_wave_deg  # noqa: E402
from core.io.mujoco_sink import MujocoSink  # noqa: E402
from core.robot import load_profile  # noqa: E402

#: A two-joint arm on a red block, facing +y (its left is -x): no <camera> at all.
MJCF = """<mujoco model="tiny_arm">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <joint damping="0.02" armature="0.001"/>
    <geom contype="0" conaffinity="0"/>
    <position kp="20" kv="0.3" forcerange="-4 4"/>
  </default>
  <worldbody>
    <light pos="0 1 1.5" dir="0 -0.5 -1"/>
    <geom name="floor" type="plane" size="1 1 0.05" rgba="0.5 0.5 0.5 1"/>
    <body name="base" pos="0 0 0.1">
      <geom type="box" size="0.05 0.05 0.1" rgba="1 0 0 1" mass="0.5"/>
      <body name="upper" pos="0 0 0.1">
        <joint name="base_yaw" axis="0 0 1" range="-90 90"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.02" rgba="0 1 0 1" mass="0.1"/>
        <body name="fore" pos="0 0 0.1">
          <joint name="arm_pitch" axis="1 0 0" range="-60 120"/>
          <geom type="capsule" fromto="0 0 0 0 0.12 0" size="0.015" rgba="0 0 1 1" mass="0.05"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="base_yaw" joint="base_yaw" ctrlrange="-1.5707963 1.5707963"/>
    <position name="arm_pitch" joint="arm_pitch" ctrlrange="-1.0471976 2.0943951"/>
  </actuator>
</mujoco>
"""

PROFILE = """[robot]
name = "tiny_arm"
description = "Two XM430-W350 on a block, protocol 2.0"
protocol = 2.0
baudrate = 1000000
servo_model = "XM430-W350"
retarget_mode = "direct"
mjcf = "tiny_arm.xml"

[retarget]
method = "geometric"
torso_body = "base"
forward = "+y"
left = "-x"
up = "+z"

[servo_models.XM430-W350]
resolution = 4096
range_deg = 360.0
center = 2048
max_speed_dps = 276.0

[[joints]]
name = "base_yaw"
servo_id = 1
direction = 1
zero_offset_deg = 0.0
min_deg = -90.0
max_deg = 90.0
max_speed_dps = 150.0
rest_deg = 0.0

[[joints]]
name = "arm_pitch"
servo_id = 2
direction = 1
zero_offset_deg = 0.0
min_deg = -60.0
max_deg = 120.0
max_speed_dps = 150.0
rest_deg = 0.0
"""


def _write_robot(folder: Path, mjcf: str = MJCF) -> Path:
    (folder / "tiny_arm.xml").write_text(mjcf, encoding="utf-8")
    path = folder / "tiny_arm.toml"
    path.write_text(PROFILE, encoding="utf-8")
    return path


@pytest.fixture()
def robot(tmp_path) -> Path:
    """The profile's path; its MJCF (no cameras) lies beside it."""
    return _write_robot(tmp_path)


def _red_pixels(frame: np.ndarray) -> int:
    """Pixels of the robot's red block."""
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    return int(np.count_nonzero((r > 90) & (r > 2 * g + 20) & (r > 2 * b + 20)))


def _read_rgb(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, f"{path} is not a readable image"
    return image[:, :, ::-1]


def test_preview_of_a_model_without_cameras_uses_the_free_camera(robot, caplog):
    profile = load_profile(robot)
    with caplog.at_level(logging.WARNING, logger="upg.preview"):
        preview = MujocoPreview(profile, width=160, height=120, physics=False)
    with preview:
        assert preview.camera is None and preview.free_camera is not None
        note = preview.camera_note
        assert note is not None and str(robot.parent / "tiny_arm.xml") in note and "free camera" in note
        assert [r.getMessage() for r in caplog.records if r.name == "upg.preview"] == [f"note: {note}"]
        # Aimed at the robot (block and arm: z from 0 to 0.3 m) from its front (+y) and right (+x).
        cam = preview.free_camera
        assert np.allclose(cam.lookat[:2], 0.0, atol=0.07) and 0.05 < cam.lookat[2] < 0.3
        az, el = math.radians(cam.azimuth), math.radians(cam.elevation)
        position = np.asarray(cam.lookat) - cam.distance * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        assert position[1] > 0.2 and position[0] > 0.05 and position[2] > cam.lookat[2]
        frame = preview.render()
        assert frame.shape == (120, 160, 3)
        red = _red_pixels(frame)
        assert red > 200, f"the robot's block is not in view ({red} red pixels)"
        # Whole in the frame: no red on the border.
        border = np.concatenate([frame[0], frame[-1], frame[:, 0], frame[:, -1]])[None]
        assert _red_pixels(border) == 0
    # Said once: a second preview of the same file keeps its note but logs nothing.
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="upg.preview"):
        with MujocoPreview(profile, width=64, height=48) as again:
            assert again.camera_note == note
    assert not [r for r in caplog.records if r.name == "upg.preview"]


def test_sink_opens_writes_and_renders_without_cameras(robot):
    profile = load_profile(robot)
    sink = MujocoSink(profile, width=160, height=120)
    sink.open()
    try:
        for k in range(50):
            sink.write(np.array([30.0, 60.0]), k / 100.0)
        status = sink.status()
        assert status.connected and status.measured_deg.shape == (2,)
        assert _red_pixels(sink.render()) > 200
    finally:
        sink.close()


def test_render_png_and_moving_pose_with_a_model_without_cameras(robot, tmp_path, capsys):
    rest_png, moved_png = tmp_path / "rest.png", tmp_path / "moved.png"
    csv = tmp_path / "move.csv"
    csv.write_text("time,base_yaw,arm_pitch\n0,0,0\n1,60,100\n", encoding="utf-8")
    still = tmp_path / "still.csv"
    still.write_text("time,base_yaw,arm_pitch\n0,0,0\n1,0,0\n", encoding="utf-8")
    assert main(["render", str(still), "--robot", str(robot), "--no-physics", "-o", str(rest_png)]) == 0
    assert main(["render", str(csv), "--robot", str(robot), "--no-physics", "-o", str(moved_png)]) == 0
    out = capsys.readouterr().out
    assert out.count("wrote") == 2
    rest, moved = _read_rgb(rest_png), _read_rgb(moved_png)
    assert rest.shape == moved.shape == (240, 320, 3)
    assert _red_pixels(rest) > 500
    assert np.mean(np.abs(rest.astype(int) - moved.astype(int))) > 0.5, "the arm's move is not visible"


def test_render_demo_moves_the_profiles_own_joints(robot, tmp_path, capsys):
    from core.io.mujoco_preview import demo_has_wave

    profile = load_profile(robot)
    assert not demo_has_wave(profile)
    poses = np.array([demo_wave_deg(profile, t) for t in np.arange(0.0, 4.0, 0.01)])
    assert np.allclose(poses[0], profile.rest_deg)
    assert np.all(poses >= profile.min_deg - 1e-9) and np.all(poses <= profile.max_deg + 1e-9)
    swing = poses.max(axis=0) - poses.min(axis=0)
    assert np.all(swing > 20.0), f"every joint moves in the demo, swings {swing}"
    speed = np.abs(np.diff(poses, axis=0)).max(axis=0) / 0.01
    assert np.all(speed <= profile.max_speed_dps)
    sheet = tmp_path / "demo.png"
    assert main(["render", "demo", "--robot", str(robot), "--sheet", "4", "--width", "160", "--height", "120",
                 "-o", str(sheet)]) == 0
    err = capsys.readouterr().err
    assert "note:" in err and "tiny_arm" in err and "each of its 2 joints" in err
    assert _read_rgb(sheet).shape == (240, 320, 3)


def test_bioloid_demo_is_the_arm_wave_unchanged():
    profile = load_profile("bioloid")
    names = profile.joint_names
    for t in (0.0, 0.3, 1.0, 2.37, 3.9):
        ease = 0.5 - 0.5 * math.cos(math.pi * min(max(t, 0.0), 1.0))
        expected = profile.rest_deg.copy()
        for name, value in {"r_shoulder_pitch": 90.0 * ease, "r_shoulder_roll": 70.0 * ease,
                            "r_elbow": ease * (70.0 + 30.0 * math.sin(2 * math.pi * 1.2 * t)),
                            "l_shoulder_pitch": ease * 25.0 * math.sin(2 * math.pi * 0.5 * t),
                            "l_elbow": ease * 20.0}.items():
            expected[names.index(name)] = value
        expected = np.clip(expected, profile.min_deg, profile.max_deg)
        assert np.array_equal(demo_wave_deg(profile, t), expected)


def test_bioloid_keeps_its_front_side_camera():
    with MujocoPreview("bioloid", width=64, height=48, physics=False) as preview:
        assert preview.camera == "front_side" and preview.camera_note is None and preview.free_camera is None
        default = preview.render()
    with MujocoPreview("bioloid", width=64, height=48, physics=False, camera="front_side") as named:
        assert np.array_equal(named.render(), default)


def test_asked_for_camera_the_model_lacks_is_an_error_naming_the_file(robot, tmp_path, capsys):
    profile = load_profile(robot)
    xml = str(robot.parent / "tiny_arm.xml")
    for name in ("front_side", "top"):
        with pytest.raises(PreviewError) as err:
            MujocoPreview(profile, camera=name)
        text = str(err.value)
        assert xml in text and "has no cameras" in text and f'<camera name="{name}"' in text, text
    out = tmp_path / "x.png"
    assert main(["render", "demo", "--robot", str(robot), "--camera", "top", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown camera 'top'") and xml in err
    assert not out.exists()
    # 'free' asks for the free camera explicitly: no note then.
    with MujocoPreview(profile, width=64, height=48, camera="free") as free:
        assert free.camera is None and free.camera_note is None


def test_model_with_other_cameras_lists_them(tmp_path):
    mjcf = MJCF.replace('<light pos="0 1 1.5"', '<camera name="top" pos="0 0 1.5"/>\n    <light pos="0 1 1.5"')
    profile = load_profile(_write_robot(tmp_path, mjcf))
    with MujocoPreview(profile, width=64, height=48, camera="top") as top:
        assert top.camera == "top"
    with MujocoPreview(profile, width=64, height=48) as default:   # no front_side: the free camera
        assert default.camera is None and default.camera_note is not None
    with pytest.raises(PreviewError, match=r"tiny_arm\.xml has the camera\(s\) top"):
        MujocoPreview(profile, camera="side")


def test_engine_host_starts_its_engine_with_a_model_without_cameras(robot):
    import time

    from app.engine_host import EngineHost

    host = EngineHost(load_profile(robot), preview_size=(160, 120))
    try:
        assert host.configure(None).result(60) is None
        assert host.engine is not None and host.mujoco_sink is not None
        assert host.preview_note is not None and "tiny_arm.xml" in host.preview_note
        deadline = time.monotonic() + 20.0
        while host.latest_frame()[1] is None and host.render_error is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert host.render_error is None
        frame = host.latest_frame()[1]
        assert frame is not None and frame.shape == (120, 160, 3)
    finally:
        host.shutdown().result(30)
