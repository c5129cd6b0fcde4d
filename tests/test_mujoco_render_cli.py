"""``python -m core render`` in a real subprocess: PNG, contact sheet, MP4, CSV and learned-motion input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from core.io.mujoco_preview import MujocoPreview  # noqa: E402
from core.robot import load_profile  # noqa: E402
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


def _render(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "core", "render", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def _read_rgb(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None, f"{path} is not a readable image"
    return image[:, :, ::-1]


def _expected_frame(camera: str, **angles: float) -> np.ndarray:
    profile = load_profile("bioloid")
    pose = profile.rest_deg.copy()
    for name, value in angles.items():
        pose[profile.joint_names.index(name)] = value
    with MujocoPreview(profile, width=320, height=240, physics=False, camera=camera,
                       multisample=4) as preview:   # as the render command draws
        preview.reset(pose)
        return preview.render()


@pytest.fixture(scope="module")
def arm_forward_frame() -> np.ndarray:
    """Side view with the right arm pointing straight ahead (shoulder pitch 90)."""
    return _expected_frame("side", r_shoulder_pitch=90.0)


def test_csv_trajectory_renders_the_commanded_pose(tmp_path, arm_forward_frame):
    csv = tmp_path / "raise.csv"
    rows = ["time,r_shoulder_pitch,r_elbow"] + [f"{t / 10:.1f},{min(90.0, 90.0 * t / 10):.3f},0"
                                                 for t in range(0, 16)]
    csv.write_text("\n".join(rows) + "\n")
    out = tmp_path / "raise.png"
    proc = _render(str(csv), "-o", str(out), "--camera", "side", "--no-physics", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "wrote" in proc.stdout
    frame = _read_rgb(out)
    assert frame.shape == (240, 320, 3)
    rest = _expected_frame("side")
    # The end of the file (1.5 s, arm at 90) is what the PNG shows: not the rest pose.
    assert np.abs(frame.astype(int) - arm_forward_frame.astype(int)).mean() < 1.0
    assert np.abs(frame.astype(int) - rest.astype(int)).mean() > 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["raise.csv", "raise.png"], "no temporary files left"


def test_learned_motion_json_plays_through_the_motion_player(tmp_path, arm_forward_frame):
    still = RhythmicPart.empty()
    motion = LearnedMotion(
        joints=(
            JointModel("r_shoulder_pitch", DiscretePart(0.0, [0.0, 0.2], [0.0, 90.0], b=20.0, d=10.0), still),
            JointModel("r_elbow", DiscretePart(0.0, [0.0], [0.0]), still),
        ),
        omega=2 * np.pi, duration=3.0, meta={"robot": "bioloid"},
    )
    path = tmp_path / "raise.json"
    path.write_text(motion.to_json())
    out = tmp_path / "raise.png"
    proc = _render(str(path), "-o", str(out), "--camera", "side", "--no-physics", "--once", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    # Critically damped goal change: after 3 s the arm is at 90 degrees.
    assert np.abs(_read_rgb(out).astype(int) - arm_forward_frame.astype(int)).mean() < 1.5


def test_demo_contact_sheet_and_mp4(tmp_path):
    from core.cli import main

    sheet = tmp_path / "sheet.png"
    # The sheet in-process (same entry point), the video in a subprocess.
    assert main(["render", "demo", "-o", str(sheet), "--sheet", "4", "--width", "200", "--height", "150"]) == 0
    image = _read_rgb(sheet)
    assert image.shape == (300, 400, 3)
    tiles = [image[r:r + 150, c:c + 200] for r in (0, 150) for c in (0, 200)]
    # The wave moves: the first tile (rest pose) differs from the last.
    assert np.abs(tiles[0].astype(int) - tiles[-1].astype(int)).sum(axis=2).max() > 100

    video = tmp_path / "wave.mp4"
    proc = _render("demo", "-o", str(video), "--seconds", "1", "--fps", "10", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    cap = cv2.VideoCapture(str(video))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    assert len(frames) == 11                       # t = 0, 0.1, ..., 1.0
    assert frames[0].shape == (240, 320, 3)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.png", "wave.mp4"]


def test_errors_exit_2_and_leave_nothing(tmp_path, capsys):
    # In-process through the same entry point (the subprocess path is covered above).
    from core.cli import main

    assert main(["render", "demo", "-o", str(tmp_path / "x.gif")]) == 2
    assert ".png or .mp4" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "nope.json"), "-o", str(tmp_path / "x.png")]) == 2
    assert "nope.json" in capsys.readouterr().err
    csv = tmp_path / "bad.csv"
    csv.write_text("time,r_shoulder_pitch,tail_wag\n0,1,2\n")
    assert main(["render", str(csv), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "tail_wag" in err and "line 1" in err
    motion = tmp_path / "m.json"
    motion.write_text('{"schema_version": 1, "joints": "no"}')
    assert main(["render", str(motion), "-o", str(tmp_path / "x.png")]) == 2
    assert "m.json" in capsys.readouterr().err
    assert main(["render", "demo", "-o", str(tmp_path / "x.png"), "--seconds", "-1"]) == 2
    assert "--seconds" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "m.json"]


def test_playback_starts_at_the_sources_first_pose(arm_forward_frame):
    from core.io.mujoco_render import iter_frames

    profile = load_profile("bioloid")
    held = profile.rest_deg.copy()
    held[profile.joint_names.index("r_shoulder_pitch")] = 90.0
    calls = []

    def constant(dt: float) -> np.ndarray:
        calls.append(dt)
        return held

    with MujocoPreview(profile, width=320, height=240, physics=True, camera="side",
                       multisample=4) as preview:
        shots = list(iter_frames(preview, constant, 0.5, [0.0, 0.5], rate_hz=100.0))
        # With physics the held arm sags a fraction of a degree under gravity, no more.
        assert abs(preview.joint_positions_deg()[profile.joint_names.index("r_shoulder_pitch")] - 90.0) < 1.0
    assert calls[0] == 0.0 and len(calls) == 51    # the start pose, then 50 ticks of 10 ms
    assert [t for t, _ in shots] == [0.0, 0.5]
    assert np.abs(shots[0][1].astype(int) - arm_forward_frame.astype(int)).mean() < 0.5
