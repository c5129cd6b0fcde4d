"""A robot's arm chains, read from its profile and its MuJoCo model, and retargeting onto them.

The profile's ``[retarget]`` table names, per arm, the joints from the
shoulder to the elbow and the MJCF site at the wrist; everything else comes
from the model at its zero pose (MuJoCo's own kinematics, so any MJCF
orientation syntax works): each joint's axis, the upper arm (from the anchor
of the last shoulder joint to the elbow joint's anchor), the forearm (from
the elbow's anchor to the wrist site), all in the torso body's frame turned
to (forward, left, up) by the profile's ``forward``/``left``/``up`` axes.
The limits are the profile's (a test checks the model has the same). Nothing
about the Bioloid is assumed here.

Which person's arm drives which robot arm follows ``retarget_mode``:
``direct`` drives the robot's right arm with the person's right arm;
``mirror`` with their left, reflected (the robot faces the puppeteer).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from core.errors import ProfileError

if TYPE_CHECKING:  # the chain module loads numba: imported where used
    from core.capture.chain import ArmChain
    from core.trajectory import JointTrajectory

_AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}
#: Reflection of (forward, left, up) components for the mirror mode.
MIRROR = np.array([1.0, -1.0, 1.0])
#: A joint "at a limit" is within this of it (degrees).
LIMIT_TOLERANCE_DEG = 0.05
#: Axes closer than this to parallel (degrees, either way along the line) cannot work as two
#: independent joints: two shoulder axes, or the elbow axis and the forearm, are refused.
MIN_AXIS_ANGLE_DEG = 10.0


@dataclass(frozen=True)
class ArmSpec:
    """One ``[[retarget.arms]]`` entry of a profile.

    Attributes
    ----------
    side : str
        The robot's arm, ``"left"`` or ``"right"``.
    joints : tuple of str
        Profile joints from the shoulder to the elbow (the last one).
    wrist_site : str
        MJCF site at the wrist.
    """

    side: str
    joints: tuple[str, ...]
    wrist_site: str


@dataclass(frozen=True)
class RobotArm:
    """A robot arm ready to solve: its chain, its joints' columns, the person's arm that drives it."""

    chain: "ArmChain"  # core.capture.chain, imported where used: it loads numba
    columns: tuple[int, ...]
    person_side: str
    mirrored: bool

    def person_directions(self, directions: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """The driving arm's (upper, fore) directions, reflected in the mirror mode."""
        up, fore = directions[self.person_side]
        if self.mirrored:
            return up * MIRROR, fore * MIRROR
        return up, fore


def parse_retarget_table(table: object, joint_names: tuple[str, ...],
                         where: str) -> tuple[str, tuple[str, str, str, str], tuple[ArmSpec, ...]]:
    """Validate a profile's ``[retarget]`` table (no model needed).

    Returns
    -------
    method : str
        ``"chain"`` or ``"geometric"``.
    torso_frame : tuple of str
        (torso body, forward axis, left axis, up axis), e.g. ``("torso", "+x", "+y", "+z")``.
    arms : tuple of ArmSpec

    Raises
    ------
    ProfileError
        Naming the field.
    """
    w = f"{where}: [retarget]"
    if not isinstance(table, dict):
        raise ProfileError(f"{w} must be a table")
    known = {"method", "torso_body", "forward", "left", "up", "arms"}
    unknown = set(table) - known
    if unknown:
        raise ProfileError(f"{w}: unknown field(s) {', '.join(sorted(unknown))}")
    method = table.get("method", "chain")
    if method not in ("chain", "geometric"):
        raise ProfileError(f"{w}: field 'method' must be 'chain' or 'geometric', got {method!r}")
    frame = {"method": method, "torso_body": table.get("torso_body", "torso"),
             "forward": table.get("forward", "+x"), "left": table.get("left", "+y"), "up": table.get("up", "+z")}
    if not isinstance(frame["torso_body"], str):
        raise ProfileError(f"{w}: field 'torso_body' must be a body name")
    for key in ("forward", "left", "up"):
        if frame[key] not in _AXES:
            raise ProfileError(f"{w}: field {key!r} must be one of {', '.join(_AXES)}, got {frame[key]!r}")
    if len({_AXES[frame[k]][0] for k in ("forward", "left", "up")}) != 3:
        raise ProfileError(f"{w}: forward, left and up must be three different axes")
    arms_raw = table.get("arms", [])
    if not isinstance(arms_raw, list):
        raise ProfileError(f"{w}: 'arms' must be a list of [[retarget.arms]] tables")
    arms: list[ArmSpec] = []
    used: set[str] = set()
    for i, arm in enumerate(arms_raw):
        aw = f"{where}: retarget.arms[{i}]"
        if not isinstance(arm, dict) or set(arm) - {"side", "joints", "wrist_site"}:
            raise ProfileError(f"{aw}: fields are side, joints and wrist_site")
        side, joints, site = arm.get("side"), arm.get("joints"), arm.get("wrist_site")
        if side not in ("left", "right") or side in {a.side for a in arms}:
            raise ProfileError(f"{aw}: field 'side' must be 'left' or 'right', once each; got {side!r}")
        if not isinstance(joints, list) or len(joints) < 2 or not all(isinstance(j, str) for j in joints):
            raise ProfileError(f"{aw}: field 'joints' must list the shoulder joints and then the elbow (2 or more)")
        for j in joints:
            if j not in joint_names:
                raise ProfileError(f"{aw}: joint {j!r} is not a joint of this profile")
            if j in used:
                raise ProfileError(f"{aw}: joint {j!r} is in two arms")
            used.add(j)
        if not isinstance(site, str) or not site:
            raise ProfileError(f"{aw}: field 'wrist_site' must name the MJCF site at the wrist")
        arms.append(ArmSpec(side=side, joints=tuple(joints), wrist_site=site))
    if method == "chain" and not arms:
        raise ProfileError(f"{w}: method 'chain' needs at least one [[retarget.arms]] entry")
    return method, (frame["torso_body"], frame["forward"], frame["left"], frame["up"]), tuple(arms)


