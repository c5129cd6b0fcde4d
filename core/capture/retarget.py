"""Recorded clips -> robot joint targets, by the robot's own arm chains (the batch path).

``clips_to_robot`` solves each robot arm (:func:`core.robot_chain.robot_arms`)
against the driving person's upper-arm and forearm directions, frame after
frame with continuity (:mod:`core.capture.chain_kernel`), then repairs
glitches and smooths exactly as the human-angle path does
(:mod:`core.capture.pipeline`), on the robot's joints. The live path
(:class:`core.capture.live_robot.LiveRetargeter`) runs the same solver on
the same directions one frame at a time.

Joints outside the arm chains keep the angle-by-angle mapping of their
``source`` (or hold their rest pose).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from core.capture.angles import ANGLE_JOINTS, COL, positions_to_angles
from core.capture.chain import DEFAULT_CHAIN_SETTINGS, ChainSettings, arm_directions, limit_speed
from core.capture.cleanup import CleanupSettings, bone_glitches, fill_stacked, spike_glitches
from core.capture.filters import DEFAULT_CUTOFF_HZ
from core.robot import RobotProfile, load_profile
from core.robot_chain import LIMIT_TOLERANCE_DEG, limit_runs
from core.skeleton import SkeletonClip
from core.trajectory import HUMAN_ANGLES, JointTrajectory



def clip_to_robot(clip: SkeletonClip, profile: RobotProfile | str = "bioloid", smooth: bool = True,
                  repair: bool = True, method: str | None = None, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                  settings: CleanupSettings = CleanupSettings(),
                  chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> JointTrajectory:
    """Robot joint targets of a recorded clip; see :func:`clips_to_robot`."""
    return clips_to_robot([clip], profile, smooth, repair, method, cutoff_hz, settings, chain_settings)[0]


def clips_to_robot(clips: Sequence[SkeletonClip], profile: RobotProfile | str = "bioloid", smooth: bool = True,
                   repair: bool = True, method: str | None = None, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                   settings: CleanupSettings = CleanupSettings(),
                   chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> list[JointTrajectory]:
    """Robot joint targets of many clips, batched (clips of one joint set share every stage).

    Parameters
    ----------
    clips : sequence of SkeletonClip
    profile : RobotProfile or str
        A profile, or a built-in name / file path.
    smooth, repair, cutoff_hz, settings : as for :func:`core.capture.pipeline.clip_to_angles`
    method : {"chain", "geometric"}, optional
        Default: the profile's. ``"geometric"``: the paper's human angles
        mapped angle by angle (the method before the chain solver).
    chain_settings : ChainSettings

    Returns
    -------
    list of JointTrajectory
        Columns ``profile.joint_names``, degrees inside the limits; joints
        that nothing drives hold their rest pose (valid). ``meta`` holds
        ``robot``, ``method``, ``lost_frames``, ``repaired_frames`` and
        ``at_limit`` (joint -> ``[[start, stop], ...]`` frame runs where the
        solution sat at one of the joint's limits).
    """
    if not isinstance(profile, RobotProfile):
        profile = load_profile(profile)
    method = method or profile.retarget_method
    if method not in ("chain", "geometric"):
        raise ValueError(f"unknown retargeting method {method!r}; choose chain or geometric")
    if method == "geometric" or not profile.arms:
        from core.capture.pipeline import clips_to_angles

        out = []
        for human in clips_to_angles(clips, smooth, repair, cutoff_hz, settings, method="geometric"):
            robot = profile.retarget(human, method="geometric")
            robot.meta.update({k: v for k, v in human.meta.items() if k not in robot.meta})
            out.append(robot)
        return out
    result: list[JointTrajectory | None] = [None] * len(clips)
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(clips):
        # by rig, not by object: each BVH file read has its own JointSet, and per-clip
        # batches cost more in numpy overhead than the solver itself
        groups.setdefault(c.joint_set.rig_key, []).append(i)
    for members in groups.values():
        group = [clips[i] for i in members]
        for i, traj in zip(members, _group_to_robot(group, profile, smooth, repair, cutoff_hz, settings,
                                                     chain_settings)):
            result[i] = traj
    return result  # type: ignore[return-value]


def _group_to_robot(group: list[SkeletonClip], profile: RobotProfile, smooth: bool, repair: bool,
                    cutoff_hz: float, settings: CleanupSettings,
                    chain_settings: ChainSettings) -> list[JointTrajectory]:
    from core.capture.pipeline import _smooth_group

    lengths = np.array([c.n_frames for c in group])
    bounds = np.concatenate(([0], np.cumsum(lengths)))
    n = int(bounds[-1])
    nj = len(profile.joints)
    js = group[0].joint_set
    pos = group[0].positions if len(group) == 1 else np.concatenate([c.positions for c in group])
    times = group[0].times if len(group) == 1 else np.concatenate([c.times for c in group])
    values = np.broadcast_to(profile.rest_deg, (n, nj)).copy()
    valid = np.ones((n, nj), dtype=bool)
    repaired = np.zeros((n, nj), dtype=bool)
    arms = profile.arm_chains()
    arm_cols = [c for arm in arms for c in arm.columns]
    _map_other_sources(profile, group, pos, arm_cols, values, valid)
    raw_at_limit = np.zeros((n, nj), dtype=bool)
    if n:
        starts = np.zeros(n, dtype=bool)
        starts[bounds[:-1]] = True
        directions = arm_directions(pos, js)
        targets = {}
        for arm in arms:
            up, fore = arm.person_directions(directions)
            targets[arm.chain.name] = (up, fore)
            q, _ = arm.chain.solve_sequence(up, fore, times, starts, chain_settings)
            cols = list(arm.columns)
            values[:, cols] = q
            with np.errstate(invalid="ignore"):
                raw_at_limit[:, cols] = ((q <= arm.chain.min_deg + LIMIT_TOLERANCE_DEG)
                                         | (q >= arm.chain.max_deg - LIMIT_TOLERANCE_DEG))
        valid[:, arm_cols] = np.isfinite(values[:, arm_cols])
    if repair and n and arm_cols:
        bad = np.zeros((n, nj), dtype=bool)
        segment = np.repeat(np.arange(len(group)), lengths) if len(group) > 1 else None
        bad[:, arm_cols] = spike_glitches(values[:, arm_cols], settings.spike_deg, settings.max_spike, segment)
        # A bone off its length poisons the arm it belongs to (the torso line poisons both).
        human_bad = bone_glitches(pos, js, settings.bone_tolerance, bounds)
        for arm in arms:
            side_cols = [COL[a] for a in ANGLE_JOINTS if a.startswith(arm.person_side)]
            bad[:, list(arm.columns)] |= human_bad[:, side_cols].any(axis=1)[:, None]
        sub, fixed = fill_stacked(times, values[:, arm_cols], bad[:, arm_cols], bounds, settings.max_gap_s)
        values[:, arm_cols] = sub
        repaired[:, arm_cols] = fixed
        valid[:, arm_cols] = np.isfinite(sub)
    if smooth and n and arm_cols:
        sub = values[:, arm_cols]
        _smooth_group(group, sub, valid[:, arm_cols], bounds, cutoff_hz)
        values[:, arm_cols] = sub
        # The solver never moves a joint much faster than the arm that drives it; smoothing must not either.
        for arm in arms:
            cols = list(arm.columns)
            up, fore = targets[arm.chain.name]
            values[:, cols] = limit_speed(values[:, cols], arm.chain, up, fore, times, starts, chain_settings)
    # Invalid samples hold the rest pose, marked invalid (as angle-by-angle retargeting does).
    values = np.clip(np.where(valid, values, profile.rest_deg), profile.min_deg, profile.max_deg)
    out = []
    for k, c in enumerate(group):
        a, b = bounds[k], bounds[k + 1]
        fixed = repaired[a:b]
        out.append(JointTrajectory(
            times=c.times.copy(), angles=values[a:b], joints=profile.joint_names, valid=valid[a:b], repaired=fixed,
            source=c.source,
            meta={"robot": profile.name, "method": "chain", "lost_frames": int(c.lost_frames.sum()),
                  "repaired_frames": int(fixed.any(axis=1).sum()), "smoothed": bool(smooth),
                  "cutoff_hz": float(cutoff_hz) if smooth else None,
                  "at_limit": limit_runs(raw_at_limit[a:b], profile.joint_names)}))
    return out


def _map_other_sources(profile: RobotProfile, group: list[SkeletonClip], pos: np.ndarray, arm_cols: list[int],
                       values: np.ndarray, valid: np.ndarray) -> None:
    """Joints outside the arms that have a source (head yaw, torso lean ...) map angle by angle."""
    sources = profile.source_map()
    wanted = [k for k, src in enumerate(sources) if src is not None and k not in arm_cols]
    if not wanted or not len(values):
        return
    ori = None
    if group[0].orientations is not None:
        ori = group[0].orientations if len(group) == 1 else np.concatenate([c.orientations for c in group])
    human = positions_to_angles(pos, group[0].joint_set, ori)
    for k in wanted:
        spec, src = profile.joints[k], sources[k]
        v = human[:, HUMAN_ANGLES.index(src)]
        if profile.retarget_mode == "mirror" and src == "head_yaw":
            v = -v
        ok = np.isfinite(v)
        values[:, k] = np.where(ok, spec.scale * v + spec.offset_deg, spec.rest_deg)
        valid[:, k] = ok
