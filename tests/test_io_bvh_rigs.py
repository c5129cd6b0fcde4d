"""Any common BVH rig loads with no flags: name matching, joint maps, helpful errors, Z-up files.

Fixtures: tests/data/rigs/*.bvh (headers written from each tool's naming convention, see the
README there), the real Bandai Namco files (suffix names ``UpperArm_L``) and copies of a real
MSR clip renamed into every rig's hierarchy.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.capture.pipeline import clip_to_angles
from core.errors import InputFormatError
from core.io.bvh import BvhData, BvhJoint, read_bvh, read_bvh_data, write_bvh
from core.io.formats import load_skeleton
from core.joint_sets import KINECT_V1
from core.joint_roles import JointRoleError, load_joint_map, require_roles
from core.rig_names import read_name
from core.skeleton import SkeletonClip

RIGS = Path(__file__).resolve().parent / "data" / "rigs"
BANDAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "bandai_waves"
ARM_ROLES = ("shoulder", "elbow", "wrist")


def _roles(left: tuple[str, str, str, str], right: tuple[str, str, str, str], torso: tuple[str, str, str, str]):
    """Expected roles: (shoulder, elbow, wrist, hip) per side and (hip_center, spine, neck, head)."""
    out = dict(zip(("hip_center", "spine", "neck", "head"), torso))
    for side, names in (("left", left), ("right", right)):
        out.update({f"{side}_{r}": n for r, n in zip(ARM_ROLES + ("hip",), names)})
    return out


def _sided(fmt: str, parts=("{}UpperArm", "{}LowerArm", "{}Hand", "{}UpperLeg"), sides=("Left", "Right")):
    return tuple(tuple(p.format(s) for p in parts) for s in sides)


EXPECTED: dict[str, dict[str, str]] = {
    "unity_humanoid": _roles(*_sided("{}"), ("Hips", "Spine", "Neck", "Head")),
    "blender_rigify_zup": _roles(*_sided("", ("DEF-upper_arm.{}", "DEF-forearm.{}", "DEF-hand.{}", "DEF-thigh.{}"),
                                         ("L", "R")),
                                 ("DEF-spine", "DEF-spine.001", "DEF-spine.004", "DEF-spine.006")),
    "blender_metarig": _roles(*_sided("", ("upper_arm.{}", "forearm.{}", "hand.{}", "thigh.{}"), ("L", "R")),
                              ("spine", "spine.001", "spine.004", "spine.006")),
    "mixamo": _roles(*_sided("", ("mixamorig:{}Arm", "mixamorig:{}ForeArm", "mixamorig:{}Hand",
                                  "mixamorig:{}UpLeg")),
                     ("mixamorig:Hips", "mixamorig:Spine", "mixamorig:Neck", "mixamorig:Head")),
    "cmu_asf": _roles(*_sided("", ("{}humerus", "{}radius", "{}wrist", "{}femur"), ("l", "r")),
                      ("root", "lowerback", "lowerneck", "head")),
    "3dsmax_biped": _roles(*_sided("", ("Bip01 {} UpperArm", "Bip01 {} Forearm", "Bip01 {} Hand", "Bip01 {} Thigh"),
                                   ("L", "R")),
                           ("Bip01 Pelvis", "Bip01 Spine", "Bip01 Neck", "Bip01 Head")),
    "vrm_vroid": _roles(*_sided("", ("J_Bip_{}_UpperArm", "J_Bip_{}_LowerArm", "J_Bip_{}_Hand", "J_Bip_{}_UpperLeg"),
                                ("L", "R")),
                        ("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_Neck", "J_Bip_C_Head")),
    "vrm_humanoid": _roles(*_sided("", ("{}UpperArm", "{}LowerArm", "{}Hand", "{}UpperLeg"), ("left", "right")),
                           ("hips", "spine", "neck", "head")),
    "motionbuilder": _roles(*_sided("", ("Character1_{}Arm", "Character1_{}ForeArm", "Character1_{}Hand",
                                         "Character1_{}UpLeg")),
                            ("Character1_Hips", "Character1_Spine", "Character1_Neck", "Character1_Head")),
    "unreal_mannequin": _roles(*_sided("", ("upperarm_{}", "lowerarm_{}", "hand_{}", "thigh_{}"), ("l", "r")),
                               ("pelvis", "spine_01", "neck_01", "head")),
    "daz_genesis3": _roles(*_sided("", ("{}ShldrBend", "{}ForearmBend", "{}Hand", "{}ThighBend"), ("l", "r")),
                           ("pelvis", "abdomenLower", "neckLower", "head")),
}


@pytest.mark.parametrize("rig", sorted(EXPECTED))
def test_each_rig_header_maps_every_role_with_no_flags(rig: str) -> None:
    clip = read_bvh(RIGS / f"{rig}.bvh")
    assert dict(clip.joint_set.canonical) == EXPECTED[rig]
    require_roles(clip.joint_set)
    assert clip.meta["up"] == ("z" if rig.endswith("_zup") else "y")
    # Turned +y up and sized as a person whatever the file's unit: hips about 0.95 m up, the head above them.
    idx = clip.joint_set.canonical_indices()
    pos = clip.positions[0]
    assert 0.8 < pos[idx["hip_center"], 1] - pos[:, 1].min() < 1.1
    assert pos[idx["head"], 1] > pos[idx["neck"], 1] > pos[idx["hip_center"], 1]
    assert pos[idx["left_wrist"], 0] > pos[idx["right_wrist"], 0]  # the person's left stays on their left


#: Side spellings of the issue: suffixes and prefixes, separated or glued.
SPELLINGS = {
    "_L": "{part}_{S}", ".L": "{part}.{S}", "_l": "{part}_{s}", "L_": "{S}_{part}", "Left": "{Side}{part}",
    "left_": "{side}_{lower}", "l": "{s}{part}", "left (suffix)": "{part}{Side}", "L (spaced)": "{S} {part}",
}


def _respell(names: list[str], style: str) -> list[str]:
    out = []
    for n in names:
        for side in ("Left", "Right"):
            if n.startswith(side):
                part = n[len(side):]
                lower = "".join("_" + c.lower() if c.isupper() else c for c in part).lstrip("_")
                n = SPELLINGS[style].format(part=part, S=side[0], s=side[0].lower(), Side=side, side=side.lower(),
                                            lower=lower)
                break
        out.append(n)
    return out


@pytest.mark.parametrize("style", sorted(SPELLINGS))
def test_every_side_spelling_gives_the_same_roles(tmp_path: Path, style: str) -> None:
    data = read_bvh_data(RIGS / "unity_humanoid.bvh")
    names = _respell([j.name for j in data.joints], style)
    for joint, name in zip(data.joints, names):
        joint.name = name
    write_bvh(data, tmp_path / "respelled.bvh")
    clip = read_bvh(tmp_path / "respelled.bvh")
    base = read_bvh(RIGS / "unity_humanoid.bvh")
    rename = dict(zip(base.joint_set.joints, clip.joint_set.joints))
    assert dict(clip.joint_set.canonical) == {r: rename[j] for r, j in base.joint_set.canonical.items()}


@pytest.mark.parametrize("name, side, part, helper", [
    ("UpperArm_L", "left", "upperarm", False), ("upper_arm.R", "right", "upperarm", False),
    ("DEF-forearm.L.001", "left", "forearm", False), ("mixamorig:LeftForeArm", "left", "forearm", False),
    ("Bip01 R Forearm", "right", "forearm", False), ("J_Bip_L_LowerArm", "left", "lowerarm", False),
    ("lhumerus", "left", "humerus", False), ("rfemur", "right", "femur", False), ("lShldrBend", "left", "shldrbend", False),
    ("Character1_LeftArmRoll", "left", "arm", True), ("upperarm_twist_01_l", "left", "upperarm", True),
    ("HeadTop_End", None, "head", True), ("Neck1", None, "neck", False), ("lowerback", None, "lowerback", False),
    ("ShoulderLeft", "left", "shoulder", False), ("UPPERARM_R", "right", "upperarm", False),
    ("leftarm", "left", "arm", False), ("radius", None, "radius", False),
])
def test_names_read_as_side_and_body_part(name: str, side: str | None, part: str, helper: bool) -> None:
    r = read_name(name)
    assert (r.side, r.part, r.helper) == (side, part, helper)


# --- the real Bandai Namco files ----------------------------------------------------------

@pytest.mark.needs_data
def test_every_bandai_file_loads_with_no_flags() -> None:
    files = sorted(BANDAI.glob("*.bvh"))
    if not files:
        pytest.skip(f"Bandai Namco waves not found at {BANDAI} (needs the project's ../shared/data)")
    assert len(files) == 91
    for path in files:
        clip = load_skeleton(path)
        require_roles(clip.joint_set, path)
        roles = clip.joint_set.canonical
        assert (roles["left_shoulder"], roles["left_elbow"], roles["left_wrist"]) == ("UpperArm_L", "LowerArm_L", "Hand_L")
        assert (roles["right_shoulder"], roles["hip_center"], roles["neck"]) == ("UpperArm_R", "Hips", "Neck")
        assert clip.meta["units"] == "cm" and clip.meta["up"] == "y"
        # The labels are the performer's own: in a left-hand wave the left hand travels most.
        travel = {s: np.ptp(clip.positions[:, clip.joint_set.index(f"Hand_{s}")], axis=0).sum() for s in "LR"}
        if "wave-left-hand" in path.name:
            assert travel["L"] > travel["R"]
        elif "wave-right-hand" in path.name:
            assert travel["R"] > travel["L"]


# --- a real MSR clip renamed into every rig -------------------------------------------------

#: The MSR joint whose track each role joint carries in the renamed copies.
_MSR_OF_ROLE = {role: joint for role, joint in KINECT_V1.canonical.items()}


def renamed_copy(msr: SkeletonClip, header: Path, roles: dict[str, str], out: Path, z_up: bool) -> None:
    """Write ``msr`` as a BVH with ``header``'s names and hierarchy.

    Role joints carry the MSR joints' tracks; every other joint rides rigidly on its parent
    at its rest offset. All joints get position channels (as in the Bandai files), so the
    BVH reproduces the positions exactly; units are the header's (its rest pose's size).
    """
    data = read_bvh_data(header)
    probe = read_bvh(header)
    per_metre = 1.0 / probe.meta["scale"]
    rest_turned = probe.positions[0] * per_metre  # file units, +y up
    by_joint = {joint: _MSR_OF_ROLE[role] for role, joint in roles.items()}
    n = msr.n_frames
    world = np.zeros((n, len(data.joints), 3))
    for k, joint in enumerate(data.joints):
        if joint.name in by_joint:
            world[:, k] = msr.positions[:, KINECT_V1.index(by_joint[joint.name])] * per_metre
        elif joint.parent >= 0:
            world[:, k] = world[:, joint.parent] + rest_turned[k] - rest_turned[joint.parent]
        else:
            world[:, k] = msr.positions[:, KINECT_V1.index("hip_center")] * per_metre
    if z_up:
        world = np.stack([world[..., 0], -world[..., 2], world[..., 1]], axis=-1)
    channels = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    joints, columns = [], []
    for k, joint in enumerate(data.joints):
        local = world[:, k] - (world[:, joint.parent] if joint.parent >= 0 else 0.0)
        joints.append(BvhJoint(joint.name, joint.parent, local[0].copy(), () if joint.end_site else channels,
                               joint.end_site))
        if not joint.end_site:
            columns.append(np.concatenate([local, np.zeros((n, 3))], axis=1))
    write_bvh(BvhData(joints=joints, frame_time=float(np.median(np.diff(msr.times))),
                      motion=np.concatenate(columns, axis=1)), out)


@pytest.fixture(scope="module")
def msr_wave(msr_dir: Path) -> SkeletonClip:
    return load_skeleton(msr_dir / "a01_s01_e01_skeleton3D.txt")


@pytest.mark.needs_data
@pytest.mark.parametrize("rig", sorted(EXPECTED))
def test_a_renamed_msr_clip_loads_with_no_flags_and_gives_the_msr_angles(tmp_path: Path, msr_wave, rig: str) -> None:
    z_up = rig.endswith("_zup")
    path = tmp_path / f"{rig}.bvh"
    renamed_copy(msr_wave, RIGS / f"{rig}.bvh", EXPECTED[rig], path, z_up)
    clip = load_skeleton(path)
    assert dict(clip.joint_set.canonical) == EXPECTED[rig]
    assert clip.meta["up"] == ("z" if z_up else "y") and clip.meta["scale"] == pytest.approx(
        read_bvh(RIGS / f"{rig}.bvh").meta["scale"])
    np.testing.assert_allclose(clip.positions[:, clip.joint_set.index(EXPECTED[rig]["left_elbow"])],
                               msr_wave.positions[:, KINECT_V1.index("left_elbow")], atol=1e-6)
    _same_arm_angles(clip, msr_wave)


def _same_arm_angles(clip: SkeletonClip, msr: SkeletonClip) -> None:
    """Every angle but head yaw (the BVH copy has orientations, the MSR clip none) is the MSR clip's."""
    ours, theirs = clip_to_angles(clip), clip_to_angles(msr)
    keep = [k for k, name in enumerate(theirs.joints) if name != "head_yaw"]
    assert np.array_equal(ours.valid[:, keep], theirs.valid[:, keep])
    np.testing.assert_allclose(ours.angles[:, keep], theirs.angles[:, keep], atol=1e-4, equal_nan=True)


