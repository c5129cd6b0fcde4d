"""The capture layer on the real MSR Action3D recordings (skipped without ../shared/data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.capture.angles import COL, PHYSICAL_RANGES
from core.capture.live import LiveAngleTracker
from core.capture.pipeline import clip_to_angles, clip_to_robot, clips_to_angles
from core.io.msr import read_msr
from core.robot import load_profile
from core.trajectory import HUMAN_ANGLES


@pytest.fixture(scope="module")
def all_angles(msr_files: list[Path]):
    clips = [read_msr(p) for p in msr_files]
    return clips, clips_to_angles(clips)


def _by_name(msr_files, all_angles, stem: str):
    clips, trajs = all_angles
    for p, c, t in zip(msr_files, clips, trajs):
        if p.name.startswith(stem):
            return c, t
    raise AssertionError(f"{stem} not in the data")


def test_every_clip_stays_in_physical_ranges(msr_files, all_angles) -> None:
    clips, trajs = all_angles
    assert len(trajs) == 270
    for path, traj in zip(msr_files, trajs):
        for k, name in enumerate(HUMAN_ANGLES):
            values = traj.angles[traj.valid[:, k], k]
            lo, hi = PHYSICAL_RANGES[name]
            assert np.all((values >= lo) & (values <= hi)), f"{path.name}: {name} leaves [{lo}, {hi}]"
        # Kinect v1 has no orientations: head yaw is invalid, never a made-up number.
        assert not traj.valid[:, COL["head_yaw"]].any()
        assert np.isnan(traj.angles[:, COL["head_yaw"]]).all()


def _range(traj, name: str) -> float:
    v = traj.column(name)
    v = v[np.isfinite(v)]
    return float(np.percentile(v, 95) - np.percentile(v, 5))


def _shoulder_range(traj, side: str) -> float:
    return max(_range(traj, f"{side}_shoulder_pitch"), _range(traj, f"{side}_shoulder_roll"))


@pytest.mark.parametrize("action", ["a01", "a02"])
def test_one_arm_waves_move_the_right_arm_only(msr_files, all_angles, action: str) -> None:
    clips, trajs = all_angles
    rows = [(_shoulder_range(t, "right"), _shoulder_range(t, "left"))
            for p, t in zip(msr_files, trajs) if p.name.startswith(action + "_")]
    right, left = np.array(rows).T
    assert len(rows) >= 10
    # The waving (right) shoulder moves through tens of degrees ...
    assert np.median(right) > 40.0 and np.mean(right > 30.0) > 0.9
    # ... the other arm stays nearly still in most clips (subject 2 fidgets) ...
    assert np.median(left) < 25.0
    # ... and left/right are not swapped: the right arm moves far more in most
    # clips (subject 2 swings both arms about in a01).
    assert np.mean(right > 2.0 * left) >= 0.75
    assert np.median(right) > 3.0 * np.median(left)


def test_two_hand_wave_moves_both_arms(msr_files, all_angles) -> None:
    clips, trajs = all_angles
    rows = [(_shoulder_range(t, "right"), _shoulder_range(t, "left"))
            for p, t in zip(msr_files, trajs) if p.name.startswith("a11_")]
    right, left = np.array(rows).T
    assert np.median(right) > 60.0 and np.median(left) > 60.0


def test_lost_frames_are_invalid_or_flagged_repaired(msr_files, all_angles) -> None:
    clips, trajs = all_angles
    seen = 0
    for clip, traj in zip(clips, trajs):
        lost = clip.lost_frames
        if not lost.any():
            continue
        seen += 1
        arm_cols = [COL[n] for n in HUMAN_ANGLES if n != "head_yaw"]
        sub_valid = traj.valid[np.ix_(lost, arm_cols)]
        sub_rep = traj.repaired[np.ix_(lost, arm_cols)]
        # Every lost sample is either left invalid (NaN) or interpolated and flagged.
        assert np.all(~sub_valid | sub_rep), clip.source
        assert np.isnan(traj.angles[np.ix_(lost, arm_cols)][~sub_valid]).all()
        assert traj.meta["lost_frames"] == int(lost.sum())
    assert seen == 7  # the README: 7 files have lost frames


def test_real_elbow_glitch_is_repaired(msr_files, all_angles) -> None:
    # a12_s04_e01 (side boxing): the right elbow jumps from ~25 to ~125 degrees for
    # frames 14-15 and comes straight back; the bone lengths of this fitted
    # skeleton stay constant, so the spike test has to catch it.
    clip, traj = _by_name(msr_files, all_angles, "a12_s04_e01")
    raw = clip_to_angles(clip, smooth=False, repair=False).column("right_elbow")
    assert raw[14] - raw[13] > 80 and raw[15] - raw[16] > 80
    c = COL["right_elbow"]
    assert traj.repaired[14:16, c].all() and not traj.repaired[10:14, c].any()
    fixed = clip_to_angles(clip, smooth=False).column("right_elbow")
    assert np.all(np.abs(fixed[14:16] - 0.5 * (raw[13] + raw[16])) < 10.0)
    # a11_s02_e01: one-frame spike 26 -> 126 -> 23 at frame 25.
    clip, traj = _by_name(msr_files, all_angles, "a11_s02_e01")
    assert traj.repaired[25, c] and traj.column("right_elbow")[25] < 50.0


def test_glitches_are_rare_on_real_data(all_angles) -> None:
    clips, trajs = all_angles
    frames = sum(c.n_frames for c in clips)
    # Glitch repairs (frames repaired although the tracker had them) are the exception.
    glitched = sum(int((t.repaired.any(axis=1) & ~c.lost_frames).sum()) for t, c in zip(trajs, clips))
    assert 20 < glitched < 0.03 * frames


def test_robot_trajectory_has_the_bioloid_columns(msr_files) -> None:
    clip = read_msr(msr_files[0])
    profile = load_profile("bioloid")
    robot = clip_to_robot(clip, profile)
    assert robot.joints == profile.joint_names
    assert np.all(robot.angles >= profile.min_deg - 1e-9) and np.all(robot.angles <= profile.max_deg + 1e-9)
    assert robot.meta["robot"] == "bioloid" and robot.meta["lost_frames"] == 0
    assert clip_to_robot(clip, "bioloid").joints == profile.joint_names


def test_live_tracker_follows_the_recorded_path(msr_files, all_angles) -> None:
    clip, traj = _by_name(msr_files, all_angles, "a01_s01_e01")
    tracker = LiveAngleTracker(clip.joint_set)
    live = np.array([tracker.update(clip.frame(i)) for i in range(clip.n_frames)])
    c = COL["right_shoulder_pitch"]
    # Causal filtering lags, but it tracks the same motion.
    assert np.corrcoef(live[:, c], traj.angles[:, c])[0, 1] > 0.9
    assert np.median(np.abs(live[:, c] - traj.angles[:, c])) < 15.0
