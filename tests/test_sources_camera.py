"""camera://: the clear message without a model (no camera needed), and the landmark mapping."""

from __future__ import annotations

import numpy as np
import pytest

from core.capture.live import FrameAngles
from core.demo import DemoPerformer
from core.sources import SourceError, open_source
from core.sources.camera import LANDMARK, MEDIAPIPE_JOINTS, landmarks_to_frame


def test_without_model_says_where_to_get_it_and_how_to_pass_it():
    with pytest.raises(SourceError) as err:
        open_source("camera://0")
    text = str(err.value)
    assert "pose_landmarker" in text and "MediaPipe" in text and "camera://0?model=" in text


def test_missing_model_file_is_named(tmp_path):
    missing = tmp_path / "pose_landmarker_full.task"
    with pytest.raises(SourceError, match="pose_landmarker_full.task not found"):
        open_source(f"camera://0?model={missing}")
    with pytest.raises(SourceError, match="camera index must be a number"):
        open_source(f"camera://front?model={missing}")


def test_present_model_without_mediapipe_names_the_package(tmp_path):
    pytest.importorskip("cv2")
    try:
        import mediapipe  # noqa: F401
        pytest.skip("mediapipe is installed here")
    except ImportError:
        pass
    model = tmp_path / "pose_landmarker_lite.task"
    model.write_bytes(b"\0")
    with pytest.raises(SourceError, match="needs the 'mediapipe' package"):
        open_source(f"camera://0?model={model}")


def test_landmarks_map_to_canonical_joints_with_the_same_angles():
    clip = DemoPerformer(seed=5, seconds=1.0, lost_rate=0.0, glitches=False).clip()
    js = clip.joint_set
    frame = clip.frame(10)
    p = {name: frame.positions[js.index(name)] for name in js.joints}
    world = np.zeros((33, 3))
    for name in ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                 "left_hip", "right_hip"):
        world[LANDMARK[name]] = p[name]
    world[LANDMARK["left_ear"]] = world[LANDMARK["right_ear"]] = p["head"]
    world = world * np.array([-1.0, -1.0, 1.0])     # into MediaPipe's axes (y down)
    vis = np.ones(33)
    out = landmarks_to_frame(world, vis, 0.5)
    assert out.joint_set is MEDIAPIPE_JOINTS and out.valid.all()
    want = FrameAngles(js)(frame.positions)
    got = FrameAngles(MEDIAPIPE_JOINTS)(out.positions)
    # Arm angles depend only on shoulders, elbows, wrists and the torso frame: equal up to the
    # different "up" (neck = mid-shoulders here), within a few degrees.
    np.testing.assert_allclose(np.array(got)[[2, 5]], np.array(want)[[2, 5]], atol=1e-9)   # elbows exact
    np.testing.assert_allclose(np.array(got)[[0, 1, 3, 4]], np.array(want)[[0, 1, 3, 4]], atol=6.0)
    vis[LANDMARK["left_wrist"]] = 0.1
    vis[LANDMARK["right_hip"]] = 0.0
    low = landmarks_to_frame(world, vis, 0.5)
    invalid = {MEDIAPIPE_JOINTS.joints[i] for i in np.flatnonzero(~low.valid)}
    assert invalid == {"left_wrist", "right_hip", "hip_center", "spine"}