@pytest.mark.needs_data
@pytest.mark.parametrize("style", ["_L", ".L", "L_", "left_", "l"])
def test_a_renamed_msr_clip_loads_in_every_side_spelling(tmp_path: Path, msr_wave, style: str) -> None:
    data = read_bvh_data(RIGS / "unity_humanoid.bvh")
    for joint, name in zip(data.joints, _respell([j.name for j in data.joints], style)):
        joint.name = name
    header = tmp_path / "header.bvh"
    write_bvh(data, header)
    rename = dict(zip((j.name for j in read_bvh_data(RIGS / "unity_humanoid.bvh").joints), (j.name for j in data.joints)))
    roles = {r: rename[j] for r, j in EXPECTED["unity_humanoid"].items()}
    renamed_copy(msr_wave, header, roles, tmp_path / "copy.bvh", z_up=False)
    clip = load_skeleton(tmp_path / "copy.bvh")
    assert dict(clip.joint_set.canonical) == roles
    _same_arm_angles(clip, msr_wave)


# --- Z up -------------------------------------------------------------------------------------

def test_z_up_file_is_turned_and_written_back_in_its_own_frame(tmp_path: Path) -> None:
    src = RIGS / "blender_rigify_zup.bvh"
    clip = read_bvh(src)
    forced = read_bvh(src, up="z")
    np.testing.assert_allclose(forced.positions, clip.positions)
    kept = read_bvh(src, up="y")  # as the file says: the head is up the z axis
    idx = kept.joint_set.canonical_indices()
    assert kept.positions[0, idx["head"], 2] - kept.positions[0, idx["hip_center"], 2] > 0.5
    write_bvh(clip, tmp_path / "back.bvh")
    back = read_bvh_data(tmp_path / "back.bvh")
    np.testing.assert_allclose([j.offset for j in back.joints], [j.offset for j in read_bvh_data(src).joints],
                               atol=1e-5)
    again = read_bvh(tmp_path / "back.bvh")
    assert again.meta["up"] == "z"
    np.testing.assert_allclose(again.positions, clip.positions, atol=1e-6)
    with pytest.raises(ValueError, match="up must be one of"):
        read_bvh(src, up="x")


