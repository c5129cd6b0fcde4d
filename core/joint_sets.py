"""Named joint sets of the trackers we read, and a BVH name matcher.

Sidedness: the MSR Action3D (Kinect v1) labels are anatomical (the person's own
left/right) in a right-handed camera frame (+y up, +z away from the sensor, so
+x is the *sensor's* left). Checked on the data: in the one-arm actions (a01,
a02, a04, a05), which MSR subjects perform with the right arm, the joint
labelled right hand is the one that moves, and cross(left - right, up) points
toward the sensor (the person's forward). See tests/test_joint_sets.py.
"""

from __future__ import annotations

import re
from typing import Sequence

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

# Patterns tried in order for each canonical role when naming BVH joints. They
# cover CMU/Motionbuilder ("LeftArm", "LeftForeArm", "LeftHand"), 3ds Max biped
# ("Bip01 L UpperArm"), Mixamo ("mixamorig:LeftArm") and generic names
# ("l_shoulder", "LeftShoulder", "lelbow").
_SIDE = {"left": r"(?:left|l[_\s.:-]|^l(?=[A-Z_])|lft)", "right": r"(?:right|r[_\s.:-]|^r(?=[A-Z_])|rgt)"}
_BVH_ROLE_PATTERNS: dict[str, tuple[str, ...]] = {
    "head": (r"^head$", r"head(?!.*(end|top))"),
    "neck": (r"^neck$", r"neck", r"spine_?shoulder", r"upperchest", r"^chest$"),
    "spine": (r"^spine1?$", r"spine_?mid", r"^chest$", r"spine"),
    "hip_center": (r"^hips?$", r"^root$", r"pelvis", r"spine_?base", r"hip_?cent"),
    "shoulder": (r"^{s}(?:upper)?arm$", r"{s}.*upper_?arm", r"{s}.*(?<!fore)arm$", r"{s}.*humerus", r"{s}.*shoulder"),
    "elbow": (r"{s}.*fore_?arm", r"{s}.*lower_?arm", r"{s}.*elbow", r"{s}.*radius"),
    "wrist": (r"{s}.*hand$", r"{s}.*wrist", r"{s}.*hand"),
    "hip": (r"{s}.*up_?leg", r"{s}.*thigh", r"{s}.*femur", r"{s}.*hip"),
}


def _normalise(name: str) -> str:
    name = name.split(":")[-1]  # drop Mixamo-style namespaces
    return name.strip()


def _match(names: Sequence[str], patterns: Sequence[str], side: str | None, used: set[str]) -> str | None:
    for pattern in patterns:
        if side is not None:
            pattern = pattern.replace("{s}", _SIDE[side])
        rx = re.compile(pattern, re.IGNORECASE)
        for original in names:
            if original in used:
                continue
            n = _normalise(original)
            # Split CamelCase so "LeftArm" matches "left.*arm"; keep the raw name too.
            spaced = re.sub(r"(?<=[a-z])(?=[A-Z])", "_", n)
            if rx.search(n) or rx.search(spaced):
                return original
    return None


def bvh_joint_set(names: Sequence[str], parents: Sequence[int], name: str = "bvh") -> JointSet:
    """Build a joint set for an arbitrary BVH hierarchy by matching joint names.

    Shoulder/elbow/wrist roles go to the joints whose *positions* are at those
    anatomical points: in CMU files the "LeftArm" joint sits at the shoulder,
    "LeftForeArm" at the elbow and "LeftHand" at the wrist.

    Parameters
    ----------
    names : sequence of str, length n_joints
        Joint names in storage order.
    parents : sequence of int, length n_joints
        Parent index per joint (-1 for the root).
    name : str
        Name of the resulting joint set.

    Returns
    -------
    JointSet
        Roles that could not be matched are left out; callers check
        :meth:`JointSet.missing_required`.
    """
    used: set[str] = set()
    canonical: dict[str, str] = {}
    order = ["hip_center", "head", "neck", "spine"]
    for role in order:
        found = _match(names, _BVH_ROLE_PATTERNS[role], None, used)
        if found is not None:
            canonical[role] = found
            used.add(found)
    for side in ("left", "right"):
        for part in ("shoulder", "elbow", "wrist", "hip"):
            found = _match(names, _BVH_ROLE_PATTERNS[part], side, used)
            if found is not None:
                canonical[f"{side}_{part}"] = found
                used.add(found)
    return JointSet(name=name, joints=tuple(names), canonical=canonical, parents=tuple(parents))
