"""One library entry: a named motion with readable metadata and its data.

A :class:`Motion` holds any of a raw recording (:class:`SkeletonClip`),
joint-angle trajectories (:class:`JointTrajectory`, keyed by a label such as
``"human"`` or ``"robot"``) and a learned model (:class:`LearnedMotion`). Any of
the three may be absent: a recording not yet trained, or a model imported
without its recording.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone

from core.skeleton import SkeletonClip
from core.trajectory import JointTrajectory
from core.upg.model import LearnedMotion

#: Longest motion name accepted (names are shown in lists and menus).
MAX_NAME_LENGTH = 200


def now_iso() -> str:
    """Current UTC time as ISO 8601 text with seconds, e.g. ``2026-12-13T17:20:00+00:00``."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def name_problem(name: object) -> str | None:
    """Why ``name`` cannot be a motion (or tag) name, or ``None`` if it can.

    A name is a non-empty string without leading/trailing blanks or control
    characters, at most :data:`MAX_NAME_LENGTH` characters long.
    """
    if not isinstance(name, str):
        return f"must be a string, got {type(name).__name__}"
    if not name:
        return "must not be empty"
    if name != name.strip():
        return f"{name!r} has leading or trailing blanks"
    if len(name) > MAX_NAME_LENGTH:
        return f"is longer than {MAX_NAME_LENGTH} characters"
    if any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        return f"{name!r} holds control characters"
    return None


@dataclass
class Motion:
    """A named motion of a library.

    Attributes
    ----------
    name : str
        Unique within its library.
    tags : list of str
        Unique, in the order they were added.
    notes : str
        Free text.
    created, modified : str
        ISO 8601 UTC timestamps.
    robot_profile : str or None
        Name of the robot profile the robot angles and model were made for.
    optimiser : str or None
        Learner that produced the model (``"cma-es"``, ``"npg"`` ...).
    optimiser_settings : dict
        JSON-safe settings of that learner.
    seed : int or None
        Random seed of the training run.
    metrics : dict of str to float or None
        Quality figures (e.g. ``{"rmse_deg": 3.1}``); ``None`` where not computed.
    recording : SkeletonClip or None
        The raw skeleton frames.
    trajectories : dict of str to JointTrajectory
        Joint-angle trajectories by label (``"human"``, ``"robot"`` ...).
    model : LearnedMotion or None
        The learned UPG network.
    trims : dict of str to dict
        Per-joint playback trims set in the control room's timeline (optional):
        joint name -> ``{"offset_deg": float, "gain": float, "mute": bool}``
        (:mod:`core.upg.trims`). Stored only when not empty.
    """

    name: str
    tags: list[str] = field(default_factory=list)
    notes: str = ""
    created: str = field(default_factory=now_iso)
    modified: str = ""
    robot_profile: str | None = None
    optimiser: str | None = None
    optimiser_settings: dict = field(default_factory=dict)
    seed: int | None = None
    metrics: dict = field(default_factory=dict)
    recording: SkeletonClip | None = None
    trajectories: dict[str, JointTrajectory] = field(default_factory=dict)
    model: LearnedMotion | None = None
    trims: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.modified:
            self.modified = self.created
        self.tags = list(self.tags)
        self.trajectories = dict(self.trajectories)

    @property
    def n_frames(self) -> int:
        """Frames of the recording, else of the first trajectory, else 0."""
        if self.recording is not None:
            return self.recording.n_frames
        for traj in self.trajectories.values():
            return traj.n_frames
        return 0

    @property
    def duration(self) -> float:
        """Seconds of the recording, trajectory or model (first present), else 0."""
        if self.recording is not None:
            return self.recording.duration
        for traj in self.trajectories.values():
            return traj.duration
        return float(self.model.duration) if self.model is not None else 0.0

    def played_model(self) -> LearnedMotion | None:
        """The model as it is played: with the motion's trims applied (None if untrained).

        Every path that plays a library motion (the transport, a gesture command, Copy me, a
        show, a voice command, ``play`` and ``render`` of ``LIB::NAME``) takes this, so a joint
        the operator muted or offset is muted or offset wherever the motion plays.

        Raises
        ------
        ValueError
            The trims mute every joint (nothing would be left to play).
        """
        if self.model is None:
            return None
        from core.upg.trims import apply_trims

        return apply_trims(self.model, self.trims)

    def touch(self) -> None:
        """Set ``modified`` to now."""
        self.modified = now_iso()

    def copy(self, name: str | None = None) -> "Motion":
        """A deep copy (arrays copied), optionally under another name."""
        twin = copy.deepcopy(self)
        if name is not None:
            twin.name = name
        return twin

    @classmethod
    def from_model(cls, name: str, model: LearnedMotion, trajectories: dict[str, JointTrajectory] | None = None,
                   recording: SkeletonClip | None = None) -> "Motion":
        """Build an entry for a trained model, taking profile, optimiser, seed and
        metrics from ``model.meta`` where it has them (keys ``robot_profile`` or
        ``profile``, ``optimiser`` or ``optimizer``, ``settings`` or
        ``optimiser_settings``, ``seed``, ``metrics``)."""
        meta = model.meta if isinstance(model.meta, dict) else {}

        def first(*keys):
            for k in keys:
                if k in meta:
                    return meta[k]
            return None

        profile = first("robot_profile", "profile")
        optimiser = first("optimiser", "optimizer", "learner")
        settings = first("optimiser_settings", "settings")
        seed = first("seed")
        metrics = first("metrics")
        return cls(
            name=name,
            robot_profile=profile if isinstance(profile, str) else None,
            optimiser=optimiser if isinstance(optimiser, str) else None,
            optimiser_settings=dict(settings) if isinstance(settings, dict) else {},
            seed=seed if isinstance(seed, int) and not isinstance(seed, bool) else None,
            metrics={k: _metric(v) for k, v in metrics.items() if isinstance(k, str)} if isinstance(metrics, dict) else {},
            recording=recording,
            trajectories=dict(trajectories or {}),
            model=model,
        )


def _metric(value: object) -> float | None:
    # Metrics that are missing or not finite are stored as null, never as NaN text.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) else None