# --- rigs that do not match: the error, and --joint-map --------------------------------------

#: An MMD-style rig (Japanese names) that no matcher reads: it needs a joint map.
MMD_NAMES = {"センター": "hip_center", "上半身": "spine", "首": "neck", "頭": "head",
             "左腕": "left_shoulder", "左ひじ": "left_elbow", "左手首": "left_wrist",
             "右腕": "right_shoulder", "右ひじ": "right_elbow", "右手首": "right_wrist"}


def _mmd_file(tmp_path: Path) -> Path:
    data = read_bvh_data(RIGS / "unity_humanoid.bvh")
    unity = EXPECTED["unity_humanoid"]
    for joint in data.joints:
        role = next((r for r, j in unity.items() if j == joint.name), None)
        mmd = next((m for m, r in MMD_NAMES.items() if r == role), None)
        if mmd is not None:
            joint.name = mmd
    path = tmp_path / "mmd.bvh"
    write_bvh(data, path)
    return path


def test_unmatched_rig_error_lists_joints_and_nearest_candidates(tmp_path: Path) -> None:
    data = read_bvh_data(RIGS / "unity_humanoid.bvh")
    renames = {"LeftUpperArm": "Arm_Lft_Up", "LeftLowerArm": "ElbowJnt_Lft", "RightHand": "Hnd_Rt"}
    for joint in data.joints:
        joint.name = renames.get(joint.name, joint.name)
    write_bvh(data, tmp_path / "odd.bvh")
    clip = read_bvh(tmp_path / "odd.bvh")
    with pytest.raises(JointRoleError) as err:
        require_roles(clip.joint_set, tmp_path / "odd.bvh")
    text = str(err.value)
    assert "odd.bvh" in text and "left_shoulder" in text and "right_wrist" in text
    assert "joints found: Hips, Spine" in text and "Arm_Lft_Up" in text
    line = {ln.split(":")[0].strip(): ln for ln in text.splitlines()}
    assert set(line) >= {"left_shoulder", "right_wrist"} and "left_elbow" not in line
    assert clip.joint_set.canonical["left_elbow"] == "ElbowJnt_Lft"  # "elbow" is readable, the rest is noise
    # The clavicle "LeftShoulder" is not taken for the shoulder: an unreadable joint sits between it and the elbow.
    assert "'Arm_Lft_Up'" in line["left_shoulder"] and "'Hnd_Rt'" in line["right_wrist"]
    assert "--joint-map" in text
    with pytest.raises(ValueError, match="does not map"):  # the angle layer says the same
        clip_to_angles(clip)


