"""``python -m core library ...`` run as a real subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.io.library import Library, RecordingAutosaver, recover, save_motion_to_library
from core.io.msr import read_msr
from core.io.trajectory_csv import read_trajectory_csv
from core.upg.model import LearnedMotion
from tests.test_library_support import synthetic_model

REPO = Path(__file__).resolve().parent.parent


def cli(*args: str | Path, full: bool = False) -> subprocess.CompletedProcess:
    """Run the library command in a subprocess: through ``python -m core library`` (``full``), or
    through ``python -m core.cli.library``, the same parser and actions without importing every
    other command (which costs seconds per call on a loaded machine)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    entry = ["-m", "core", "library"] if full else ["-m", "core.cli.library"]
    return subprocess.run([sys.executable, *entry, *map(str, args)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=120)


def _core(*args: str) -> subprocess.CompletedProcess:
    """Another ``python -m core`` command in a subprocess."""
    return subprocess.run([sys.executable, "-m", "core", *args], cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)),
                          capture_output=True, text=True, timeout=240)


def test_full_command_line(msr_files, tmp_path):
    out = cli("x.upglib", "--help", full=True)
    assert out.returncode == 0
    for action in ("list", "add", "remove", "rename", "export", "tag", "info", "merge", "recover"):
        assert action in out.stdout
    lib = tmp_path / "show.upglib"
    assert cli(lib, "add", msr_files[0], "--name", "wave", "--no-angles", full=True).returncode == 0
    out = cli(lib, "rename", "nope", "x", full=True)
    assert out.returncode == 2 and "error: library has no motion 'nope'" in out.stderr


def test_library_commands_end_to_end(msr_files, tmp_path):
    lib = tmp_path / "show.upglib"
    out = cli(lib, "add", msr_files[0], "--name", "wave", "--tag", "arm")
    assert out.returncode == 0, out.stderr
    assert "added 'wave'" in out.stdout and lib.exists()
    assert cli(lib, "add", msr_files[1], "--no-angles").returncode == 0
    out = cli(lib, "list")
    assert out.returncode == 0
    first = read_msr(msr_files[0])
    wave_line = next(line for line in out.stdout.splitlines() if line.startswith("wave "))
    assert f" {first.n_frames} " in wave_line and "[arm]" in wave_line and "human angles" in wave_line
    assert "2 motion(s)" in out.stdout

    assert cli(lib, "tag", "wave", "greeting").returncode == 0
    assert cli(lib, "rename", "wave", "big wave").returncode == 0
    assert (tmp_path / "show.upglib.bak").exists()
    assert Library.load(lib).get("big wave").tags == ["arm", "greeting"]

    out = cli(lib, "info", "big wave")
    assert out.returncode == 0 and "kinect_v1 (20 joints)" in out.stdout

    csv = tmp_path / "wave.csv"
    assert cli(lib, "export", "big wave", "-o", csv).returncode == 0
    assert read_trajectory_csv(csv).n_frames == first.n_frames
    out = cli(lib, "export", "big wave", "-o", tmp_path / "wave.json")
    assert out.returncode == 2 and "no learned model" in out.stderr

    model = synthetic_model(np.random.default_rng(5))
    save_motion_to_library(f"{lib}::trained", model)
    out = cli(lib, "list")
    assert "trained" in out.stdout and "rmse_deg=" in out.stdout and "model" in out.stdout
    js = tmp_path / "trained.json"
    assert cli(lib, "export", "trained", "-o", js).returncode == 0
    assert LearnedMotion.from_json(js.read_text()).to_dict() == model.to_dict()

    assert cli(lib, "remove", msr_files[1].name.replace("_skeleton3D.txt", "")).returncode == 0
    assert Library.load(lib).names() == ["big wave", "trained"]

    other = tmp_path / "other.upglib"
    save_motion_to_library(f"{other}::trained", model)
    out = cli(lib, "merge", other)
    assert out.returncode == 0
    assert Library.load(lib).names() == ["big wave", "trained", "trained (2)"]


