"""The Bioloid MJCF matches its robot profile: names, limits, actuators and sign conventions."""

from __future__ import annotations

import os
import tomllib

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from core.errors import ProfileError  # noqa: E402
from core.io.mujoco_preview import load_model, model_mismatches  # noqa: E402
from core.robot import ROBOTS_DIR, load_profile, profile_from_dict  # noqa: E402


@pytest.fixture(scope="module")
def profile():
    return load_profile("bioloid")


@pytest.fixture(scope="module")
def model(profile):
    path = profile.mjcf_path()
    assert path is not None and path.exists(), "the bioloid profile must name an existing MJCF file"
    return mujoco.MjModel.from_xml_path(str(path))


def test_joint_names_limits_and_actuators_match_the_profile(profile, model):
    # Read straight from both files, independent of the library's own check.
    joints = [model.joint(i).name for i in range(model.njnt)]
    assert sorted(joints) == sorted(profile.joint_names)
    assert model.nu == len(profile.joints)
    for spec in profile.joints:
        j = model.joint(spec.name)
        assert j.type[0] == mujoco.mjtJoint.mjJNT_HINGE
        assert model.jnt_limited[j.id]
        np.testing.assert_allclose(np.degrees(model.jnt_range[j.id]), [spec.min_deg, spec.max_deg], atol=1e-4,
                                   err_msg=f"joint {spec.name} range")
        a = model.actuator(spec.name)
        assert model.actuator_trnid[a.id, 0] == j.id, f"actuator {spec.name} drives another joint"
        assert model.actuator_ctrllimited[a.id]
        np.testing.assert_allclose(model.actuator_ctrlrange[a.id], np.radians([spec.min_deg, spec.max_deg]),
                                   atol=1e-6, err_msg=f"actuator {spec.name} ctrlrange")
        # Position servo: force = kp * (ctrl - q) - kv * qdot, limited to the AX-12A's stall torque.
        kp = model.actuator_gainprm[a.id, 0]
        assert kp > 5 and np.isclose(model.actuator_biasprm[a.id, 1], -kp)
        assert model.actuator_forcelimited[a.id] and model.actuator_forcerange[a.id, 1] <= 1.6


def test_library_check_agrees_and_catches_an_edited_limit(profile, model, tmp_path):
    assert model_mismatches(model, profile) == []
    data = tomllib.loads((ROBOTS_DIR / "bioloid.toml").read_text())
    data["joints"][4]["max_deg"] = 120.0   # r_elbow: 130 in the MJCF
    data["joints"][0]["name"] = "r_arm_pitch"
    data["retarget"]["arms"][0]["joints"][0] = "r_arm_pitch"   # the profile stays consistent in itself
    edited = profile_from_dict(data, str(ROBOTS_DIR / "bioloid.toml"))
    problems = model_mismatches(model, edited)
    assert any("r_elbow" in p and "range" in p for p in problems)
    assert any("r_arm_pitch" in p for p in problems)
    assert any("'r_shoulder_pitch' is not in the profile" in p for p in problems)
    with pytest.raises(ProfileError, match="does not match robot profile"):
        load_model(edited)


def test_rest_pose_stands_on_the_floor_about_40_cm_tall(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lo, hi = np.inf, -np.inf
    for g in range(model.ngeom):
        if model.geom(g).name == "floor":
            continue
        # Bounding-sphere extent is enough here: boxes and capsules are small.
        z, r = data.geom_xpos[g, 2], model.geom_rbound[g]
        lo, hi = min(lo, z - r), max(hi, z + r)
    sole = model.geom("r_sole").id
    sole_bottom = data.geom_xpos[sole, 2] - model.geom_size[sole, 2]
    assert 0.0 < sole_bottom < 0.005, "feet just above the floor"
    assert 0.36 < hi - sole_bottom < 0.46, f"height {hi - sole_bottom:.3f} m"
    # The torso is welded to the world: no free joint, the preview cannot fall over.
    assert all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(model.njnt))


def _positions(model, angles: dict[str, float]) -> dict[str, np.ndarray]:
    data = mujoco.MjData(model)
    for name, deg in angles.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = np.radians(deg)
    mujoco.mj_forward(model, data)
    names = ("r_hand", "l_hand", "r_sole", "l_sole", "r_knee_servo")
    return {n: data.geom_xpos[model.geom(n).id].copy() for n in names} | {
        "r_foot_x": data.xmat[model.body("r_foot").id].reshape(3, 3)[:, 0].copy(),
        "l_foot_x": data.xmat[model.body("l_foot").id].reshape(3, 3)[:, 0].copy(),
        "r_foot_y": data.xmat[model.body("r_foot").id].reshape(3, 3)[:, 1].copy(),
        "r_thigh_z": data.xmat[model.body("r_thigh").id].reshape(3, 3)[:, 2].copy(),
    }


def test_sign_conventions_follow_the_profile(model):
    # The robot faces +x, its left is +y, z is up.
    rest = _positions(model, {})
    # + shoulder pitch raises the arm forward: 90 = pointing straight ahead.
    p = _positions(model, {"r_shoulder_pitch": 90, "l_shoulder_pitch": 90})
    for hand in ("r_hand", "l_hand"):
        assert p[hand][0] - rest[hand][0] > 0.12 and abs(p[hand][2] - 0.344) < 0.02
    # + shoulder roll lifts the arm sideways away from the body, on both sides.
    p = _positions(model, {"r_shoulder_roll": 90, "l_shoulder_roll": 90})
    assert p["r_hand"][1] < rest["r_hand"][1] - 0.12 and p["l_hand"][1] > rest["l_hand"][1] + 0.12
    # + elbow flexes: with the arm hanging, the forearm comes forward.
    p = _positions(model, {"r_elbow": 90, "l_elbow": 90})
    assert p["r_hand"][0] > 0.06 and p["l_hand"][0] > 0.06
    # + hip pitch bends forward: the foot swings forward; + knee flexes it back.
    p = _positions(model, {"r_hip_pitch": 45})
    assert p["r_sole"][0] > rest["r_sole"][0] + 0.08
    p = _positions(model, {"r_knee": 60})
    assert p["r_sole"][0] < rest["r_sole"][0] - 0.05
    # Squat (a, 2a, a) keeps the feet flat; + ankle pitch lifts the toes.
    p = _positions(model, {"r_hip_pitch": 30, "r_knee": 60, "r_ankle_pitch": 30})
    np.testing.assert_allclose(p["r_foot_x"], [1, 0, 0], atol=1e-6)
    assert _positions(model, {"r_ankle_pitch": 20})["r_foot_x"][2] > 0.3
    # + hip roll swings the leg outward; + hip yaw turns the toes outward (both sides).
    p = _positions(model, {"r_hip_roll": 20, "l_hip_roll": 20})
    assert p["r_sole"][1] < rest["r_sole"][1] - 0.05 and p["l_sole"][1] > rest["l_sole"][1] + 0.05
    p = _positions(model, {"r_hip_yaw": 30, "l_hip_yaw": 30})
    assert p["r_foot_x"][1] < -0.4 and p["l_foot_x"][1] > 0.4
    # + ankle roll lifts the foot's outer edge (right foot: outer side is -y).
    assert _positions(model, {"r_ankle_roll": 20})["r_foot_y"][2] < -0.3
