"""Joint maps (``--joint-map FILE.toml``) and the error for a rig whose joints do not match.

:func:`core.rig_names.match_roles` reads any common rig's names; for the rest,
a joint map names the roles (``role = "joint name"``), and
:class:`JointRoleError` says what was found and what might fit, so that the
user can write one.
"""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path
from typing import Mapping, Sequence

from core.errors import InputFormatError
from core.rig_names import ARM_KINDS, LEG_WORDS, ROLE_PARTS, read_name
from core.skeleton import CANONICAL_JOINTS, REQUIRED_CANONICAL, JointSet

#: Usual spellings, shown as examples in the error message.
_EXAMPLES: dict[str, tuple[str, ...]] = {
    "shoulder": ("{S}Arm", "{S}UpperArm", "UpperArm_{s}", "upper_arm.{s}", "{s}_shoulder"),
    "elbow": ("{S}ForeArm", "{S}LowerArm", "LowerArm_{s}", "forearm.{s}", "{s}_elbow"),
    "wrist": ("{S}Hand", "Hand_{s}", "hand.{s}", "{s}_wrist"),
    "hip": ("{S}UpLeg", "{S}UpperLeg", "thigh.{s}", "{s}_hip"),
    "hip_center": ("Hips", "pelvis"),
    "neck": ("Neck",),
    "head": ("Head",),
    "spine": ("Spine", "Chest"),
}


class JointRoleError(InputFormatError):
    """A skeleton lacks joints the angle layer needs; the message lists what was found and the nearest names."""


def load_joint_map(path: str | Path) -> dict[str, str]:
    """Read a joint map: a TOML file of ``role = "joint name"`` lines.

    Roles are the canonical joints (``left_shoulder``, ``left_elbow``,
    ``left_wrist``, ``neck``, ``hip_center`` ...). A map may name only some
    roles; the others are still matched by name.

    Raises
    ------
    InputFormatError
        Missing file, not TOML, an unknown role or a value that is not a string
        (naming the file and the key).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputFormatError("joint map not found", path) from None
    except OSError as exc:
        raise InputFormatError(f"cannot read the joint map ({exc.strerror or exc})", path) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = getattr(exc, "lineno", None)
        raise InputFormatError(f"joint map is not valid TOML ({exc})", path, line) from None
    out: dict[str, str] = {}
    for key, value in data.items():
        if key not in CANONICAL_JOINTS:
            raise InputFormatError(f"joint map: unknown role {key!r}; roles are {', '.join(CANONICAL_JOINTS)}", path)
        if not isinstance(value, str) or not value.strip():
            raise InputFormatError(f"joint map: {key} must be a joint name in quotes, got {value!r}", path)
        out[key] = value
    return out


def apply_joint_map(canonical: Mapping[str, str], joint_map: Mapping[str, str], names: Sequence[str],
                    source: str | Path | None = None) -> dict[str, str]:
    """Roles of ``joint_map`` override the matched ones; a joint it names must exist.

    Raises
    ------
    InputFormatError
        A mapped joint is not in the skeleton (the message lists close names).
    """
    out = {role: j for role, j in canonical.items() if j not in joint_map.values() or joint_map.get(role) == j}
    for role, joint in joint_map.items():
        if joint not in names:
            close = difflib.get_close_matches(joint, list(names), n=3, cutoff=0.4)
            hint = f"; close names: {', '.join(repr(c) for c in close)}" if close else ""
            raise InputFormatError(f"joint map: {role} = {joint!r} is not a joint of this skeleton{hint}", source)
        out[role] = joint
    return out


def nearest_candidates(role: str, joint_set: JointSet, n: int = 3) -> list[str]:
    """Joint names most like a missing role's usual spellings, best first (for error messages)."""
    side = "left" if role.startswith("left_") else "right" if role.startswith("right_") else None
    kind = role.split("_", 1)[1] if side else role
    taken = set(joint_set.canonical.values())
    # Where the chain says the joint must be: the shoulder is the mapped elbow's parent, the elbow
    # the shoulder's child or the wrist's parent, the wrist the elbow's child.
    near: set[int] = set()
    parents = joint_set.parents
    if parents and side is not None:
        idx = joint_set.canonical_indices()
        below = {"shoulder": "elbow", "elbow": "wrist"}.get(kind)
        above = {"elbow": "shoulder", "wrist": "elbow"}.get(kind)
        if below and f"{side}_{below}" in idx:
            near.add(parents[idx[f"{side}_{below}"]])
        if above and f"{side}_{above}" in idx:
            near.update(j for j, p in enumerate(parents) if p == idx[f"{side}_{above}"])
    scored = []
    for k, name in enumerate(joint_set.joints):
        if name in taken or name.endswith("_end"):
            continue
        r = read_name(name)
        if not r.part:
            continue
        score = max(difflib.SequenceMatcher(None, r.part, w).ratio() for w in ROLE_PARTS[kind])
        score += 0.5 if k in near else 0.0
        if kind in ARM_KINDS and any(w in r.part for w in LEG_WORDS):
            score -= 0.4
        if side is not None:
            score += 0.25 if r.side == side else (-0.5 if r.side else -0.1)
        elif r.side:
            score -= 0.3
        if r.helper:
            score -= 0.2
        if score >= 0.45:
            scored.append((-score, name))
    return [name for _, name in sorted(scored)[:n]]


def missing_roles_message(joint_set: JointSet, roles: Sequence[str] | None = None) -> str | None:
    """What is missing and what might fit, or ``None`` when every needed role is mapped.

    Parameters
    ----------
    joint_set : JointSet
    roles : sequence of str, optional
        Roles to require (default :data:`core.skeleton.REQUIRED_CANONICAL`).
    """
    missing = [r for r in (roles or REQUIRED_CANONICAL) if r not in joint_set.canonical]
    if not missing:
        return None
    joints = [j for j in joint_set.joints if not j.endswith("_end")]
    shown = ", ".join(joints[:60]) + (f", ... ({len(joints)} in all)" if len(joints) > 60 else "")
    lines = [f"joint set {joint_set.name!r} does not map {', '.join(missing)}: the skeleton has no joint "
             f"recognised for {'them' if len(missing) > 1 else 'it'}, so arm angles cannot be computed.",
             f"  joints found: {shown}"]
    for role in missing:
        near = nearest_candidates(role, joint_set)
        side = "Left" if role.startswith("left_") else "Right" if role.startswith("right_") else ""
        kind = role.split("_", 1)[1] if side else role
        usual = ", ".join(e.replace("{S}", side).replace("{s}", side[:1]) for e in _EXAMPLES[kind][:3])
        lines.append(f"  {role}: nearest {', '.join(repr(c) for c in near) if near else 'none'} "
                     f"(usual names: {usual})")
    example = next((f'{r} = "{c[0]}"' for r in missing if (c := nearest_candidates(r, joint_set))),
                   f'{missing[0]} = "JointName"')
    lines.append(f"  give the roles with --joint-map FILE.toml (a replayed file: file://PATH?joint_map=FILE.toml), "
                 f"one line per role, e.g. {example}")
    return "\n".join(lines)


def require_roles(joint_set: JointSet, source: str | Path | None = None,
                  roles: Sequence[str] | None = None) -> None:
    """Raise :class:`JointRoleError` (see :func:`missing_roles_message`) if a needed role is unmapped."""
    message = missing_roles_message(joint_set, roles)
    if message is not None:
        raise JointRoleError(message, source)
