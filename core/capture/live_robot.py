"""Live retargeting: one skeleton frame at a time -> robot joint targets (what ``mirror`` sends).

The live twin of :func:`core.capture.retarget.clips_to_robot`: the same arm
directions and the same solver step per robot arm
(:class:`core.capture.live.ArmsTracker`, continuity and speed bound included), then a causal One Euro filter per joint in place of
the batch path's zero-phase smoothing, and the same speed bound after it
(one compiled call each: ``chain_track.live_frame`` and ``chain_track.live_filter``,
per joint count: arms of different sizes, e.g. a 4-joint arm beside a 3-joint one,
are solved in one group each, every arm on its own chain as in the batch path).
Without the filter (``smooth=False``) its output equals the batch path's
unsmoothed output (tested); with it, they differ by the filters' lag only.
"""

from __future__ import annotations

import math

import numpy as np

from core.capture import chain_track
from core.capture.chain import DEFAULT_CHAIN_SETTINGS, ChainSettings
from core.capture.filters import OneEuroFilter
from core.capture.live import ArmsTracker, FrameAngles
from core.robot import RobotProfile
from core.skeleton import JointSet, SkeletonFrame
from core.trajectory import HUMAN_ANGLES


class LiveRetargeter:
    """Causal robot joint targets from live skeleton frames.

    Parameters
    ----------
    profile : RobotProfile
        With ``[retarget]`` arms (chain method); other profiles are mapped
        angle by angle from :class:`core.capture.live.LiveAngleTracker`'s angles.
    joint_set : JointSet
    min_cutoff, beta, d_cutoff : float
        One Euro settings (Hz), as for :class:`core.capture.live.LiveAngleTracker`.
    smooth : bool
        Run the One Euro filters (False: the solver's output as it is).
    reset_after_s : float
        After a gap this long the filters restart.
    chain_settings : ChainSettings

    Attributes
    ----------
    valid : ndarray of bool, shape (n_joints,)
        Joints of the last update with a target (undriven joints hold their rest pose: valid).
    at_limit : ndarray of bool, shape (n_joints,)
        Joints whose solution sat at a limit in the last update.
    """

    def __init__(self, profile: RobotProfile, joint_set: JointSet, min_cutoff: float = 1.5, beta: float = 0.02,
                 d_cutoff: float = 1.0, smooth: bool = True, reset_after_s: float = 0.5,
                 chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS, **_ignored):
        self.profile = profile
        self.joints = profile.joint_names
        n = len(profile.joints)
        self._geometric = None
        if profile.retarget_method != "chain" or not profile.arms:
            from core.capture.live import LiveAngleTracker

            self._geometric = LiveAngleTracker(joint_set, min_cutoff, beta, d_cutoff, reset_after_s=reset_after_s,
                                               method="geometric")
        arms = profile.arm_chains()
        # One solver per joint count: the compiled step handles arms of one size at a time, so a
        # profile whose arms differ (a 4-joint arm beside a 3-joint one) gets a group per size. Each
        # arm's joints are its own chain's, solved and filtered as alone; the same as one group.
        sizes = sorted({a.chain.n_joints for a in arms})
        self._groups = [_ArmGroup(joint_set, [a for a in arms if a.chain.n_joints == m], chain_settings)
                        for m in sizes]
        arm_cols = {c for arm in arms for c in arm.columns}
        sources = profile.source_map()
        self._other = [k for k, src in enumerate(sources) if src is not None and k not in arm_cols]
        self._frame_angles = FrameAngles(joint_set) if self._other else None
        OneEuroFilter(min_cutoff, beta, d_cutoff)  # validates the settings
        self._one_euro = np.array([min_cutoff, beta, d_cutoff], dtype=np.float64)
        self._smooth = bool(smooth)
        self._settings = chain_settings
        self._catch_up = math.radians(chain_settings.catch_up_dps)
        self.reset_after_s = float(reset_after_s)
        self._rest_list = profile.rest_deg.tolist()
        self._limits = list(zip(profile.min_deg.tolist(), profile.max_deg.tolist()))
        self._last_t = -math.inf
        self.valid = np.zeros(n, dtype=bool)
        self.at_limit = np.zeros(n, dtype=bool)

    def update(self, frame: SkeletonFrame) -> np.ndarray:
        """Targets (n_joints,) in degrees for one frame; NaN where unknown."""
        return self.update_list(frame.time, frame.positions)

    def update_list(self, t: float, positions: np.ndarray) -> np.ndarray:
        """:meth:`update` on a bare time and positions array."""
        if self._geometric is not None:
            human = self._geometric.update_list(t, positions)
            out_g = self.profile.retarget_frame(dict(zip(HUMAN_ANGLES, human)), method="geometric")
            self.valid = np.isfinite(out_g)
            return out_g
        out = list(self._rest_list)
        valid = [True] * len(out)
        at_limit = [False] * len(out)
        gap = t - self._last_t
        restart = not (0.0 < gap <= self.reset_after_s)
        for group in self._groups:
            solver = group.solver
            q = solver.update(t, positions)
            chain_track.live_filter(q, float(t), restart, self._smooth, group.filt, group.prev_out, solver.dirs,
                                     group.prev_dirs, group.person, group.vmax, self._one_euro,
                                     self._settings.speed_ratio, self._catch_up, group.smoothed)
            raw, smoothed = q.tolist(), group.smoothed.tolist()
            for (arm, lo, hi), q_arm, s_arm in zip(group.arms, raw, smoothed):
                for k, c in enumerate(arm.columns):
                    v = s_arm[k]
                    if v != v:
                        out[c], valid[c] = math.nan, False
                        continue
                    at_limit[c] = q_arm[k] <= lo[k] + 0.05 or q_arm[k] >= hi[k] - 0.05
                    out[c] = v
        if self._other:
            human = self._frame_angles(positions)
            sources = self.profile.source_map()
            for k in self._other:
                spec, src = self.profile.joints[k], sources[k]
                v = human[HUMAN_ANGLES.index(src)]
                if self.profile.retarget_mode == "mirror" and src == "head_yaw":
                    v = -v
                ok = math.isfinite(v)
                out[k] = spec.scale * v + spec.offset_deg if ok else math.nan
                valid[k] = ok
        for k, (lo_k, hi_k) in enumerate(self._limits):
            out[k] = min(max(out[k], lo_k), hi_k) if valid[k] else math.nan
        self._last_t = t
        self.valid = np.array(valid)
        self.at_limit = np.array(at_limit)
        return np.array(out)


