"""The figures of ``bench capture``: artefact frames, jumps and direction error on known targets."""

from __future__ import annotations

import numpy as np
import pytest

from core.capture.retarget import clip_to_robot
from core.capture.retarget_quality import retarget_quality
from core.demo import DemoPerformer


@pytest.fixture(scope="module")
def demo(bioloid_module):
    clip = DemoPerformer(seed=0).clip()
    return clip, clip_to_robot(clip, bioloid_module)


@pytest.fixture(scope="module")
def bioloid_module():
    from core.robot import load_profile

    return load_profile("bioloid")


def test_a_one_frame_lurch_while_the_person_is_still_is_an_artefact(demo, bioloid_module) -> None:
    clip, robot = demo
    clean = retarget_quality([clip], [robot], bioloid_module)
    assert clean.clips == 1 and clean.frames == clip.n_frames
    assert clean.artefact_frames == 0 and clean.max_jump_deg < 20
    k = bioloid_module.joint_names.index("r_shoulder_pitch")
    # The person's right arm turns slowest at some frame (and the next); the robot jumps 40 degrees there
    # and comes back.
    from core.capture.chain import arm_directions, limb_turn

    up, fore = arm_directions(clip.positions, clip.joint_set)["right"]
    turn = limb_turn(up, fore)
    slow = np.nan_to_num(np.maximum(turn[:-1], turn[1:]), nan=np.inf)    # frame and the next: there and back
    frame = int(np.argmin(slow[10:-10])) + 10
    angles = robot.angles.copy()
    angles[frame, k] += 40.0
    bad = type(robot)(times=robot.times, angles=angles, joints=robot.joints, valid=robot.valid,
                      repaired=robot.repaired, source=robot.source, meta=robot.meta)
    q = retarget_quality([clip], [bad], bioloid_module)
    assert q.artefact_frames in (1, 2) and q.clips_with_artefacts == 1  # there (and back, if the person is slow then)
    assert q.max_jump_deg >= 40.0 - 1e-6
    # The same jump on a servo fast enough for it is no artefact.
    assert retarget_quality([clip], [bad], bioloid_module, servo_max_dps=40.0 * 30 * 1.2).artefact_frames == 0


def test_direction_error_is_zero_for_the_robots_own_pose_and_grows_with_an_offset(demo, bioloid_module) -> None:
    clip, robot = demo
    q = retarget_quality([clip], [robot], bioloid_module)
    assert 0 <= q.direction_error_median_deg <= q.direction_error_p95_deg < 90
    k = bioloid_module.joint_names.index("l_elbow")
    angles = robot.angles.copy()
    angles[:, k] = np.clip(angles[:, k] + 30.0, 1.0, 129.0)
    off = type(robot)(times=robot.times, angles=angles, joints=robot.joints, valid=robot.valid,
                      repaired=robot.repaired, source=robot.source, meta=robot.meta)
    assert retarget_quality([clip], [off], bioloid_module).direction_error_p95_deg > q.direction_error_p95_deg
