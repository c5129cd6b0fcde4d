"""Named joint sets of the trackers we read, and the joint set of any BVH rig (by name matching).

Sidedness: the MSR Action3D (Kinect v1) labels are anatomical (the person's own
left/right) in a right-handed camera frame (+y up, +z away from the sensor, so
+x is the *sensor's* left). Checked on the data: in the one-arm actions (a01,
a02, a04, a05), which MSR subjects perform with the right arm, the joint
labelled right hand is the one that moves, and cross(left - right, up) points
toward the sensor (the person's forward). See tests/test_joint_sets.py.
"""

from __future__ import annotations

from typing import Mapping, Sequence

from core.joint_roles import apply_joint_map
from core.rig_names import match_roles
from core.skeleton import JointSet

#: Kinect v1 / OpenNI 20-joint skeleton in MSR Action3D row order.
KINECT_V1 = JointSet(
    name="kinect_v1",
    joints=(
        "left_shoulder", "right_shoulder", "neck", "spine", "left_hip", "right_hip",
        "hip_center", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
        "left_hand", "right_hand", "left_knee", "right_knee", "left_ankle",
        "right_ankle", "left_foot", "right_foot", "head",
    ),
    canonical={
        "head": "head", "neck": "neck", "spine": "spine", "hip_center": "hip_center",
        "left_shoulder": "left_shoulder", "left_elbow": "left_elbow", "left_wrist": "left_wrist",
        "right_shoulder": "right_shoulder", "right_elbow": "right_elbow", "right_wrist": "right_wrist",
        "left_hip": "left_hip", "right_hip": "right_hip",
    },
    parents=(2, 2, 3, 6, 6, 6, -1, 0, 1, 7, 8, 9, 10, 4, 5, 13, 14, 15, 16, 2),
)

#: Kinect v2 25-joint skeleton in the SDK's JointType order.
KINECT_V2 = JointSet(
    name="kinect_v2",
    joints=(
        "SpineBase", "SpineMid", "Neck", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft",
        "HandLeft", "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HipLeft",
        "KneeLeft", "AnkleLeft", "FootLeft", "HipRight", "KneeRight", "AnkleRight",
        "FootRight", "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
    ),
    canonical={
        "head": "Head", "neck": "SpineShoulder", "spine": "SpineMid", "hip_center": "SpineBase",
        "left_shoulder": "ShoulderLeft", "left_elbow": "ElbowLeft", "left_wrist": "WristLeft",
        "right_shoulder": "ShoulderRight", "right_elbow": "ElbowRight", "right_wrist": "WristRight",
        "left_hip": "HipLeft", "right_hip": "HipRight",
    },
    parents=(-1, 0, 20, 2, 20, 4, 5, 6, 20, 8, 9, 10, 0, 12, 13, 14, 0, 16, 17, 18, 1, 7, 7, 11, 11),
)

#: OpenNI/NiTE 15-joint skeleton as OSCeleton names it.
OPENNI = JointSet(
    name="openni",
    joints=(
        "head", "neck", "torso", "l_shoulder", "l_elbow", "l_hand", "r_shoulder", "r_elbow",
        "r_hand", "l_hip", "l_knee", "l_foot", "r_hip", "r_knee", "r_foot",
    ),
    canonical={
        "head": "head", "neck": "neck", "spine": "torso",
        "left_shoulder": "l_shoulder", "left_elbow": "l_elbow", "left_wrist": "l_hand",
        "right_shoulder": "r_shoulder", "right_elbow": "r_elbow", "right_wrist": "r_hand",
        "left_hip": "l_hip", "right_hip": "r_hip",
    },
    parents=(1, 2, -1, 1, 3, 4, 1, 6, 7, 2, 9, 10, 2, 12, 13),
)

JOINT_SETS: dict[str, JointSet] = {js.name: js for js in (KINECT_V1, KINECT_V2, OPENNI)}

def bvh_joint_set(names: Sequence[str], parents: Sequence[int], name: str = "bvh",
                  joint_map: Mapping[str, str] | None = None, source: str | None = None) -> JointSet:
    """Build a joint set for an arbitrary rig (BVH hierarchy, custom CSV) by matching joint names.

    Shoulder/elbow/wrist roles go to the joints whose *positions* are at those
    anatomical points: in CMU files the "LeftArm" joint sits at the shoulder,
    "LeftForeArm" at the elbow and "LeftHand" at the wrist. Every common rig's
    naming is understood (Unity humanoid with or without side suffixes,
    Blender/Rigify, Mixamo, CMU, 3ds Max biped, VRM, MotionBuilder, Unreal,
    Daz): see :mod:`core.rig_names`.

    Parameters
    ----------
    names : sequence of str, length n_joints
        Joint names in storage order.
    parents : sequence of int, length n_joints
        Parent index per joint (-1 for the root); may be empty.
    name : str
        Name of the resulting joint set.
    joint_map : mapping of str to str, optional
        Role -> joint name, overriding the matched roles
        (:func:`core.rig_names.load_joint_map` reads one from TOML).
    source : str, optional
        File named in the error of a joint map that names a missing joint.

    Returns
    -------
    JointSet
        Roles that could not be matched are left out; callers check
        :meth:`JointSet.missing_required` or :func:`core.rig_names.require_roles`.
    """
    canonical = match_roles(names, parents)
    if joint_map:
        canonical = apply_joint_map(canonical, joint_map, names, source)
    return JointSet(name=name, joints=tuple(names), canonical=canonical, parents=tuple(parents))
