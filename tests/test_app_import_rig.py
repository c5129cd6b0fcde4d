"""Importing a BVH whose rig the name matching does not know: the control room says what it found and offers a
joint map (the GUI's ``--joint-map``); nothing is added until the import succeeds."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("pytestqt")

from app.model import AppModel  # noqa: E402
from app.widgets.library_panel import LibraryPanel  # noqa: E402
from tests.test_io_bvh_rigs import MMD_NAMES, _mmd_file  # noqa: E402

WAIT_MS = 60000


@pytest.fixture
def model():
    m = AppModel("bioloid", preview=False)
    yield m
    m.shutdown()


def _joint_map(tmp_path: Path) -> Path:
    path = tmp_path / "mmd.toml"
    path.write_text("".join(f'{role} = "{name}"\n' for name, role in MMD_NAMES.items()), encoding="utf-8")
    return path


def test_an_unknown_rig_asks_for_a_joint_map_and_imports_with_it(qtbot, model, tmp_path):
    panel = LibraryPanel(model)
    qtbot.addWidget(panel)
    src = _mmd_file(tmp_path)
    asked = []
    panel.choose_joint_map = lambda path, message: asked.append((path, message)) or str(_joint_map(tmp_path))
    said = []
    model.statusMessage.connect(said.append)
    model.import_file(str(src))
    qtbot.waitUntil(lambda: len(model.library) == 1, timeout=WAIT_MS)
    # the last word is the import with the map, not the question before it
    qtbot.waitUntil(lambda: said and said[-1].startswith(f"imported {src.name} as "), timeout=WAIT_MS)
    assert said[-1].endswith("with joint map mmd.toml")
    assert len(asked) == 1 and asked[0][0] == str(src)
    assert "joints found:" in asked[0][1] and "左腕" in asked[0][1]          # what the rig has, for the user
    motion = model.library.get(model.library.names()[0])
    assert {"human", "robot"} <= set(motion.trajectories)
    assert not model.errors.entries                                       # a question, not an error


def test_declining_the_joint_map_or_a_bad_one_imports_nothing(qtbot, model, tmp_path):
    panel = LibraryPanel(model)
    qtbot.addWidget(panel)
    src = _mmd_file(tmp_path)
    panel.choose_joint_map = lambda path, message: None
    with qtbot.waitSignal(model.rigNotRecognised, timeout=WAIT_MS):
        model.import_file(str(src))
    qtbot.wait(200)
    assert len(model.library) == 0 and not model.library.dirty
    bad = tmp_path / "bad.toml"
    bad.write_text("left_elbow = \n", encoding="utf-8")
    with qtbot.waitSignal(model.errorRaised, timeout=WAIT_MS) as blocker:
        model.import_file(str(src), joint_map=str(bad))
    assert "bad.toml" in blocker.args[0] and "TOML" in blocker.args[0]
    assert len(model.library) == 0


def test_a_robot_joint_angle_csv_imports_as_a_motion_of_robot_angles(qtbot, model, tmp_path):
    import numpy as np

    from core.io.trajectory_csv import write_trajectory_csv
    from core.trajectory import JointTrajectory

    t = np.arange(90) / 30.0
    angles = np.column_stack([40 + 20 * np.sin(2 * np.pi * t), 30 + 10 * np.cos(2 * np.pi * t)])
    csv_path = tmp_path / "edited.csv"
    write_trajectory_csv(JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow")), csv_path)
    model.import_file(str(csv_path))
    qtbot.waitUntil(lambda: len(model.library) == 1, timeout=WAIT_MS)
    motion = model.library.get("edited")
    assert motion.recording is None and set(motion.trajectories) == {"robot"}
    np.testing.assert_allclose(motion.trajectories["robot"].angles, angles, atol=1e-6)
    assert not model.errors.entries


def test_imported_takes_get_the_robot_angles_train_and_the_benchmarks_use(qtbot, model, tmp_path):
    # Before, the control room retargeted the stored human angles (no upper-arm twist: the forearm's plane
    # is lost), 2-14 degrees median and up to 170 away from what `train` and `bench capture` compute.
    import numpy as np

    from app.training import robot_trajectory
    from core.capture.pipeline import clip_to_robot
    from core.demo import DemoPerformer
    from core.io.formats import save_skeleton
    from core.io.library import Motion

    clip = DemoPerformer(seed=3, seconds=4.0).clip()
    path = tmp_path / "take.csv"
    save_skeleton(clip, path)
    model.import_file(str(path))
    qtbot.waitUntil(lambda: len(model.library) == 1, timeout=WAIT_MS)
    motion = model.library.get("take")
    expected = clip_to_robot(motion.recording, model.recorder.profile)
    np.testing.assert_allclose(motion.trajectories["robot"].angles, expected.angles, atol=1e-9)
    # A motion with a recording and human angles but no stored robot angles (an older library) trains on
    # the positions too.
    bare = Motion(name="old", recording=motion.recording, trajectories={"human": motion.trajectories["human"]})
    np.testing.assert_allclose(robot_trajectory(bare, model.recorder.profile).angles, expected.angles, atol=1e-9)


def test_a_take_whose_angles_fail_is_kept_as_a_recording(qtbot, model, tmp_path, monkeypatch):
    # A live source of a rig without recognised arms: the angles fail, the take must not be lost.
    from core.io.formats import load_skeleton

    clip = load_skeleton(_mmd_file(tmp_path))
    monkeypatch.setattr(model.feed, "stop_recording", lambda: clip)
    with qtbot.waitSignal(model.errorRaised, timeout=WAIT_MS) as blocker:
        model.stop_recording()
    qtbot.waitUntil(lambda: len(model.library) == 1, timeout=WAIT_MS)
    motion = model.library.get(model.library.names()[0])
    assert motion.recording is clip and not motion.trajectories
    assert "kept without angles" in blocker.args[0] and "joints found:" in blocker.args[0]
