"""Live path: one skeleton frame at a time -> filtered human angles.

For a single frame, scalar ``math`` on Python floats is several times faster
than numpy (whose per-call overhead dominates 20-joint arrays), so this module
repeats the geometry of :mod:`core.capture.angles` in scalar form. They are
tested against each other. With ``method="chain"`` the arm angles are the
human reference chain's, from the same solver step as the batch path
(:func:`core.capture.chain_track.track_frame`, via :class:`ArmsTracker`, which
also serves :class:`core.capture.live_robot.LiveRetargeter`).
"""

from __future__ import annotations

import math
from operator import itemgetter

import numpy as np

from core.capture import chain_kernel, chain_track
from core.capture.angles import PITCH_LOW, PITCH_UNWRAP_HIGH, PITCH_UNWRAP_LOW, torso_roles
from core.capture.chain import DEFAULT_CHAIN_SETTINGS, HUMAN_CHAINS, ArmChain, ChainSettings
from core.capture.filters import OneEuroFilter
from core.skeleton import JointSet, SkeletonFrame
from core.trajectory import HUMAN_ANGLES

_DEG = 180.0 / math.pi
_N = len(HUMAN_ANGLES)
_NAN_ROW = [math.nan] * _N
_PITCH_K = (HUMAN_ANGLES.index("left_shoulder_pitch"), HUMAN_ANGLES.index("right_shoulder_pitch"))


def _arm(sx, sy, sz, ex, ey, ez, wx, wy, wz, L, U, F, side):
    """Pitch, roll, elbow of one arm from scalar joint coordinates (degrees)."""
    ax, ay, az = ex - sx, ey - sy, ez - sz
    fx, fy, fz = wx - ex, wy - ey, wz - ez
    a_f = ax * F[0] + ay * F[1] + az * F[2]
    a_u = ax * U[0] + ay * U[1] + az * U[2]
    a_out = side * (ax * L[0] + ay * L[1] + az * L[2])
    a_len = math.sqrt(ax * ax + ay * ay + az * az)
    if a_len == 0.0:
        return math.nan, math.nan, math.nan
    s = a_out / a_len
    roll = math.asin(-1.0 if s < -1.0 else 1.0 if s > 1.0 else s) * _DEG
    pitch = math.atan2(a_f, -a_u) * _DEG
    if pitch < PITCH_LOW:
        pitch += 360.0
    cx = ay * fz - az * fy
    cy = az * fx - ax * fz
    cz = ax * fy - ay * fx
    elbow = math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ax * fx + ay * fy + az * fz) * _DEG
    return pitch, roll, elbow


def _elbow(sx, sy, sz, ex, ey, ez, wx, wy, wz):
    """Elbow flexion alone (degrees), NaN when a joint is lost."""
    ax, ay, az = ex - sx, ey - sy, ez - sz
    fx, fy, fz = wx - ex, wy - ey, wz - ez
    cx = ay * fz - az * fy
    cy = az * fx - ax * fz
    cz = ax * fy - ay * fx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ax * fx + ay * fy + az * fz) * _DEG


class FrameAngles:
    """Scalar per-frame angle computation for one joint set (no head yaw: no orientations live).

    Parameters
    ----------
    joint_set : JointSet
    """

    def __init__(self, joint_set: JointSet):
        self.joint_set = joint_set
        ls, rs, top, bottom = torso_roles(joint_set)
        idx = joint_set.canonical_indices()
        # Rows to pull from a frame, in the order the scalar code unpacks them
        # (tolist of the whole small array, then picking, beats fancy indexing).
        self.rows = [ls, rs, top, bottom, idx["left_elbow"], idx["left_wrist"],
                     idx["right_elbow"], idx["right_wrist"]]
        self._pick = itemgetter(*self.rows)

    def __call__(self, positions: np.ndarray) -> list[float]:
        """Angles of one frame.

        Parameters
        ----------
        positions : ndarray, shape (n_joints, 3)

        Returns
        -------
        list of float, length len(HUMAN_ANGLES)
            Degrees; NaN where not computable (``head_yaw`` always NaN).
        """
        (lsx, lsy, lsz), (rsx, rsy, rsz), (tx, ty, tz), (bx, by, bz), \
            (lex, ley, lez), (lwx, lwy, lwz), (rex, rey, rez), (rwx, rwy, rwz) = self._pick(positions.tolist())
        lx, ly, lz = lsx - rsx, lsy - rsy, lsz - rsz
        n = math.sqrt(lx * lx + ly * ly + lz * lz)
        if n > 0.0:  # False for NaN too
            lx, ly, lz = lx / n, ly / n, lz / n
            ux, uy, uz = tx - bx, ty - by, tz - bz
            d = ux * lx + uy * ly + uz * lz
            ux, uy, uz = ux - d * lx, uy - d * ly, uz - d * lz
            n = math.sqrt(ux * ux + uy * uy + uz * uz)
        if not n > 0.0:
            # No torso frame: only the elbows, which need nothing but their own arm.
            row = list(_NAN_ROW)
            row[2] = _elbow(lsx, lsy, lsz, lex, ley, lez, lwx, lwy, lwz)
            row[5] = _elbow(rsx, rsy, rsz, rex, rey, rez, rwx, rwy, rwz)
            return row
        ux, uy, uz = ux / n, uy / n, uz / n
        L = (lx, ly, lz)
        U = (ux, uy, uz)
        F = (ly * uz - lz * uy, lz * ux - lx * uz, lx * uy - ly * ux)
        lp, lr, le = _arm(lsx, lsy, lsz, lex, ley, lez, lwx, lwy, lwz, L, U, F, 1.0)
        rp, rr, re = _arm(rsx, rsy, rsz, rex, rey, rez, rwx, rwy, rwz, L, U, F, -1.0)
        lean = math.atan2(-F[1], U[1]) * _DEG
        return [lp, lr, le, rp, rr, re, math.nan, lean]