def test_damaged_or_missing_library_gives_clear_errors(msr_files, tmp_path):
    lib = tmp_path / "show.upglib"
    out = cli(lib, "list")
    assert out.returncode == 2 and "no such library" in out.stderr
    assert cli(lib, "add", msr_files[0], "--no-angles").returncode == 0
    good = lib.read_bytes()
    lib.write_bytes(good[: len(good) // 2])
    out = cli(lib, "list")
    assert out.returncode == 2 and str(lib) in out.stderr and "truncated" in out.stderr
    out = cli(lib, "add", msr_files[1])  # a damaged library is never overwritten
    assert out.returncode == 2 and lib.read_bytes() == good[: len(good) // 2]
    lib.write_bytes(good)
    out = cli(lib, "remove", "nope")
    assert out.returncode == 2 and "no motion 'nope'" in out.stderr and lib.read_bytes() == good
    bad_input = tmp_path / "bad_skeleton3D.txt"
    bad_input.write_text("1 2 3\n")
    out = cli(tmp_path / "new.upglib", "add", bad_input)
    assert out.returncode == 2 and "line 1" in out.stderr and not (tmp_path / "new.upglib").exists()


def test_recover_adds_autosaved_recordings(msr_files, tmp_path):
    clip = read_msr(msr_files[3])
    saver = RecordingAutosaver(tmp_path / "autosave", clip.joint_set, interval_s=3600, name="lost take")
    for i in range(clip.n_frames):
        saver.append(clip.frame(i))
    saver.flush()
    lib = tmp_path / "show.upglib"
    out = cli(lib, "recover", tmp_path / "autosave")
    assert out.returncode == 0, out.stderr
    rec = Library.load(lib).get("lost take").recording
    assert rec.positions.tobytes() == clip.positions.tobytes()
    assert not saver.session_dir.exists() and recover(tmp_path / "autosave") == []


@pytest.mark.parametrize("target", ["show.upglib", "::name", "lib::"])
def test_bad_train_targets(tmp_path, target):
    from core.errors import LibraryError

    with pytest.raises(LibraryError, match="LIB::NAME"):
        save_motion_to_library(str(tmp_path / target) if target == "show.upglib" else target,
                               synthetic_model(np.random.default_rng(0)))


def test_add_a_bvh_rig_with_a_joint_map(tmp_path):
    from tests.test_io_bvh_rigs import MMD_NAMES, _mmd_file

    src = _mmd_file(tmp_path)
    jm = tmp_path / "mmd.toml"
    jm.write_text("".join(f'{role} = "{name}"\n' for name, role in MMD_NAMES.items()), encoding="utf-8")
    lib = tmp_path / "rigs.upglib"
    out = cli(lib, "add", src, "--name", "plain")
    assert out.returncode == 0 and "warning:" in out.stdout and "--joint-map" in out.stdout   # stored without angles
    out = cli(lib, "add", src, "--name", "mapped", "--joint-map", jm)
    assert out.returncode == 0, out.stderr
    assert "human angles" in out.stdout and "warning" not in out.stdout
    assert "human" in Library.load(lib).get("mapped").trajectories
    out = cli(lib, "add", src, "--joint-map", tmp_path / "absent.toml")
    assert out.returncode == 2 and "absent.toml" in out.stderr


def test_train_a_library_motion_in_place_keeps_its_tags_sound_and_recording(tmp_path):
    from core.io.library import import_recording
    from core.sound.soundtrack import Soundtrack
    from tests.sound_support import write_tone

    lib_path = tmp_path / "takes.upglib"
    lib = Library(path=lib_path)
    import_recording(lib, "demo://?seconds=4", name="take1")
    lib.tag("take1", "arm")
    lib.set_sound("take1", Soundtrack.from_file(write_tone(tmp_path / "t.wav", seconds=1.0)))
    lib.save()
    out = _core("train", f"{lib_path}::take1", "-o", f"{lib_path}::take1")
    assert out.returncode == 0, out.stderr
    back = Library.load(lib_path)
    motion = back.get("take1")
    assert motion.model is not None and motion.recording is not None and "arm" in motion.tags
    assert "take1" in back.sounds and "robot" in motion.trajectories
    info = cli(lib_path, "info", "take1")
    assert info.returncode == 0 and "sections:   intro 0.0-" in info.stdout, info.stdout
    before = lib_path.read_bytes()
    for args, message in ((["train", f"{lib_path}::nope", "-o", str(tmp_path / "x.json")], "no motion 'nope'"),
                          (["train", f"{lib_path}::take1", "--up", "z", "-o", str(tmp_path / "x.json")],
                           "--joint-map and --up apply to skeleton files")):
        out = _core(*args)
        assert out.returncode == 2 and message in out.stderr, out.stderr
    assert lib_path.read_bytes() == before and not (tmp_path / "x.json").exists()


def test_add_robot_joint_angles_from_a_csv(tmp_path):
    from core.io.trajectory_csv import write_trajectory_csv
    from core.trajectory import JointTrajectory

    t = np.arange(60) / 30.0
    angles = np.column_stack([40 + 20 * np.sin(2 * np.pi * t), 30 + 10 * np.cos(2 * np.pi * t)])
    csv_path = tmp_path / "edited.csv"
    write_trajectory_csv(JointTrajectory(t, angles, ("r_shoulder_pitch", "r_elbow")), csv_path)
    lib = tmp_path / "a.upglib"
    out = cli(lib, "add", csv_path, "--tag", "hand-edited")
    assert out.returncode == 0 and "robot angles, 60 frames" in out.stdout, out.stdout + out.stderr
    motion = Library.load(lib).get("edited")
    assert motion.recording is None and "hand-edited" in motion.tags
    np.testing.assert_allclose(motion.trajectories["robot"].angles, angles, atol=1e-6)
    human = tmp_path / "human.csv"
    write_trajectory_csv(JointTrajectory(t, angles, ("left_shoulder_pitch", "left_elbow_flexion")), human)
    before = lib.read_bytes()
    out = cli(lib, "add", human)
    assert out.returncode == 2 and "human.csv, line 1: unknown joint 'left_shoulder_pitch'" in out.stderr
    assert cli(lib, "add", csv_path, "--up", "z").returncode == 2
    assert lib.read_bytes() == before


def test_export_into_a_missing_folder_names_the_file_not_a_temporary(tmp_path):
    from core.io.atomic import atomic_write_bytes
    from core.io.trajectory_csv import write_trajectory_csv
    from core.trajectory import JointTrajectory

    t = np.arange(30) / 30.0
    csv_path = tmp_path / "edited.csv"
    write_trajectory_csv(JointTrajectory(t, np.column_stack([40 + 10 * t, 30 - 5 * t]),
                                         ("r_shoulder_pitch", "r_elbow")), csv_path)
    lib = tmp_path / "a.upglib"
    assert cli(lib, "add", csv_path).returncode == 0
    target = tmp_path / "nowhere" / "out.csv"
    out = cli(lib, "export", "edited", "-o", target)
    assert out.returncode == 2 and out.stderr.strip() == f"error: {target}: the folder '{target.parent}' does not exist"
    with pytest.raises(FileNotFoundError) as info:
        atomic_write_bytes(target, b"x")
    assert info.value.filename == str(target) and ".tmp" not in str(info.value)
