"""The OSC skeleton dialects we understand: message -> (user, joint, xyz, confidence).

* **OSCeleton** (OpenNI): ``/joint NAME USER x y z`` (extra trailing values,
  e.g. a confidence, are allowed: a 6th number is taken as the confidence),
  ``/new_user USER``, ``/new_skel USER``, ``/lost_user USER``; joint names as in
  :data:`core.joint_sets.OPENNI` (``head``, ``l_shoulder``, ``r_hand`` ...).
* **NI mate basic**: one address per joint, ``/Left_Hand x y z`` (an
  orientation quaternion after the position is allowed and ignored); a single
  user; joint names in :data:`NIMATE`.
* **dp.kinect**: ``/skel/USER/JOINT x y z conf`` plus ``/new_user``,
  ``/calib_success``, ``/lost_user USER``; joint names in :data:`DPKINECT`.
  A confidence of 0 (not tracked) makes the joint invalid.

Coordinates must be finite numbers of at most ``MAX_ABS_COORD`` (1e6, as for
``udp://``) in magnitude; a joint message with another is a :class:`BadMessage`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.joint_sets import OPENNI
from core.skeleton import JointSet
from core.sources.udp_json import MAX_ABS_COORD   # one limit for both network sources

FORMATS: tuple[str, ...] = ("osceleton", "nimate", "dpkinect")

#: NI mate "Basic" skeleton (OpenNI's 15 joints, NI mate's names).
NIMATE = JointSet(
    name="nimate",
    joints=("Head", "Neck", "Torso", "Left_Shoulder", "Left_Elbow", "Left_Hand", "Right_Shoulder",
            "Right_Elbow", "Right_Hand", "Left_Hip", "Left_Knee", "Left_Foot", "Right_Hip", "Right_Knee",
            "Right_Foot"),
    canonical={"head": "Head", "neck": "Neck", "spine": "Torso",
               "left_shoulder": "Left_Shoulder", "left_elbow": "Left_Elbow", "left_wrist": "Left_Hand",
               "right_shoulder": "Right_Shoulder", "right_elbow": "Right_Elbow", "right_wrist": "Right_Hand",
               "left_hip": "Left_Hip", "right_hip": "Right_Hip"},
    parents=(1, 2, -1, 1, 3, 4, 1, 6, 7, 2, 9, 10, 2, 12, 13),
)

#: dp.kinect skeleton joints (Kinect v1 set, dp.kinect's names).
DPKINECT = JointSet(
    name="dpkinect",
    joints=("head", "neck", "torso", "waist", "l_shoulder", "l_elbow", "l_wrist", "l_hand", "r_shoulder",
            "r_elbow", "r_wrist", "r_hand", "l_hip", "l_knee", "l_ankle", "l_foot", "r_hip", "r_knee",
            "r_ankle", "r_foot"),
    canonical={"head": "head", "neck": "neck", "spine": "torso", "hip_center": "waist",
               "left_shoulder": "l_shoulder", "left_elbow": "l_elbow", "left_wrist": "l_wrist",
               "right_shoulder": "r_shoulder", "right_elbow": "r_elbow", "right_wrist": "r_wrist",
               "left_hip": "l_hip", "right_hip": "r_hip"},
    parents=(1, 2, 3, -1, 1, 4, 5, 6, 1, 8, 9, 10, 3, 12, 13, 14, 3, 16, 17, 18),
)

JOINT_SET_OF: dict[str, JointSet] = {"osceleton": OPENNI, "nimate": NIMATE, "dpkinect": DPKINECT}
_NIMATE_ADDRESSES = {"/" + name: name for name in NIMATE.joints}
USER_EVENTS = {"/new_user": "new", "/new_skel": "tracked", "/calib_success": "tracked", "/lost_user": "lost"}


class BadMessage(ValueError):
    """A message of a known kind with wrong arguments (the message says which)."""


@dataclass(frozen=True, slots=True)
class JointSample:
    user: int
    joint: int            # index in the format's joint set
    xyz: tuple[float, float, float]
    confidence: float


def detect_format(address: str) -> str | None:
    """The dialect an address belongs to, or None (user events fit several and decide nothing)."""
    if address == "/joint":
        return "osceleton"
    if address.startswith("/skel/"):
        return "dpkinect"
    if address in _NIMATE_ADDRESSES:
        return "nimate"
    return None


def _number(v: object, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise BadMessage(f"{what} must be a finite number, got {v!r}")
    return float(v)


def _coordinate(v: object, what: str) -> float:
    # An absurd coordinate (1e30) would pass as a valid joint; the angle maths squares it (inf).
    x = _number(v, what)
    if abs(x) > MAX_ABS_COORD:
        raise BadMessage(f"{what} must be at most {MAX_ABS_COORD:g} in magnitude, got {v!r}")
    return x


def _xyz(params: list, start: int, address: str) -> tuple[float, float, float]:
    if len(params) < start + 3:
        raise BadMessage(f"{address}: expected x y z, got {len(params) - start} values")
    return tuple(_coordinate(params[start + k], axis) for k, axis in enumerate("xyz"))  # type: ignore[return-value]


def parse_joint(fmt: str, address: str, params: list) -> JointSample | None:
    """One joint sample from a message of dialect ``fmt``; None for an address of another kind.

    Raises
    ------
    BadMessage
        The address is a joint message of ``fmt`` but its arguments are wrong
        (missing values, non-numbers, NaN/inf, a coordinate beyond ``MAX_ABS_COORD``,
        an unknown joint name).
    """
    js = JOINT_SET_OF[fmt]
    if fmt == "osceleton":
        if address != "/joint":
            return None
        if len(params) < 5 or not isinstance(params[0], str):
            raise BadMessage(f"/joint: expected NAME USER x y z, got {params!r}")
        name, user = params[0], params[1]
        if isinstance(user, bool) or not isinstance(user, int):
            raise BadMessage(f"/joint {name}: user must be an integer, got {user!r}")
        if name not in js.joints:
            raise BadMessage(f"/joint: unknown OpenNI joint {name!r}")
        conf = _number(params[5], "confidence") if len(params) > 5 else 1.0
        return JointSample(user, js.joints.index(name), _xyz(params, 2, address), conf)
    if fmt == "nimate":
        name = _NIMATE_ADDRESSES.get(address)
        if name is None:
            return None
        return JointSample(0, js.joints.index(name), _xyz(params, 0, address), 1.0)
    # dp.kinect
    if not address.startswith("/skel/"):
        return None
    parts = address.split("/")
    if len(parts) != 4:
        raise BadMessage(f"{address}: expected /skel/USER/JOINT")
    try:
        user = int(parts[2])
    except ValueError:
        raise BadMessage(f"{address}: user {parts[2]!r} is not an integer") from None
    if parts[3] not in js.joints:
        raise BadMessage(f"{address}: unknown dp.kinect joint {parts[3]!r}")
    conf = _number(params[3], "confidence") if len(params) > 3 else 1.0
    return JointSample(user, js.joints.index(parts[3]), _xyz(params, 0, address), conf)


def parse_user_event(address: str, params: list) -> tuple[str, int] | None:
    """``("new"|"tracked"|"lost", user)`` for a user message, None otherwise."""
    kind = USER_EVENTS.get(address)
    if kind is None:
        return None
    if not params or isinstance(params[0], bool) or not isinstance(params[0], int):
        raise BadMessage(f"{address}: expected a user number, got {params!r}")
    return kind, int(params[0])
