"""The plain-data form of a learned motion: schema versions, ``to_dict`` and ``from_dict``.

:func:`motion_to_dict` writes a :class:`~core.upg.model.LearnedMotion` as a
JSON-safe dict (schema :data:`SCHEMA_VERSION`); :func:`motion_from_dict` reads
every schema of :data:`READABLE_SCHEMAS` back (schema 1: no sections, no ramps;
upgraded in memory), checking each field so a ``ValueError`` names the joint
and field at fault. They are the bodies of ``LearnedMotion.to_dict`` and
``LearnedMotion.from_dict``, kept apart from the model's classes because
reading and migrating untrusted files is a different job from describing the
model; call them through those methods.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from core.upg.limits import check_duration
from core.upg.model_parts import DiscretePart, JointModel, RhythmicPart

if TYPE_CHECKING:       # core.upg.model imports this module: no run-time import back
    from core.upg.model import LearnedMotion

SCHEMA_VERSION = 2
#: Older schemas :meth:`LearnedMotion.from_dict` still reads (and upgrades in memory).
READABLE_SCHEMAS = (1, 2)


def _num(d: dict, key: str, where: str, positive: bool = False) -> float:
    if key not in d:
        raise ValueError(f"{where}: missing field {key!r}")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{where}: field {key!r} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ValueError(f"{where}: field {key!r} must be positive, got {v!r}")
    return float(v)


def motion_to_dict(motion: LearnedMotion) -> dict:
    """JSON-safe dict (lists of floats), including ``schema_version``.

    The body of :meth:`LearnedMotion.to_dict <core.upg.model.LearnedMotion.to_dict>`.

    Parameters
    ----------
    motion : LearnedMotion

    Returns
    -------
    dict
        Schema :data:`SCHEMA_VERSION`: sections, meta and every joint's parts as lists of floats.
    """
    return {
        "schema_version": SCHEMA_VERSION,
        "omega": float(motion.omega),
        "duration": float(motion.duration),
        "dt": float(motion.dt),
        "sections": [{"name": sec.name, "start": sec.start, "end": sec.end} for sec in motion.sections],
        "meta": motion.meta,
        "joints": [
            {
                "name": j.name,
                "discrete": {
                    "y0": float(j.discrete.y0),
                    "goal_times": j.discrete.goal_times.tolist(),
                    "goals": j.discrete.goals.tolist(),
                    "b": float(j.discrete.b),
                    "d": float(j.discrete.d),
                    "ramps": j.discrete.ramps.tolist(),
                },
                "rhythmic": {
                    "freq_ratio": j.rhythmic.freq_ratio.tolist(),
                    "phase": j.rhythmic.phase.tolist(),
                    "amp_times": j.rhythmic.amp_times.tolist(),
                    "amplitudes": j.rhythmic.amplitudes.tolist(),
                    "a": float(j.rhythmic.a),
                    "c": float(j.rhythmic.c),
                },
            }
            for j in motion.joints
        ],
    }


def motion_from_dict(cls: type[LearnedMotion], data: dict) -> LearnedMotion:
    """Validate and build; ``ValueError`` names the joint and field at fault.

    The body of :meth:`LearnedMotion.from_dict <core.upg.model.LearnedMotion.from_dict>`.

    Parameters
    ----------
    cls : type
        The class to build (``LearnedMotion`` or a subclass), called with the checked fields.
    data : dict
        A parsed motion of any schema in :data:`READABLE_SCHEMAS`.

    Returns
    -------
    LearnedMotion

    Raises
    ------
    ValueError
        A field is missing, of the wrong type or out of bounds (the message names it).
    """
    if not isinstance(data, dict):
        raise ValueError("motion must be a JSON object")
    version = data.get("schema_version")
    if isinstance(version, bool) or version not in READABLE_SCHEMAS:
        raise ValueError(f"unsupported motion schema_version {version!r} (this version reads "
                         f"{', '.join(map(str, READABLE_SCHEMAS))})")
    joints_raw = data.get("joints")
    if not isinstance(joints_raw, list):
        raise ValueError("field 'joints' must be a list")
    if not joints_raw:      # it would "play" for its whole duration, move nothing, and exit 0
        raise ValueError("field 'joints' is empty: a learned motion must drive at least one joint")
    joints = []
    for i, jd in enumerate(joints_raw):
        where = f"joints[{i}]"
        if not isinstance(jd, dict) or not isinstance(jd.get("name"), str):
            raise ValueError(f"{where}: must be an object with a string 'name'")
        where = f"joint {jd['name']!r}"
        dd, rd = jd.get("discrete"), jd.get("rhythmic")
        if not isinstance(dd, dict) or not isinstance(rd, dict):
            raise ValueError(f"{where}: needs 'discrete' and 'rhythmic' objects")
        try:
            disc = DiscretePart(
                y0=_num(dd, "y0", where), goal_times=dd.get("goal_times"), goals=dd.get("goals"),
                b=_num(dd, "b", where, True), d=_num(dd, "d", where, True),
                ramps=_ramps_field(dd, where) if version >= 2 else None,
            )
            n_osc = len(rd.get("freq_ratio") or [])
            n_knots = len(rd.get("amp_times") or [])
            amps = np.asarray(rd.get("amplitudes", []), dtype=np.float64)
            if amps.size == 0:
                amps = amps.reshape(n_osc, n_knots)
            rhy = RhythmicPart(
                freq_ratio=rd.get("freq_ratio"), phase=rd.get("phase"), amp_times=rd.get("amp_times"),
                amplitudes=amps, a=_num(rd, "a", where, True), c=_num(rd, "c", where, True),
            )
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from None
        joints.append(JointModel(jd["name"], disc, rhy))
    meta = data.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError("field 'meta' must be an object")
    duration = _num(data, "duration", "motion", True)
    check_duration(duration)   # before the sections are checked against it
    # schema 1 had no sections: such a motion has no loop (its dense goals follow the wave)
    loop_start, loop_end = _parse_sections(data.get("sections"), duration) if version >= 2 else (None, None)
    return cls(
        joints=tuple(joints), omega=_num(data, "omega", "motion", True),
        duration=duration, dt=_num(data, "dt", "motion", True), meta=meta,
        loop_start=loop_start, loop_end=loop_end,
    )


def _parse_sections(raw, duration: float) -> tuple[float | None, float | None]:
    """``sections`` of a schema-2 motion -> ``(loop_start, loop_end)``; ValueError names the field."""
    if not isinstance(raw, list) or not raw:
        raise ValueError("field 'sections' must be a non-empty list of {name, start, end} objects")
    spans = []
    for i, sec in enumerate(raw):
        where = f"sections[{i}]"
        if not isinstance(sec, dict) or sec.get("name") not in ("intro", "loop", "outro"):
            raise ValueError(f"{where}: must be an object whose 'name' is intro, loop or outro")
        spans.append((sec["name"], _num(sec, "start", where), _num(sec, "end", where)))
    names = [n for n, _, _ in spans]
    if names not in (["intro"], ["loop"], ["intro", "loop"], ["loop", "outro"], ["intro", "loop", "outro"]):
        raise ValueError(f"field 'sections': expected intro, loop, outro in that order (each optional, a loop "
                         f"for an outro), got {', '.join(names)}")
    if spans[0][1] != 0.0 or abs(spans[-1][2] - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"field 'sections' must cover the motion from 0 to its duration {duration!r}")
    for (n0, _, e0), (n1, s1, _) in zip(spans, spans[1:]):
        if s1 != e0:
            raise ValueError(f"field 'sections': {n1} must start where {n0} ends ({e0!r}), got {s1!r}")
    for n, s0, e0 in spans:
        if not e0 > s0:
            raise ValueError(f"field 'sections': {n} must end after it starts, got [{s0!r}, {e0!r}]")
    loop = next(((s0, e0) for n, s0, e0 in spans if n == "loop"), None)
    if loop is None:
        return None, None
    return loop[0], (loop[1] if names[-1] == "outro" else None)


def _ramps_field(dd: dict, where: str):
    """Schema 2's ``ramps`` list (required there: one entry per goal)."""
    if "ramps" not in dd:
        raise ValueError(f"{where}: missing field 'ramps'")
    if not isinstance(dd["ramps"], list):
        raise ValueError(f"{where}: field 'ramps' must be a list of seconds, got {dd['ramps']!r}")
    return dd["ramps"]
