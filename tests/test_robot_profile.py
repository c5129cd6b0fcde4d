"""Robot profiles: validation with clear errors, servo units, retargeting."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from core.errors import ProfileError
from core.robot import ROBOTS_DIR, load_profile, profile_from_dict
from core.trajectory import HUMAN_ANGLES, JointTrajectory

BIOLOID = ROBOTS_DIR / "bioloid.toml"


def _data() -> dict:
    return tomllib.loads(BIOLOID.read_text())


def test_bioloid_profile_loads_with_18_ax12_servos():
    p = load_profile("bioloid")
    assert p.protocol == 1.0 and p.baudrate == 1_000_000
    assert p.servo_ids == tuple(range(1, 19))
    assert p.servo_model.resolution == 1024 and p.servo_model.center == 512
    assert {j.source for j in p.joints if j.source} == {
        "left_shoulder_pitch", "left_shoulder_roll", "left_elbow",
        "right_shoulder_pitch", "right_shoulder_roll", "right_elbow"}
    assert np.all(p.min_deg <= p.rest_deg) and np.all(p.rest_deg <= p.max_deg)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["joints"][2].update(servo_id=1), "servo_id 1 is used by another joint"),
    (lambda d: d["joints"][0].update(direction=2), "'direction' must be 1 or -1"),
    (lambda d: d["joints"][0].update(min_deg=200.0), "min_deg"),
    (lambda d: d["joints"][4].update(max_deg=200.0), "outside the servo's range"),
    (lambda d: d["joints"][0].update(source="left_knee"), "is not a human angle"),
    (lambda d: d["joints"][0].update(max_speed_dps=5000.0), "max_speed_dps"),
    (lambda d: d["joints"][0].update(min_deg="low"), "'min_deg' must be float"),
    (lambda d: d["joints"][0].pop("servo_id"), "missing field 'servo_id'"),
    (lambda d: d["joints"][0].update(colour="red"), "unknown field(s) colour"),
    (lambda d: d["robot"].update(protocol=3.0), "'protocol' must be 1.0 or 2.0"),
    (lambda d: d["robot"].update(retarget_mode="sideways"), "retarget_mode"),
    (lambda d: d["robot"].update(servo_model="MX-28"), "servo model 'MX-28'"),
])
def test_invalid_fields_are_named(edit, message):
    data = _data()
    edit(data)
    with pytest.raises(ProfileError) as err:
        profile_from_dict(data, "my_robot.toml")
    assert "my_robot.toml" in str(err.value) and message in str(err.value)


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(ProfileError, match="unknown robot 'nao'.*bioloid"):
        load_profile("nao")
    bad = tmp_path / "broken.toml"
    bad.write_text("[robot\nname = 1")
    with pytest.raises(ProfileError, match="broken.toml: not valid TOML"):
        load_profile(bad)
    with pytest.raises(ProfileError, match="cannot read"):
        load_profile(tmp_path / "missing.toml")


def test_degrees_and_servo_positions_round_trip_with_direction_and_offset():
    p = load_profile("bioloid")
    rest = p.degrees_to_positions(p.rest_deg)
    # Rest pose = centre plus each joint's zero offset, signed by its direction.
    expected = [512 + d * round(z * 1023 / 300) for d, z in ((j.direction, j.zero_offset_deg) for j in p.joints)]
    assert rest.tolist() == expected
    angles = np.random.default_rng(0).uniform(p.min_deg, p.max_deg, size=(50, len(p.joints)))
    back = p.positions_to_degrees(p.degrees_to_positions(angles))
    assert np.max(np.abs(back - angles)) <= 300 / 1023 / 2 + 1e-9   # half a servo step
    i = p.joint_names.index("l_shoulder_pitch")   # direction -1: + angle = lower position
    pos = p.degrees_to_positions(np.where(np.arange(len(p.joints)) == i, 30.0, p.rest_deg))
    assert pos[i] < 512


def _human(values: dict[str, np.ndarray], n: int = 5) -> JointTrajectory:
    angles = np.full((n, len(HUMAN_ANGLES)), np.nan)
    for k, name in enumerate(HUMAN_ANGLES):
        if name in values:
            angles[:, k] = values[name]
    return JointTrajectory(times=np.arange(n) / 10, angles=angles, joints=HUMAN_ANGLES)


def test_retarget_direct_and_mirror_clip_to_limits_and_hold_undriven_joints():
    p = load_profile("bioloid")
    h = _human({"right_shoulder_pitch": np.array([0, 45, 90, 170, np.nan]), "left_elbow": 30.0})
    r = p.retarget(h)
    assert r.joints == p.joint_names
    np.testing.assert_allclose(r.column("r_shoulder_pitch")[:4], [0, 45, 90, 150])   # 170 clipped to the limit
    assert not r.valid[4, p.joint_names.index("r_shoulder_pitch")]                    # lost sample is marked
    np.testing.assert_allclose(r.column("l_elbow"), 30.0)
    assert r.valid[:, p.joint_names.index("r_knee")].all()                            # undriven: rest, valid
    np.testing.assert_allclose(r.column("r_knee"), 0.0)
    from dataclasses import replace

    mirrored = replace(p, retarget_mode="mirror").retarget(h)
    np.testing.assert_allclose(mirrored.column("l_shoulder_pitch")[:4], [0, 45, 90, 150])
    np.testing.assert_allclose(mirrored.column("r_elbow"), 30.0)
    live = p.retarget_frame({"right_shoulder_pitch": 200.0, "right_elbow": float("nan")})
    assert live[p.joint_names.index("r_shoulder_pitch")] == 150.0
    assert np.isnan(live[p.joint_names.index("r_elbow")])
