"""Which joint of a motion-capture rig plays which canonical role: name matching for any common rig.

BVH files (and skeleton CSVs with custom joints) name their joints after the
tool that wrote them. The matcher reads a name as *side* + *body part* +
noise, so every usual spelling gives the same reading:

==========================  ==========================================
rig                         left upper arm (shoulder joint), forearm, hand
==========================  ==========================================
Unity humanoid              ``LeftUpperArm``, ``LeftLowerArm``, ``LeftHand``; with suffixes
                            ``UpperArm_L`` (the Bandai Namco dataset), ``UpperArm.L``
Blender / Rigify            ``upper_arm.L``, ``forearm.L``, ``hand.L``; ``DEF-upper_arm.L``
                            (+ twist segments ``.001``); the spine is ``spine``, ``spine.001`` ...
Mixamo                      ``mixamorig:LeftArm``, ``mixamorig:LeftForeArm``, ``mixamorig:LeftHand``
CMU (BVH conversions)       ``LeftArm``, ``LeftForeArm``, ``LeftHand``; ASF names ``lhumerus``,
                            ``lradius``, ``lwrist``
3ds Max biped               ``Bip01 L UpperArm``, ``Bip01 L Forearm``, ``Bip01 L Hand``
VRM / VRoid                 ``leftUpperArm``; VRoid nodes ``J_Bip_L_UpperArm``, ``J_Bip_L_LowerArm``
MotionBuilder (HumanIK)     ``Character1_LeftArm``, ``Character1_LeftForeArm`` (``...Roll`` helpers)
Unreal mannequin            ``upperarm_l``, ``lowerarm_l``, ``hand_l`` (``upperarm_twist_01_l``)
Daz / Poser                 ``lShldr`` / ``lShldrBend``, ``lForeArm`` / ``lForearmBend``, ``lHand``
Kinect / OpenNI style       ``l_shoulder``, ``left_elbow``, ``WristLeft``
==========================  ==========================================

Reading a name: the namespace (``mixamorig:``, ``|root|``) is dropped, the
rest split at ``_ . - :``, spaces, CamelCase and letter/digit boundaries;
a side token (``l``, ``left``, ``lft``, ``r``, ``right``, ...), or a side
glued to a body-part word (``lhumerus``, ``leftarm``), gives the side; rig
prefixes (``DEF``, ``J``, ``Bip``, ``Character``, ``C``, digits ...) are
noise; helper joints (``twist``, ``roll``, ``end``, ``nub``, ``top``, IK
and control joints) never take a role. The body-part words left, joined,
are looked up in ordered lists (:data:`ROLE_PARTS`): ``upperarm`` beats
``arm`` beats ``shoulder`` (which is the clavicle in Unity, Mixamo and
MotionBuilder rigs), ``wrist`` beats ``hand``. Among joints with the same
reading the one nearest the root wins (Rigify's ``DEF-upper_arm.L`` over
its twist segment ``DEF-upper_arm.L.001``), and the chain is checked: the
elbow must descend from the shoulder, the wrist from the elbow.

Roles that no name gives come from the hierarchy: the hip centre is the
joint both thighs hang from, the neck the first joint above the one both
shoulders hang from, the head the top of that chain (Rigify's numbered
spine), the spine the middle of the chain from the hips to the neck.

A rig that still does not match gets :class:`core.joint_roles.JointRoleError`,
whose message lists the joints found and the nearest candidates per missing
role; ``--joint-map FILE.toml`` (lines ``role = "joint name"``) settles any
rig (:func:`core.joint_roles.load_joint_map`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

_LEFT = frozenset({"l", "left", "lft", "lt"})
_RIGHT = frozenset({"r", "right", "rgt", "rt"})
#: Tokens that say nothing about the body part: rig prefixes and suffixes.
_NOISE = frozenset({"def", "org", "mch", "drv", "j", "jnt", "joint", "jt", "bip", "bn", "bone", "b", "bind",
                    "skin", "sk", "deform", "c", "character", "mixamorig", "rig", "skel", "skeleton", "g", "m"})
#: Tokens of helper joints that sit beside or inside a limb, never at its joint.
_HELPER = frozenset({"end", "nub", "site", "tip", "top", "twist", "roll", "share", "ik", "fk", "pole", "target",
                     "helper", "dummy", "null", "ctrl", "control", "aux", "corrective", "correct", "goal"})

#: Body-part readings per role, best first.
ROLE_PARTS: dict[str, tuple[str, ...]] = {
    "shoulder": ("upperarm", "uparm", "arm", "humerus", "shldr", "shldrbend", "shoulder"),
    "elbow": ("forearm", "lowerarm", "lowarm", "elbow", "radius", "forearmbend", "ulna"),
    "wrist": ("wrist", "hand"),
    "hip": ("upleg", "upperleg", "thigh", "femur", "thighbend", "hip"),
    "hip_center": ("hips", "pelvis", "hipcenter", "hipcentre", "spinebase", "hip", "waist"),
    "neck": ("neck", "lowerneck", "necklower", "neckbase", "spineshoulder", "neck1"),
    "head": ("head", "skull"),
    "spine": ("spine", "spinemid", "chest", "abdomen", "abdomenlower", "torso", "lowerback", "back", "upperbody"),
}
_VOCABULARY = frozenset(w for words in ROLE_PARTS.values() for w in words) | {"clavicle", "collar", "knee", "leg",
                                                                              "foot", "ankle", "calf", "shin"}
ARM_KINDS = ("shoulder", "elbow", "wrist")
LEG_WORDS = ("leg", "thigh", "knee", "foot", "toe", "calf", "shin", "ankle", "femur")
@dataclass(frozen=True)
class NameReading:
    """How a joint name reads: side (``"left"``, ``"right"`` or ``None``), body part, helper joint or not."""

    side: str | None
    part: str
    helper: bool


_SPLIT = re.compile(r"[\s_.\-:|]+")
_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])|(?<=[A-Za-z])(?=\d)|(?<=\d)(?=[A-Za-z])")


def read_name(name: str) -> NameReading:
    """Read a joint name as side + body part (see the module docstring).

    Parameters
    ----------
    name : str

    Returns
    -------
    NameReading
    """
    base = re.split(r"[:|]", name.strip())[-1] or name.strip()
    tokens = [t.lower() for chunk in _SPLIT.split(base) if chunk for t in _CAMEL.split(chunk) if t]
    side: str | None = None
    kept: list[str] = []
    helper = False
    for tok in tokens:
        if tok in _LEFT or tok in _RIGHT:
            if side is None:
                side = "left" if tok in _LEFT else "right"
            continue
        if tok.isdigit() or tok in _NOISE:
            continue
        if tok in _HELPER:
            helper = True
            continue
        kept.append(tok)
    if side is None and kept:
        side, kept = _glued_side(kept)
    return NameReading(side=side, part="".join(kept), helper=helper)


def _glued_side(kept: list[str]) -> tuple[str | None, list[str]]:
    """A side written into a word: ``leftarm``, ``lhumerus``, ``upperarml``."""
    first, last = kept[0], kept[-1]
    for word, side in (("left", "left"), ("right", "right")):
        if first.startswith(word) and len(first) > len(word):
            return side, [first[len(word):]] + kept[1:]
    if len(first) > 3 and first[0] in "lr" and _starts_with_part(first[1:] + "".join(kept[1:])):
        return ("left" if first[0] == "l" else "right"), [first[1:]] + kept[1:]
    if len(last) > 3 and last[-1] in "lr" and "".join(kept[:-1]) + last[:-1] in _VOCABULARY:
        return ("left" if last[-1] == "l" else "right"), kept[:-1] + [last[:-1]]
    return None, kept


def _starts_with_part(text: str) -> bool:
    return text in _VOCABULARY or any(text.startswith(w) and len(w) >= 4 for w in _VOCABULARY)


# --- matching -------------------------------------------------------------------------

def _depths(parents: Sequence[int]) -> list[int]:
    depth = []
    for j, p in enumerate(parents):
        depth.append(0 if p < 0 or p >= j else depth[p] + 1)
    return depth


def _ancestors(j: int, parents: Sequence[int]) -> list[int]:
    """Ancestors of ``j``, nearest first (empty without a hierarchy)."""
    out: list[int] = []
    if not parents:
        return out
    p = parents[j]
    while 0 <= p < len(parents) and p not in out:
        out.append(p)
        p = parents[p]
    return out


def _common_ancestor(a: int, b: int, parents: Sequence[int]) -> int | None:
    up_b = set(_ancestors(b, parents)) | {b}
    for j in [a] + _ancestors(a, parents):
        if j in up_b:
            return j
    return None


def _candidates(readings: list[NameReading], role_kind: str, side: str | None, used: set[int],
                depth: list[int]) -> list[int]:
    """Joints whose reading fits a role, best first (part preference, then nearest the root)."""
    ranked = []
    for j, r in enumerate(readings):
        if j in used or r.helper or r.side != side or not r.part:
            continue
        parts = ROLE_PARTS[role_kind]
        if r.part in parts:
            ranked.append((parts.index(r.part), depth[j], j))
    return [j for _, _, j in sorted(ranked)]


def match_roles(names: Sequence[str], parents: Sequence[int] = ()) -> dict[str, str]:
    """Canonical role -> joint name for a rig, by name and hierarchy (see the module docstring).

    Parameters
    ----------
    names : sequence of str, length n_joints
    parents : sequence of int, length n_joints or empty
        Parent index per joint (-1 for roots); empty when unknown (no
        hierarchy checks or structural fallbacks then).

    Returns
    -------
    dict
        Only the roles that were found.
    """
    names = list(names)
    parents = list(parents) if parents and len(parents) == len(names) else []
    readings = [read_name(n) for n in names]
    depth = _depths(parents) if parents else [0] * len(names)
    used: set[int] = set()
    found: dict[str, int] = {}

    def descends(j: int, anchor: int | None) -> bool:
        return anchor is None or not parents or anchor in _ancestors(j, parents)

    def upper_arm_between(shoulder: int, elbow: int) -> bool:
        if not parents:
            return True
        chain = _ancestors(elbow, parents)
        return all(readings[j].helper or readings[j].part == readings[shoulder].part
                   for j in chain[: chain.index(shoulder)])

    for side in ("left", "right"):
        shoulders = _candidates(readings, "shoulder", side, used, depth)
        elbows = _candidates(readings, "elbow", side, used, depth)
        # The best pair in which the elbow hangs below the shoulder with nothing but helpers (twist
        # segments) between them: a clavicle named "shoulder" above an unreadable upper arm is no shoulder.
        pair = next(((s, e) for s in shoulders for e in elbows if descends(e, s) and upper_arm_between(s, e)), None)
        if pair is None:
            pair = (None if parents else (shoulders[0] if shoulders else None), elbows[0] if elbows else None)
        shoulder, elbow = pair
        for role, j in (("shoulder", shoulder), ("elbow", elbow)):
            if j is not None:
                found[f"{side}_{role}"] = j
                used.add(j)
        anchor = elbow if elbow is not None else shoulder
        wrist = next((w for w in _candidates(readings, "wrist", side, used, depth) if descends(w, anchor)), None)
        if wrist is not None:
            found[f"{side}_wrist"] = wrist
            used.add(wrist)
        hip = next(iter(_candidates(readings, "hip", side, used, depth)), None)
        if hip is not None:
            found[f"{side}_hip"] = hip
            used.add(hip)

    _match_torso(readings, parents, depth, used, found)
    return {role: names[j] for role, j in found.items()}


def _match_torso(readings: list[NameReading], parents: list[int], depth: list[int], used: set[int],
                 found: dict[str, int]) -> None:
    """hip_center, neck, head, spine: by name, then by the hierarchy."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        children.setdefault(p, []).append(j)
    arm_joints = {found[r] for r in found if r.endswith(("_shoulder", "_elbow", "_wrist"))}

    hc = next(iter(_candidates(readings, "hip_center", None, used, depth)), None)
    if hc is None and parents and "left_hip" in found and "right_hip" in found:
        hc = _common_ancestor(found["left_hip"], found["right_hip"], parents)
    if hc is not None and hc not in used:
        found["hip_center"] = hc
        used.add(hc)

    branch = None  # the joint both arms hang from (chest or upper spine)
    if parents and "left_shoulder" in found and "right_shoulder" in found:
        branch = _common_ancestor(found["left_shoulder"], found["right_shoulder"], parents)
    neck = next(iter(_candidates(readings, "neck", None, used, depth)), None)
    if neck is None and branch is not None:
        # The first joint above the arms' branch point that is not on an arm: the neck.
        arm_side = set(arm_joints)
        for r in ("left_shoulder", "right_shoulder"):
            arm_side.update(_ancestors(found[r], parents))
        up = [c for c in children.get(branch, []) if c not in arm_side and not readings[c].helper
              and not readings[c].side]
        neck = up[0] if up else (branch if branch not in used else None)
    if neck is not None:
        found["neck"] = neck
        used.add(neck)

    head = next((h for h in _candidates(readings, "head", None, used, depth)
                 if neck is None or not parents or neck in _ancestors(h, parents)), None)
    if head is None and neck is not None and parents:
        # Up the chain from the neck while it continues (Rigify: spine.004 -> .005 -> .006).
        stem, j = readings[neck].part, neck
        while True:
            nxt = [c for c in children.get(j, []) if readings[c].part == stem and not readings[c].helper
                   and not readings[c].side]
            if len(nxt) != 1:
                break
            j = nxt[0]
        head = j if j != neck else None
    if head is not None:
        found["head"] = head
        used.add(head)

    between: list[int] = []
    if parents and "neck" in found and "hip_center" in found:
        chain = _ancestors(found["neck"], parents)
        if found["hip_center"] in chain:
            between = list(reversed(chain[: chain.index(found["hip_center"])]))
    spine = next((s for s in _candidates(readings, "spine", None, used, depth)
                  if not between or s in between), None)
    if spine is None and between:
        spine = between[(len(between) - 1) // 2]
    if spine is not None and spine not in used:
        found["spine"] = spine