class _ArmGroup:
    """The robot arms of one joint count: one :class:`ArmsTracker` and its One Euro state.

    Attributes
    ----------
    arms : list of (RobotArm, list, list)
        Each arm with its chain's lower and upper limits (degrees, as lists).
    solver : ArmsTracker
    filt : ndarray, shape (k, m, 3)
        One Euro state per arm joint: last time, value, speed.
    prev_out : ndarray, shape (k, m + 1)
        Last output per arm joint, then its time.
    prev_dirs : ndarray, shape (2, 2, 3)
        The person's directions at the last frame.
    smoothed : ndarray, shape (k, m)
    person : ndarray of int, shape (k,)
    vmax : ndarray, shape (k, m)
        rad/s.
    """

    def __init__(self, joint_set: JointSet, arms: list, settings: ChainSettings):
        k, m = len(arms), arms[0].chain.n_joints
        self.arms = [(arm, arm.chain.min_deg.tolist(), arm.chain.max_deg.tolist()) for arm in arms]
        self.solver = ArmsTracker(joint_set, [a.chain for a in arms], [a.person_side for a in arms],
                                  [a.mirrored for a in arms], settings)
        self.filt = np.full((k, m, 3), math.nan)
        self.prev_out = np.full((k, m + 1), math.nan)
        self.prev_dirs = np.full((2, 2, 3), math.nan)
        self.smoothed = np.empty((k, m))
        self.person = np.array([0 if a.person_side == "left" else 1 for a in arms], dtype=np.int64)
        self.vmax = np.ascontiguousarray(np.array([np.radians(a.chain.max_speed_dps) for a in arms]).reshape(k, m))


def warm_up() -> None:
    """Load (or compile) the live kernels now, with the types the live path uses.

    numba holds the GIL while it loads a compiled function from its cache
    (and for minutes while it compiles one on a fresh machine): done on the
    first live frame, that stalls the engine thread and trips its watchdog.
    It runs when this module is imported, before any engine runs.
    """
    from core.joint_sets import KINECT_V1
    from core.robot import load_profile

    profile = load_profile("bioloid")
    rng = np.random.default_rng(0)
    positions = rng.normal(scale=0.3, size=(len(KINECT_V1.joints), 3))
    for smooth in (True, False):
        live = LiveRetargeter(profile, KINECT_V1, smooth=smooth)
        for t in (0.0, 1.0 / 30.0):
            live.update_list(t, positions)


warm_up()
