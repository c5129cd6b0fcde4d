"""A robot profile describes its servo model in that model's own units, and names its MuJoCo model where it is.

Found with a user's own robot (24 Dec): an XM430 profile whose ``[servo_models]`` table was
copied from the Bioloid's (1024 positions, 300 degrees, centre 512) loaded, read a servo at 2048
as 440 degrees and swung the robot about 132 degrees to the rest pose when torque came on; and a
missing model was reported under resources/, not beside the profile that named it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from core.errors import ProfileError
from core.robot import load_profile

ROBOTS = Path(__file__).resolve().parent.parent / "resources" / "robots"
XM = (ROBOTS / "xm430_arm.toml").read_text(encoding="utf-8")
AX_UNITS = "resolution = 1024\nrange_deg = 300.0\ncenter = 512\nmax_speed_dps = 276.0\n"
XM_UNITS = ("resolution = 4096          # positions 0..4095\nrange_deg = 360.0\ncenter = 2048\n"
            "max_speed_dps = 276.0      # 46 rpm no-load at 12 V\n")


def _write(tmp_path: Path, text: str, name: str = "mine.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_the_built_in_profiles_are_in_their_models_units():
    assert load_profile("bioloid").servo_model.resolution == 1024
    assert load_profile("xm430_arm").servo_model.resolution == 4096


def test_a_servo_table_copied_from_another_model_is_refused_naming_the_file_and_fields(tmp_path):
    assert XM_UNITS in XM
    path = _write(tmp_path, XM.replace(XM_UNITS, AX_UNITS))
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    text = str(err.value)
    assert str(path) in text and "[servo_models.XM430-W350]" in text
    assert "resolution 1024 (the XM430-W350 has 4096 positions)" in text
    assert "range_deg 300" in text and "center 512" in text


def test_a_protocol_the_servo_model_does_not_speak_is_refused(tmp_path):
    path = _write(tmp_path, XM.replace("protocol = 2.0", "protocol = 1.0"))
    with pytest.raises(ProfileError, match=r"protocol 1 \(the XM430-W350 speaks protocol 2\)"):
        load_profile(path)


def test_a_servo_model_without_a_control_table_still_loads_for_the_preview(tmp_path):
    text = XM.replace('servo_model = "XM430-W350"', 'servo_model = "XL430-W250"') \
             .replace("[servo_models.XM430-W350]", "[servo_models.XL430-W250]")
    assert load_profile(_write(tmp_path, text)).servo_model.name == "XL430-W250"


def test_a_missing_model_is_named_beside_the_profile_and_a_copied_built_in_finds_its_own(tmp_path):
    from core.io.mujoco_model import load_model

    bioloid = (ROBOTS / "bioloid.toml").read_text(encoding="utf-8")
    copy = load_profile(_write(tmp_path, bioloid.replace('name = "bioloid"', 'name = "mine"', 1)))
    assert copy.mjcf_path().is_file()                       # mjcf/bioloid.xml, from resources/
    mine = load_profile(_write(tmp_path, bioloid.replace('name = "bioloid"', 'name = "puppet"', 1)
                               .replace('mjcf = "mjcf/bioloid.xml"', 'mjcf = "puppet.xml"'), "puppet.toml"))
    assert mine.mjcf_path() == tmp_path / "puppet.xml"
    with pytest.raises(ProfileError, match="not found") as err:
        load_model(mine)
    assert str(tmp_path / "puppet.xml") in str(err.value)
