"""``play`` says so when a motion was learned for another robot whose joint names match.

Found with a user's own robot (24 Dec): a motion of a puppet whose elbow flexes negative played on
the Bioloid with no word; its elbow's -115 degrees were clipped to the Bioloid's 0.
"""

from __future__ import annotations

import json

from core.cli.play import load_motion
from tests.test_motion_limits import wave


def test_a_motion_of_another_robot_plays_with_a_warning(tmp_path, bioloid, capsys):
    data = wave()
    data["meta"] = {"robot_profile": "puppet"}
    path = tmp_path / "wave.json"
    path.write_text(json.dumps(data))
    assert load_motion(str(path), bioloid).joint_names == ("r_shoulder_pitch", "r_elbow")
    err = capsys.readouterr().err
    assert "was learned for robot 'puppet' and plays on 'bioloid'" in err and "--robot puppet" in err


def test_a_motion_of_this_robot_plays_without_one(tmp_path, bioloid, capsys):
    data = wave()
    data["meta"] = {"robot_profile": "bioloid"}
    path = tmp_path / "wave.json"
    path.write_text(json.dumps(data))
    load_motion(str(path), bioloid)
    assert "warning" not in capsys.readouterr().err