# Per profile object: the live path asks once per tracker frame, and building the arms
# (the MJCF path's existence, the chain lookup) cost ~0.6 ms a frame. Keyed by id with a
# weak reference, so a profile that is gone (and its id reused) is never mistaken.
_ARMS_OF: dict[int, tuple] = {}


def robot_arms(profile) -> tuple[RobotArm, ...]:
    """The profile's arms, built once per profile object (see :func:`build_robot_arms`)."""
    hit = _ARMS_OF.get(id(profile))
    if hit is not None and hit[0]() is profile:
        return hit[1]
    arms = build_robot_arms(profile)
    try:
        _ARMS_OF[id(profile)] = (weakref.ref(profile), arms)
    except TypeError:            # not weak-referenceable: not cached
        pass
    return arms


def build_robot_arms(profile) -> tuple[RobotArm, ...]:
    """The profile's arms as solvable chains (read from its MJCF once per profile file and mode).

    Raises
    ------
    ProfileError
        The profile has arms but no model, or the model lacks a named joint,
        body or site, or the joints do not form a chain, or they cannot aim
        the arm: two shoulder axes within :data:`MIN_AXIS_ANGLE_DEG` of
        parallel, or shoulder joints that otherwise turn the upper arm about
        one line only (:func:`shoulder_spread`), or the elbow axis that close
        to the forearm (the elbow bends nothing).
    """
    if not profile.arms:
        return ()
    path = profile.mjcf_path()
    if path is None:
        raise ProfileError(f"{profile.path or profile.name}: [retarget] arms need [robot] mjcf (the MuJoCo model)")
    chains = _chains_from_model(profile, str(path))
    out = []
    for spec, chain in zip(profile.arms, chains):
        mirrored = profile.retarget_mode == "mirror"
        person = ("left" if spec.side == "right" else "right") if mirrored else spec.side
        out.append(RobotArm(chain=chain, columns=tuple(profile.joint_names.index(j) for j in spec.joints),
                            person_side=person, mirrored=mirrored))
    return tuple(out)


def _chains_from_model(profile, path: str) -> tuple:
    key = (path, profile.path, profile.arms, profile.torso_frame,
           tuple((j.name, j.min_deg, j.max_deg, j.max_speed_dps) for j in profile.joints))
    return _read_chains(key, profile)


#: Chains already read, by (model path, profile path, arms, frame, limits): a model is read once.
_CACHE: dict = {}