class ArmsTracker:
    """Every arm chain of one skeleton, solved per frame in one compiled call (``chain_track.live_frame``).

    The live twin of solving each chain with ``ArmChain.solve_sequence`` on
    :func:`core.capture.chain.arm_directions`: the same step
    (``chain_track.track_frame``) on the same directions.

    Parameters
    ----------
    joint_set : JointSet
    chains : list of ArmChain
        All with the same number of joints (the compiled step's arrays are one size);
        :class:`core.capture.live_robot.LiveRetargeter` keeps one tracker per joint count.
    person : list of str
        The person's arm (``"left"``/``"right"``) that drives each chain.
    mirrored : list of bool
        Reflect the person's left/right for that chain (the mirror mode).
    settings : ChainSettings
    """

    def __init__(self, joint_set: JointSet, chains: list[ArmChain], person: list[str], mirrored: list[bool],
                 settings: ChainSettings = DEFAULT_CHAIN_SETTINGS):
        m = chains[0].n_joints
        if any(c.n_joints != m for c in chains):
            raise ValueError("ArmsTracker needs chains with the same number of joints "
                             f"(got {', '.join(f'{c.name!r}: {c.n_joints}' for c in chains)}): "
                             "keep one tracker per joint count")
        ls, rs, top, bottom = torso_roles(joint_set)
        idx = joint_set.canonical_indices()
        self.chains = chains
        self._rows = np.array([ls, rs, top, bottom, idx["left_elbow"], idx["left_wrist"], idx["right_elbow"],
                               idx["right_wrist"]], dtype=np.int64)
        self._geo = np.ascontiguousarray(np.stack([np.vstack([c.axes, c.upper_rest, c.fore_rest]) for c in chains]))
        self._lim = np.ascontiguousarray(np.stack([np.vstack(c.tracker_args()[4:7]) for c in chains]))
        self._n_upper = np.array([c.n_upper for c in chains], dtype=np.int64)
        self._person = np.array([0 if p == "left" else 1 for p in person], dtype=np.int64)
        self._mirrored = np.array(mirrored, dtype=np.bool_)
        self._params = settings.params()
        k = len(chains)
        self._state = np.zeros((k, 8 + m))
        scratch = [chain_kernel.scratch_arrays(m) for _ in chains]
        self._scratch = tuple(np.ascontiguousarray(np.stack([s[i] for s in scratch])) for i in range(4))
        self._q = np.empty((k, m))
        #: The person's directions of the last frame: (2 sides left/right, upper/forearm, 3).
        self.dirs = np.full((2, 2, 3), math.nan)

    def update(self, t: float, positions: np.ndarray) -> np.ndarray:
        """Joints of every chain, degrees, shape (n_chains, m); NaN where unknown."""
        chain_track.live_frame(np.ascontiguousarray(positions, dtype=np.float64), self._rows, self._geo, self._lim,
                                self._n_upper, self._person, self._mirrored, self._params, float(t), self._state,
                                self._q, *self._scratch, self.dirs)
        return self._q * _DEG


