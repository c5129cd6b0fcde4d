"""Live path: one skeleton frame at a time -> filtered human angles.

For a single frame, scalar ``math`` on Python floats is several times faster
than numpy (whose per-call overhead dominates 20-joint arrays), so this module
repeats the geometry of :mod:`core.capture.angles` in scalar form. The two are
tested against each other.
"""

from __future__ import annotations

import math
from operator import itemgetter

import numpy as np

from core.capture.angles import PITCH_LOW, PITCH_UNWRAP_HIGH, PITCH_UNWRAP_LOW, torso_roles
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


class LiveAngleTracker:
    """Causal per-frame human angles with glitch rejection and One Euro smoothing.

    Parameters
    ----------
    joint_set : JointSet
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
                 reset_after_s: float = 0.5):
        self.joints = HUMAN_ANGLES
        self._angles = FrameAngles(joint_set)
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
                if k in _PITCH_K:
                    # Pitch: take the turn-equivalent closest to the last value (continuous,
                    # no wrap), but never beyond the range a clip's unwrapped pitch may reach.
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
        return out

    def angles_dict(self, values: np.ndarray | list[float]) -> dict[str, float]:
        """Name -> degrees for one update's result (for ``RobotProfile.retarget_frame``)."""
        return dict(zip(HUMAN_ANGLES, (float(v) for v in values)))


__all__ = ["FrameAngles", "LiveAngleTracker"]