def _read_chains(key, profile) -> tuple:
    if key in _CACHE:
        return _CACHE[key]
    from core.capture.chain import ArmChain
    from core.io.mujoco_model import load_model, mujoco

    model = load_model(profile)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # qpos0: every hinge at 0, the profile's rest frame
    where = f"{profile.path or profile.name} / {key[0]}"
    body_name, forward, left, up = profile.torso_frame
    frame = {"torso_body": body_name, "forward": forward, "left": left, "up": up}
    body = model.body(frame["torso_body"]) if _has(model, mujoco.mjtObj.mjOBJ_BODY, frame["torso_body"]) else None
    if body is None:
        raise ProfileError(f"{where}: [retarget] torso_body {frame['torso_body']!r} is not a body of the model")
    torso = data.xmat[body.id].reshape(3, 3)  # columns: the body's axes in the world
    turn = np.zeros((3, 3))  # world vector -> (forward, left, up)
    for row, name in enumerate(("forward", "left", "up")):
        axis, sign = _AXES[frame[name]]
        turn[row] = sign * torso[:, axis]

    chains = []
    for spec in profile.arms:
        ids = []
        for j in spec.joints:
            if not _has(model, mujoco.mjtObj.mjOBJ_JOINT, j):
                raise ProfileError(f"{where}: arm {spec.side!r}: joint {j!r} is not in the model")
            ids.append(model.joint(j).id)
        bodies = [int(model.jnt_bodyid[i]) for i in ids]
        for parent, child in zip(bodies, bodies[1:]):
            if not _descends(model, child, parent):
                raise ProfileError(f"{where}: arm {spec.side!r}: the joints do not form a chain from the shoulder "
                                   f"to the elbow (body {model.body(child).name!r} is not below {model.body(parent).name!r})")
        if not _has(model, mujoco.mjtObj.mjOBJ_SITE, spec.wrist_site):
            raise ProfileError(f"{where}: arm {spec.side!r}: wrist_site {spec.wrist_site!r} is not a site of the model")
        site = model.site(spec.wrist_site)
        if not _descends(model, int(model.site_bodyid[site.id]), bodies[-1]):
            raise ProfileError(f"{where}: arm {spec.side!r}: wrist_site {spec.wrist_site!r} does not move with the elbow")
        axes = np.array([turn @ data.xaxis[i] for i in ids])
        shoulder, elbow = data.xanchor[ids[-2]], data.xanchor[ids[-1]]
        upper = turn @ (elbow - shoulder)
        fore = turn @ (data.site_xpos[site.id] - elbow)
        if np.linalg.norm(upper) < 1e-6 or np.linalg.norm(fore) < 1e-6:
            raise ProfileError(f"{where}: arm {spec.side!r}: the upper arm or forearm has no length in the model")
        _check_axes(where, spec, axes, upper, fore)
        specs = [profile.joint(j) for j in spec.joints]
        chains.append(ArmChain(name=spec.side, joints=spec.joints, axes=axes, upper_rest=upper, fore_rest=fore,
                               n_upper=len(ids) - 1, min_deg=np.array([s.min_deg for s in specs]),
                               max_deg=np.array([s.max_deg for s in specs]),
                               max_speed_dps=np.array([s.max_speed_dps for s in specs])))
    _CACHE[key] = tuple(chains)
    return _CACHE[key]


def _line_angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    """Angle between the lines along ``u`` and ``v`` (0..90 degrees; an axis turns either way)."""
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v)), abs(float(u @ v)))))