class LiveAngleTracker:
    """Causal per-frame human angles with glitch rejection and One Euro smoothing.

    Parameters
    ----------
    joint_set : JointSet
    method : {"chain", "geometric"}
        Arm angles from the human reference chain (continuous, as the batch
        path) or the paper's per-frame geometry.
    chain_settings : ChainSettings
    min_cutoff, beta, d_cutoff : float
        One Euro settings shared by every angle (degrees, Hz).
    max_jump_deg : float
        An angle further than this from its last accepted sample
        is held for up to ``max_hold`` frames (a tracker glitch); a jump that
        persists longer is accepted as real motion.
    max_hold : int
    reset_after_s : float
        After a gap longer than this (lost frames), the filters restart.

    Attributes
    ----------
    valid : ndarray of bool, shape (n_angles,)
        Whether each angle of the last :meth:`update` is valid.
    held : ndarray of bool, shape (n_angles,)
        Angles of the last update that were held because of a glitch.
    """

    def __init__(self, joint_set: JointSet, min_cutoff: float = 1.5, beta: float = 0.02,
                 d_cutoff: float = 1.0, max_jump_deg: float = 60.0, max_hold: int = 3,
                 reset_after_s: float = 0.5, method: str = "geometric",
                 chain_settings: ChainSettings = DEFAULT_CHAIN_SETTINGS):
        if method not in ("chain", "geometric"):
            raise ValueError(f"unknown angle method {method!r}; choose chain or geometric")
        self.joints = HUMAN_ANGLES
        self.method = method
        self._angles = FrameAngles(joint_set)
        self._chain = None
        if method == "chain":
            self._chain = ArmsTracker(joint_set, [HUMAN_CHAINS["left"], HUMAN_CHAINS["right"]], ["left", "right"],
                                      [False, False], chain_settings)
        self._chain_cols = [[HUMAN_ANGLES.index(j) for j in HUMAN_CHAINS[side].joints] for side in ("left", "right")]
        self._filters = [OneEuroFilter(min_cutoff, beta, d_cutoff) for _ in HUMAN_ANGLES]
        self.max_jump_deg = float(max_jump_deg)
        self.max_hold = int(max_hold)
        self.reset_after_s = float(reset_after_s)
        self._holds = [0] * _N
        self._last_t = [-math.inf] * _N
        self._last_raw = [math.nan] * _N
        self._valid = [False] * _N
        self._held = [False] * _N

    @property
    def valid(self) -> np.ndarray:
        """Bool array, shape (n_angles,): which angles of the last update are valid."""
        return np.array(self._valid)

    @property
    def held(self) -> np.ndarray:
        """Bool array, shape (n_angles,): angles of the last update held because of a glitch."""
        return np.array(self._held)

    def update(self, frame: SkeletonFrame) -> np.ndarray:
        """Filter one frame.

        Parameters
        ----------
        frame : SkeletonFrame

        Returns
        -------
        ndarray, shape (len(HUMAN_ANGLES),)
            Degrees in :data:`HUMAN_ANGLES` order; NaN where invalid (lost
            frame, untracked joint, an angle the source cannot give).
        """
        return np.array(self.update_list(frame.time, frame.positions))

    def update_list(self, t: float, positions: np.ndarray) -> list[float]:
        """:meth:`update` on a bare time and positions array, returning a list (fastest)."""
        raw = self._angles(positions)
        if self._chain is not None:
            q = self._chain.update(t, positions).tolist()
            for arm, cols in enumerate(self._chain_cols):
                for k, c in enumerate(cols):
                    raw[c] = q[arm][k]
        out = [math.nan] * _N
        valid = [False] * _N
        held = [False] * _N
        filters, holds, last_t, last_raw = self._filters, self._holds, self._last_t, self._last_raw
        for k in range(_N):
            x = raw[k]
            if x != x:
                continue
            flt = filters[k]
            prev = last_raw[k]
            if t - last_t[k] > self.reset_after_s:
                flt.reset()
                holds[k] = 0
            else:
                if k in _PITCH_K and self._chain is None:
                    # Pitch: take the turn-equivalent closest to the last value (continuous,
                    # no wrap), but never beyond the range a clip's unwrapped pitch may reach.
                    # (The chain's pitch is continuous already.)
                    x += 360.0 * round((prev - x) / 360.0)
                    if not PITCH_UNWRAP_LOW <= x < PITCH_UNWRAP_HIGH:
                        x = raw[k]
                if abs(x - prev) > self.max_jump_deg:
                    if holds[k] < self.max_hold:
                        holds[k] += 1
                        out[k] = flt.value
                        valid[k] = True
                        held[k] = True
                        continue
                    flt.reset()  # the jump persisted: it is real motion, restart from it
            holds[k] = 0
            last_t[k] = t
            last_raw[k] = x
            out[k] = flt(t, x)
            valid[k] = True
        self._valid = valid
        self._held = held
        if self._chain is not None:
            for k in _PITCH_K:  # named in the clip range by whole turns, as the batch path does
                x = out[k]
                if x >= PITCH_UNWRAP_HIGH:
                    out[k] = x - 360.0 * math.ceil((x - PITCH_UNWRAP_HIGH + 1e-9) / 360.0)
                elif x < PITCH_UNWRAP_LOW:
                    out[k] = x + 360.0 * math.ceil((PITCH_UNWRAP_LOW - x) / 360.0)
        return out

    def angles_dict(self, values: np.ndarray | list[float]) -> dict[str, float]:
        """Name -> degrees for one update's result (for ``RobotProfile.retarget_frame``)."""
        return dict(zip(HUMAN_ANGLES, (float(v) for v in values)))


__all__ = ["FrameAngles", "LiveAngleTracker"]
