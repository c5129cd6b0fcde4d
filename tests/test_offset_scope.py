"""A whole-motion offset moves the joints the motion moves, never a standing robot's legs.

``play --offset 30`` added 30 degrees to every goal of every joint: knees and hips of a Bioloid
standing under an arms-only wave went to 30 degrees. The player's scalar offset also moved
joints the motion does not model, which hold their rest pose by contract.
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from core.cli.play import offset_spec, offset_vector
from core.errors import UPGError
from core.robot import load_profile
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart
from core.upg.player import MotionPlayer
from tests.test_playback_engine import wave

PROFILE = load_profile("bioloid")


def _with_still_legs() -> LearnedMotion:
    """``wave()`` plus a knee modelled as a constant goal (what a learner makes of a leg that stays still)."""
    base = wave()
    knee = JointModel("r_knee", DiscretePart(0.0, [0.0], [0.0]), RhythmicPart.empty())
    return LearnedMotion(base.joints + (knee,), omega=base.omega, duration=base.duration)


def test_the_moving_joints_are_those_with_goal_changes_or_oscillators():
    # r_elbow goes from 0 to 30 at the start; the knee holds 0 all along
    assert _with_still_legs().moving_joint_names() == ("r_shoulder_roll", "r_elbow")


def test_a_scalar_offset_on_the_command_line_leaves_still_joints_alone():
    vec = offset_vector(offset_spec("20"), _with_still_legs(), PROFILE)
    names = PROFILE.joint_names
    assert vec[names.index("r_shoulder_roll")] == vec[names.index("r_elbow")] == 20.0
    assert np.count_nonzero(vec) == 2


def test_named_offsets_and_a_bad_name():
    spec = offset_spec("r_elbow=-10, r_knee=5")
    assert spec == {"r_elbow": -10.0, "r_knee": 5.0}
    vec = offset_vector(spec, _with_still_legs(), PROFILE)
    assert vec[PROFILE.joint_names.index("r_knee")] == 5.0 and vec[PROFILE.joint_names.index("r_elbow")] == -10.0
    with pytest.raises(UPGError, match="'r_kne' is not a joint of robot 'bioloid'"):
        offset_vector(offset_spec("r_kne=5"), _with_still_legs(), PROFILE)
    for bad in ("r_elbow=40", "r_elbow", "=3", "r_elbow=x"):
        with pytest.raises(argparse.ArgumentTypeError):
            offset_spec(bad)


@pytest.mark.parametrize("modelled_knee", [False, True])
def test_the_players_scalar_offset_leaves_still_and_unmodelled_joints_alone(modelled_knee):
    motion = _with_still_legs() if modelled_knee else wave()
    player = MotionPlayer(motion, joint_names=("r_shoulder_roll", "r_elbow", "r_knee"), rest=0.0)
    player.set_offset(15.0)
    out = np.array([player.step(0.01) for _ in range(300)])
    assert np.abs(out[:, 2]).max() < 1e-9                    # r_knee: held still, or not in the motion
    assert out[-1, 1] == pytest.approx(45.0, abs=0.5)         # r_elbow: 30 + 15


def test_a_motion_file_with_no_joints_is_refused(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    doc = json.loads(wave().to_json())
    doc["joints"] = []
    path = tmp_path / "empty.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="field 'joints' is empty"):
        LearnedMotion.from_dict(doc)
    repo = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-m", "core", "play", str(path), "--sink", "mujoco", "--seconds", "1"],
                          cwd=repo, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "empty.json" in proc.stderr and "'joints' is empty" in proc.stderr
