"""Per-joint playback trims of a learned motion: offset, gain, mute.

Set in the control room's timeline and stored with the motion in the library
(``Motion.trims``); applied to the model before it is played, so the player,
the safety layer and every sink see one ordinary :class:`LearnedMotion`:

* **offset** (degrees) moves the joint's whole path: its initial output and
  every goal of the discrete part (the oscillators ride on the goals);
* **gain** scales the joint's oscillation (every oscillator's amplitude
  schedule), leaving its posture (the goals) as learned; 0 keeps the posture
  and stops the wave;
* **mute** leaves the joint out of the motion: it holds the robot's rest pose,
  as a joint the motion never modelled does.

The safety layer still limits the result (joint and speed limits), like any motion.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from core.upg.model import LearnedMotion

#: Bounds of a stored trim (wider values are refused as corrupt input, not clipped).
MAX_OFFSET_DEG = 90.0
MAX_GAIN = 4.0


@dataclass(frozen=True)
class JointTrim:
    """One joint's trim; the default changes nothing."""

    offset_deg: float = 0.0
    gain: float = 1.0
    mute: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.offset_deg, (int, float)) and math.isfinite(self.offset_deg)
                and abs(self.offset_deg) <= MAX_OFFSET_DEG):
            raise ValueError(f"offset_deg must be a number within +-{MAX_OFFSET_DEG:g}, got {self.offset_deg!r}")
        if not (isinstance(self.gain, (int, float)) and math.isfinite(self.gain) and 0.0 <= self.gain <= MAX_GAIN):
            raise ValueError(f"gain must be a number in [0, {MAX_GAIN:g}], got {self.gain!r}")
        if not isinstance(self.mute, bool):
            raise ValueError(f"mute must be true or false, got {self.mute!r}")

    @property
    def neutral(self) -> bool:
        return self.offset_deg == 0.0 and self.gain == 1.0 and not self.mute


def trims_to_dict(trims: dict[str, JointTrim]) -> dict[str, dict]:
    """JSON-safe form: joint -> {"offset_deg", "gain", "mute"}; neutral trims are left out."""
    return {name: {"offset_deg": float(t.offset_deg), "gain": float(t.gain), "mute": bool(t.mute)}
            for name, t in sorted(trims.items()) if not t.neutral}


def trims_from_dict(raw: object) -> dict[str, JointTrim]:
    """Parse :func:`trims_to_dict`'s form.

    Raises
    ------
    ValueError
        Naming the joint and the field that is wrong.
    """
    if not isinstance(raw, dict):
        raise ValueError("must be an object of joint name -> trim")
    out = {}
    for name, entry in raw.items():
        if not isinstance(name, str) or not name or len(name) > 64:
            raise ValueError(f"joint name {name!r} must be a string of 1-64 characters")
        if not isinstance(entry, dict) or set(entry) - {"offset_deg", "gain", "mute"}:
            raise ValueError(f"joint {name!r}: must be an object with offset_deg, gain, mute")
        offset, gain, mute = entry.get("offset_deg", 0.0), entry.get("gain", 1.0), entry.get("mute", False)
        if isinstance(offset, bool) or isinstance(gain, bool):
            raise ValueError(f"joint {name!r}: offset_deg and gain must be numbers")
        try:
            out[name] = JointTrim(offset, gain, mute)
        except ValueError as exc:
            raise ValueError(f"joint {name!r}: {exc}") from None
    return out


def apply_trims(motion: LearnedMotion, trims: dict[str, JointTrim]) -> LearnedMotion:
    """The motion with ``trims`` applied (a new motion; ``motion`` is unchanged).

    Trims of joints the motion does not model are ignored (they hold rest anyway).

    Raises
    ------
    ValueError
        Every joint is muted (nothing would be left to play).
    """
    if not trims or all(t.neutral for t in trims.values()):
        return motion
    joints = []
    for joint in motion.joints:
        trim = trims.get(joint.name)
        if trim is None or trim.neutral:
            joints.append(joint)
            continue
        if trim.mute:
            continue
        disc = dataclasses.replace(joint.discrete, y0=float(joint.discrete.y0) + trim.offset_deg,
                                   goals=np.asarray(joint.discrete.goals, dtype=float) + trim.offset_deg)
        rhy = dataclasses.replace(joint.rhythmic,
                                  amplitudes=np.asarray(joint.rhythmic.amplitudes, dtype=float) * trim.gain)
        joints.append(dataclasses.replace(joint, discrete=disc, rhythmic=rhy))
    if not joints:
        raise ValueError("every joint of the motion is muted: nothing to play")
    meta = dict(motion.meta)
    meta["trims"] = trims_to_dict(trims)
    return dataclasses.replace(motion, joints=tuple(joints), meta=meta)
