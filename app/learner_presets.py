"""Named starting points for the learners' settings: quick, accurate and the paper's.

No Qt here. A preset is the learner's defaults with a few fields changed; the
fields it names must exist in the learner's settings dataclass (a test checks
every preset against every learner, so a renamed field cannot be skipped
silently).

* **quick**: a first look in a second or two (smaller budgets and searches).
* **accurate**: larger budgets and finer searches, for the motion you keep.
* **paper**: the seed paper's integration (Euler at ``dt`` = 1 ms, the
  original code's step; docs upg-equations.md), the learner's own numbers at
  their defaults. Training is about ten times slower than at the default step.
"""

from __future__ import annotations

import dataclasses
from typing import Any

PRESETS = ("quick", "accurate", "paper")
_POPULATION = ("pso", "ica", "abc", "cmaes")

#: preset -> learner -> field -> value
_CHANGES: dict[str, dict[str, dict[str, Any]]] = {
    "quick": {
        "fast": {"goal_step_s": 2.0 / 15.0, "max_goals": 8},
        "enac": {"iterations": 15, "episodes": 10},
        **{n: {"budget": 500, "population": 20} for n in _POPULATION},
    },
    "accurate": {
        "fast": {"goal_step_s": 1.0 / 30.0, "max_goals": 24, "max_oscillators": 4},
        "enac": {"iterations": 100, "episodes": 24},
        **{n: {"budget": 8000, "population": 40} for n in _POPULATION},
    },
    "paper": {n: {"dt": 0.001} for n in ("fast", "enac", *_POPULATION)},
}


def preset_changes(preset: str, learner: str) -> dict[str, Any]:
    """The fields ``preset`` sets for ``learner`` (empty if it changes nothing there)."""
    if preset not in _CHANGES:
        raise ValueError(f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
    return dict(_CHANGES[preset].get(learner, {}))


def apply_preset(preset: str, learner: str) -> Any:
    """The learner's default settings with ``preset``'s changes.

    Raises
    ------
    ValueError
        The preset is unknown or names a field the learner's settings do not have.
    """
    from core.optim.base import default_settings

    settings = default_settings(learner)
    changes = preset_changes(preset, learner)
    fields = {f.name for f in dataclasses.fields(settings)}
    unknown = sorted(set(changes) - fields)
    if unknown:
        raise ValueError(f"preset {preset!r} sets {', '.join(unknown)}, not settings of {learner!r}")
    return dataclasses.replace(settings, **changes)