def _rotate_many(v: np.ndarray, k: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation of vectors ``v`` (n, 3) about unit axes ``k`` (n, 3) by ``q`` (n,) radians."""
    c, s = np.cos(q)[:, None], np.sin(q)[:, None]
    return v * c + np.cross(k, v) * s + k * np.sum(k * v, axis=1, keepdims=True) * (1.0 - c)


def shoulder_spread(axes: np.ndarray, upper: np.ndarray, n_poses: int = 256) -> float:
    """How well the shoulder joints can point the upper arm both ways: 0 (one way only) .. 1.

    The most, over shoulder poses (full turns, limits aside; a fixed sample),
    of ``|u . (w_i x w_j)|`` over pairs of shoulder joints: ``w`` their axes
    and ``u`` the upper arm at that pose. It is 0 for a shoulder whose joints
    turn the upper arm about one line only: two parallel axes, or an axis along
    the upper arm below the other one (a twist); for two joints it is at most
    the sine of the angle between their axes. A yaw joint that the hanging arm
    lies along at the zero pose is fine: the arm leaves that line once the
    next joint turns it.
    """
    axes = np.asarray(axes, dtype=np.float64)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    n_s = axes.shape[0]
    if n_s < 2:
        return 0.0  # one axis turns the upper arm one way only
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(n_poses, n_s))
    q[0] = 0.0  # the zero pose among them
    # World axes of the joints at each pose: (R_0 ... R_{i-1}) k_i; the upper arm: (R_0 ... R_{n-1}) u0.
    world = np.empty((n_poses, n_s, 3))
    for i in range(n_s):
        w = np.broadcast_to(axes[i], (n_poses, 3)).copy()
        for j in range(i - 1, -1, -1):
            w = _rotate_many(w, np.broadcast_to(axes[j], (n_poses, 3)), q[:, j])
        world[:, i] = w
    u = np.broadcast_to(upper / np.linalg.norm(upper), (n_poses, 3)).copy()
    for j in range(n_s - 1, -1, -1):
        u = _rotate_many(u, np.broadcast_to(axes[j], (n_poses, 3)), q[:, j])
    best = 0.0
    for i in range(n_s):
        for j in range(i + 1, n_s):
            best = max(best, float(np.max(np.abs(np.sum(u * np.cross(world[:, i], world[:, j]), axis=1)))))
    return min(best, 1.0)


def _check_axes(where: str, spec: ArmSpec, axes: np.ndarray, upper: np.ndarray, fore: np.ndarray) -> None:
    """Refuse an arm whose joints cannot aim it: a shoulder that turns the upper arm one way only,
    or an elbow turning about the forearm itself (so the forearm never moves).

    ``axes`` (m, 3), ``upper``/``fore`` the zero pose's segments, all in the torso frame.
    """
    limit = MIN_AXIS_ANGLE_DEG
    aw = f"{where}: arm {spec.side!r}"
    shoulder = spec.joints[:-1]
    # One shoulder joint swings the upper arm in a plane by design (a planar arm): nothing to check.
    if len(shoulder) > 1 and shoulder_spread(axes[:-1], upper) < np.sin(np.radians(limit)):
        angle, a, b = min((_line_angle_deg(axes[i], axes[j]), shoulder[i], shoulder[j])
                          for i in range(len(shoulder)) for j in range(i + 1, len(shoulder)))
        if angle < limit:
            raise ProfileError(f"{aw}: the axes of shoulder joints {a!r} and {b!r} are {angle:.1f} degrees from "
                               f"parallel at the zero pose (less than {limit:g}): they turn the upper arm the same "
                               "way, so the shoulder cannot point it; check the joints' axis in the model")
        along = min((_line_angle_deg(axes[i], upper), shoulder[i]) for i in range(len(shoulder)))
        raise ProfileError(f"{aw}: shoulder joints {', '.join(map(repr, shoulder))} turn the upper arm about one "
                           f"line only (joint {along[1]!r} is {along[0]:.1f} degrees from the upper arm at the "
                           "zero pose): the shoulder cannot point it; check the joints' axis in the model")
    angle = _line_angle_deg(axes[-1], fore)
    if angle < limit:
        raise ProfileError(f"{aw}: the axis of elbow joint {spec.joints[-1]!r} is {angle:.1f} degrees from the "
                           f"forearm at the zero pose (less than {limit:g}): it turns the forearm about itself, "
                           "so the elbow cannot bend the arm; check the joint's axis in the model")


def _has(model, kind, name: str) -> bool:
    from core.io.mujoco_model import mujoco

    return mujoco.mj_name2id(model, kind, name) >= 0


def _descends(model, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return body == ancestor


# --- retargeting human angles -------------------------------------------------------------

def _human_arm(human_angles: np.ndarray, names, side: str):
    """(n, 3) pitch/roll/elbow columns of one side, NaN where a name is absent."""
    from core.capture.chain import HUMAN_CHAINS

    cols = []
    for joint in HUMAN_CHAINS[side].joints:
        cols.append(human_angles[:, names.index(joint)] if joint in names else np.full(len(human_angles), np.nan))
    return np.stack(cols, axis=1)


def seeds_in_limits(values: np.ndarray, chain: "ArmChain") -> np.ndarray:
    """Starting joints (n, m) from angle-by-angle values: a whole turn toward the limits, NaN -> 0."""
    lo = np.where(np.isfinite(chain.min_deg), chain.min_deg, -180.0)
    hi = np.where(np.isfinite(chain.max_deg), chain.max_deg, 180.0)
    v = np.where(np.isfinite(values), values, 0.0)
    mid = 0.5 * (lo + hi)
    v = v - 360.0 * np.round((v - mid) / 360.0)
    return np.clip(v, lo, hi)


def retarget_arms(profile, human: "JointTrajectory", out: np.ndarray, valid: np.ndarray,
                  repaired: np.ndarray) -> dict[str, list[list[int]]]:
    """Fill the arm columns of ``out`` (n, n_joints) by solving each arm chain on stored human angles.

    The human reference chain's directions of the driving arm (mirrored in
    the mirror mode) are the targets; each frame starts from the
    angle-by-angle mapping already in ``out`` (see :func:`retarget_arms_frame`).

    Returns
    -------
    dict
        Joint -> ``[[start, stop], ...]`` frame runs where the solution sat at one of its limits.
    """
    from core.capture.chain import HUMAN_CHAINS

    at_limit = np.zeros(out.shape, dtype=bool)
    names = list(human.joints)
    for arm in robot_arms(profile):
        cols = [names.index(j) for j in HUMAN_CHAINS[arm.person_side].joints if j in names]
        if len(cols) < len(HUMAN_CHAINS[arm.person_side].joints):
            continue  # an arm without all its human angles keeps the angle-by-angle mapping
        q_h = _human_arm(human.angles, names, arm.person_side)
        ok = np.isfinite(q_h).all(axis=1) & human.valid[:, cols].all(axis=1)
        up, fore = HUMAN_CHAINS[arm.person_side].forward(np.where(ok[:, None], q_h, 0.0))
        up, fore = (up * MIRROR, fore * MIRROR) if arm.mirrored else (up, fore)
        up[~ok] = np.nan
        # Each frame from its angle-by-angle seed, as retarget_frame does live: the human
        # angles carry the continuity, so batch and live give the same joints.
        seeds = seeds_in_limits(out[:, list(arm.columns)], arm.chain)
        q, _ = arm.chain.solve_frames(up, fore, seeds)
        # Frames without all three human angles keep the angle-by-angle mapping (and its validity).
        for k, col in enumerate(arm.columns):
            out[:, col] = np.where(ok, q[:, k], out[:, col])
            valid[:, col] |= ok
            repaired[:, col] = np.where(ok, human.repaired[:, cols].any(axis=1), repaired[:, col])
            with np.errstate(invalid="ignore"):
                at_limit[:, col] = ok & ((q[:, k] <= arm.chain.min_deg[k] + LIMIT_TOLERANCE_DEG)
                                         | (q[:, k] >= arm.chain.max_deg[k] - LIMIT_TOLERANCE_DEG))
    return limit_runs(at_limit, profile.joint_names)


def retarget_arms_frame(profile, human_angles: dict[str, float], out: np.ndarray) -> None:
    """:func:`retarget_arms` for one frame, started from the angle-by-angle mapping in ``out`` (n_joints,)."""
    from core.capture.chain import HUMAN_CHAINS

    for arm in robot_arms(profile):
        chain_h = HUMAN_CHAINS[arm.person_side]
        if not all(j in human_angles for j in chain_h.joints):
            continue  # as retarget_arms: the angle-by-angle mapping stands
        q_h = np.array([[human_angles.get(j, np.nan) for j in chain_h.joints]])
        if not np.isfinite(q_h).all():
            continue  # as retarget_arms: the angle-by-angle mapping stands
        up, fore = chain_h.forward(q_h)
        if arm.mirrored:
            up, fore = up * MIRROR, fore * MIRROR
        seeds = seeds_in_limits(out[list(arm.columns)][None], arm.chain)
        q, _ = arm.chain.solve_frames(up, fore, seeds)
        out[list(arm.columns)] = q[0]


def limit_runs(mask: np.ndarray, names) -> dict[str, list[list[int]]]:
    """Per joint, the ``[start, stop)`` frame runs where ``mask`` (n, n_joints) is True (JSON-safe)."""
    out: dict[str, list[list[int]]] = {}
    for k in np.flatnonzero(mask.any(axis=0)):
        col = np.concatenate(([False], mask[:, k], [False]))
        edges = np.flatnonzero(col[1:] != col[:-1])
        out[names[k]] = [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2])]
    return out