def test_joint_map_settles_any_rig(tmp_path: Path) -> None:
    path = _mmd_file(tmp_path)
    with pytest.raises(JointRoleError, match="joints found: .*左腕"):
        require_roles(read_bvh(path).joint_set, path)
    jm = tmp_path / "mmd.toml"
    jm.write_text("# MMD names\n" + "".join(f'{role} = "{name}"\n' for name, role in MMD_NAMES.items()),
                  encoding="utf-8")
    joint_map = load_joint_map(jm)
    clip = read_bvh(path, joint_map=joint_map)
    require_roles(clip.joint_set)
    assert clip.joint_set.canonical["left_elbow"] == "左ひじ"
    assert math.isclose(clip.meta["scale"], 0.01)
    # A partial map overrides only its roles: the rest is still matched by name.
    unity = read_bvh(RIGS / "unity_humanoid.bvh", joint_map={"neck": "UpperChest"})
    assert unity.joint_set.canonical["neck"] == "UpperChest"
    assert unity.joint_set.canonical["left_elbow"] == "LeftLowerArm"


@pytest.mark.parametrize("text, message", [
    ('left_knee = "Knee"\n', "unknown role 'left_knee'"),
    ("left_elbow = 3\n", "left_elbow must be a joint name"),
    ("left_elbow = \n", "not valid TOML"),
])
def test_bad_joint_maps_are_named(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(InputFormatError, match=message) as err:
        load_joint_map(path)
    assert "map.toml" in str(err.value)
    with pytest.raises(InputFormatError, match="joint map not found"):
        load_joint_map(tmp_path / "missing.toml")


def test_joint_map_naming_a_missing_joint_lists_close_names() -> None:
    with pytest.raises(InputFormatError, match="'LeftLowArm' is not a joint.*'LeftLowerArm'"):
        read_bvh(RIGS / "unity_humanoid.bvh", joint_map={"left_elbow": "LeftLowArm"})
