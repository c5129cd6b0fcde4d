"""Arm chains: the person's arm directions in the torso frame, and joint angles that match them.

An :class:`ArmChain` is a serial arm (shoulder joints, then the elbow) given
by its joint axes and the upper-arm and forearm directions at its zero pose,
all in a torso frame written as (forward, left, up) components. Solving a
chain (:mod:`core.capture.chain_kernel`) finds the joints whose upper-arm and
forearm directions match the person's in the least-squares sense, inside the
joint limits, continuous from frame to frame.

Two kinds of chain are solved:

* the **human reference chain** (:data:`HUMAN_CHAINS`), whose joints are the
  human angles of :data:`core.trajectory.HUMAN_ANGLES`: pitch about ``-L``
  (forward +), roll about ``+F`` for the left arm and ``-F`` for the right
  (away from the body +), elbow about ``-L`` after them (flexion +), the arm
  hanging (``-U``) at zero; roll within +-90 and the elbow within 0..180, the
  pitch free (kept continuous). This is the chain the README's angle
  conventions describe, so a clip's human angles are its solution;
* a **robot's chains**, read from its profile and MJCF
  (:mod:`core.robot_chain`), which retargeting solves against the
  directions of the human chain.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.capture import chain_kernel, chain_solve, chain_track
from core.capture.angles import torso_frames
from core.skeleton import JointSet

#: Unit vectors of the torso frame in (forward, left, up) components.
FORWARD, LEFT, UP = np.eye(3)


@dataclass(frozen=True)
class ChainSettings:
    """How the chain solver trades fit for continuity (see :func:`chain_track.track_frame`).

    Attributes
    ----------
    stiffness_s : float
        Cost of a joint step: ``stiffness_s / dt * step^2`` (radians, seconds)
        against the squared direction error ``|a - a*|^2 + |f - f*|^2``; in
        time, a lag of ``stiffness_s / c`` for a joint whose directions change
        by ``sqrt(c)`` per radian: about 1 ms for a joint that moves the arm
        one for one, 0.2 s for the shoulder pitch with the arm straight and 5
        degrees from straight out sideways (where the pitch is barely
        observable and would otherwise swing with the noise); the same at any
        frame rate. Among equivalent solutions it picks the nearest.
    refit : float
        Direction cost of the continued solution above which fresh analytic
        starts are tried (0.3 is about 22 degrees on each segment).
    reset_s : float
        After this long without a valid frame the chain starts afresh.
    speed_ratio : float
        A joint may move at most this many times the angle the person's upper
        arm or forearm turned in the same frame ...
    catch_up_dps : float
        ... or at this speed (degrees per second), whichever is more. Half an
        AX-12A's no-load speed: where the fit jumps while the arm barely
        moves, the robot follows at a speed it has in hand.
    upper_weight : float
        Weight of the upper arm's squared direction error against the
        forearm's (the cost is normalised so that equal errors on both
        segments cost what they cost at weight 1). 2: what matching the
        elbow's and the hand's positions counts (an upper-arm error moves
        both, a forearm error the hand only). At 1 a 3-joint arm, which has
        no upper-arm twist, swings its whole upper arm to aim the forearm
        when the person waves the forearm alone, and jumps between two such
        compromises during a raise (``docs/angles.md``).
    """

    stiffness_s: float = 0.0017
    refit: float = 0.3
    reset_s: float = 0.5
    speed_ratio: float = 2.0
    catch_up_dps: float = 177.0
    upper_weight: float = 2.0

    @property
    def upper_share(self) -> float:
        """The upper arm's share of 2 in the kernels' direction cost (:func:`upper_share`)."""
        return upper_share(self.upper_weight)

    def params(self) -> np.ndarray:
        """The kernel's settings array (``chain_track.PARAM_*``)."""
        return np.array([self.stiffness_s, 1.0 / 30.0, self.reset_s, self.refit, self.speed_ratio,
                         np.radians(self.catch_up_dps), self.upper_share])


def upper_share(upper_weight: float) -> float:
    """The kernels' normalised upper-arm weight: ``2 w / (w + 1)`` (the forearm's is 2 minus it)."""
    return 2.0 * float(upper_weight) / (float(upper_weight) + 1.0)


DEFAULT_CHAIN_SETTINGS = ChainSettings()


@dataclass(frozen=True)
class ArmChain:
    """A serial arm in a torso frame (forward, left, up components).

    Attributes
    ----------
    name : str
        ``"left"`` / ``"right"`` (the arm's own side).
    joints : tuple of str
        Joint names, base to tip; the last ``len(joints) - n_upper`` turn only the forearm.
    axes : ndarray, shape (m, 3)
        Unit joint axes at the zero pose.
    upper_rest, fore_rest : ndarray, shape (3,)
        Unit upper-arm and forearm directions at the zero pose.
    n_upper : int
        Joints that turn the upper arm.
    min_deg, max_deg : ndarray, shape (m,)
        Limits; ``-inf``/``inf`` for a joint without limits.
    max_speed_dps : ndarray, shape (m,), optional
        Speed limits, degrees per second (default: none).
    """

    name: str
    joints: tuple[str, ...]
    axes: np.ndarray
    upper_rest: np.ndarray
    fore_rest: np.ndarray
    n_upper: int
    min_deg: np.ndarray
    max_deg: np.ndarray
    max_speed_dps: np.ndarray | None = None
    _lo: np.ndarray = field(init=False, repr=False, compare=False)
    _hi: np.ndarray = field(init=False, repr=False, compare=False)
    _vmax: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        def unit(v):
            v = np.asarray(v, dtype=np.float64)
            return np.ascontiguousarray(v / np.linalg.norm(v, axis=-1, keepdims=True))

        object.__setattr__(self, "axes", unit(self.axes).reshape(-1, 3))
        object.__setattr__(self, "upper_rest", unit(self.upper_rest))
        object.__setattr__(self, "fore_rest", unit(self.fore_rest))
        lo = np.asarray(self.min_deg, dtype=np.float64)
        hi = np.asarray(self.max_deg, dtype=np.float64)
        object.__setattr__(self, "min_deg", lo)
        object.__setattr__(self, "max_deg", hi)
        object.__setattr__(self, "_lo", np.where(np.isfinite(lo), np.radians(lo), -np.inf))
        object.__setattr__(self, "_hi", np.where(np.isfinite(hi), np.radians(hi), np.inf))
        speed = np.full(len(lo), np.inf) if self.max_speed_dps is None else np.asarray(self.max_speed_dps, float)
        object.__setattr__(self, "max_speed_dps", speed)
        object.__setattr__(self, "_vmax", np.radians(speed))
        if not (len(self.joints) == len(self.axes) == len(lo) == len(hi)) or not 1 <= self.n_upper < len(self.joints):
            raise ValueError(f"arm chain {self.name!r}: joints, axes and limits disagree")

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def forward(self, q_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Upper-arm and forearm unit directions, shape (n, 3) each, from joints (n, m) in degrees."""
        return chain_kernel.forward(self.axes, self.upper_rest, self.fore_rest, self.n_upper,
                                    np.radians(np.atleast_2d(q_deg)))

    def solve_sequence(self, ups: np.ndarray, fores: np.ndarray, times: np.ndarray,
                       clip_start: np.ndarray | None = None,
                       settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> tuple[np.ndarray, np.ndarray]:
        """Joints frame after frame, each from the last (see :mod:`core.capture.chain_kernel`).

        Parameters
        ----------
        ups, fores : ndarray, shape (n, 3)
            The person's unit directions (NaN rows where unknown).
        times : ndarray, shape (n,)
            Seconds.
        clip_start : ndarray of bool, shape (n,), optional
            First frame of each clip stacked in the arrays (the chain restarts there).
        settings : ChainSettings

        Returns
        -------
        q_deg : ndarray, shape (n, m)
            NaN where the upper arm is unknown (the forearm joints also where the forearm is).
        cost : ndarray, shape (n,)
            Squared direction error of each frame's solution.
        """
        n = ups.shape[0]
        starts = np.zeros(n, dtype=bool) if clip_start is None else np.asarray(clip_start, dtype=bool).copy()
        if n:
            starts[0] = True
        q = np.empty((n, self.n_joints))
        cost = np.empty(n)
        chain_track.solve_sequence(self.axes, self.upper_rest, self.fore_rest, self.n_upper, self._lo, self._hi,
                                    self._vmax, _c3(ups), _c3(fores), np.ascontiguousarray(times, dtype=np.float64), starts,
                                    settings.params(), q, cost)
        return np.degrees(q), cost

    def solve_frames(self, ups: np.ndarray, fores: np.ndarray, seeds_deg: np.ndarray, refit: float = 0.3,
                     margin: float = 0.01, upper_weight: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Joints of each frame on its own, started from ``seeds_deg`` (n, m); see ``solve_independent``.

        ``upper_weight``: :attr:`ChainSettings.upper_weight` (None: the default settings').
        """
        share = DEFAULT_CHAIN_SETTINGS.upper_share if upper_weight is None else upper_share(upper_weight)
        n = ups.shape[0]
        q = np.empty((n, self.n_joints))
        cost = np.empty(n)
        chain_solve.solve_independent(self.axes, self.upper_rest, self.fore_rest, self.n_upper, self._lo, self._hi,
                                       _c3(ups), _c3(fores), np.ascontiguousarray(np.radians(seeds_deg)),
                                       float(refit), float(margin), share, q, cost)
        return np.degrees(q), cost

    def tracker_args(self) -> tuple:
        """(axes, upper_rest, fore_rest, n_upper, lo, hi, vmax) in radians, for :func:`chain_track.track_frame`."""
        return self.axes, self.upper_rest, self.fore_rest, self.n_upper, self._lo, self._hi, self._vmax


def _c3(v: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=np.float64).reshape(-1, 3)


def _human_chain(side: str) -> ArmChain:
    out = 1.0 if side == "left" else -1.0
    return ArmChain(
        name=side,
        joints=(f"{side}_shoulder_pitch", f"{side}_shoulder_roll", f"{side}_elbow"),
        axes=np.array([-LEFT, out * FORWARD, -LEFT]),
        upper_rest=-UP, fore_rest=-UP, n_upper=2,
        min_deg=np.array([-np.inf, -90.0, 0.0]), max_deg=np.array([np.inf, 90.0, 180.0]))


#: The human reference chains, per side (see the module docstring).
HUMAN_CHAINS: dict[str, ArmChain] = {side: _human_chain(side) for side in ("left", "right")}


def arm_directions(positions: np.ndarray, joint_set: JointSet) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The person's unit upper-arm and forearm directions in the torso frame.

    Parameters
    ----------
    positions : ndarray, shape (n_frames, n_joints, 3)
    joint_set : JointSet

    Returns
    -------
    dict
        ``{"left": (upper, fore), "right": (upper, fore)}``, each ndarray of
        shape (n_frames, 3) in (forward, left, up) components; NaN where a
        joint or the torso frame is lost.
    """
    positions = np.asarray(positions, dtype=np.float64)
    idx = joint_set.canonical_indices()
    L, U, F = torso_frames(positions, joint_set)
    basis = np.stack([F, L, U], axis=1)  # (n, 3 axes, 3 coordinates)
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for side in ("left", "right"):
            sh = positions[:, idx[f"{side}_shoulder"]]
            el = positions[:, idx[f"{side}_elbow"]]
            wr = positions[:, idx[f"{side}_wrist"]]
            pair = []
            for v in (el - sh, wr - el):
                local = np.einsum("nij,nj->ni", basis, v)
                pair.append(local / np.linalg.norm(local, axis=1, keepdims=True))
            out[side] = (pair[0], pair[1])
    return out


def limb_turn(up: np.ndarray, fore: np.ndarray) -> np.ndarray:
    """Per frame, the larger angle (radians) the upper arm or forearm turned since the previous frame.

    Parameters
    ----------
    up, fore : ndarray, shape (n, 3)

    Returns
    -------
    ndarray, shape (n,)
        NaN at the first frame and where the upper arm is unknown; the forearm
        counts where it is known.
    """
    out = np.full(up.shape[0], np.nan)
    if up.shape[0] > 1:
        with np.errstate(invalid="ignore"):
            a = np.radians(direction_error_deg(up[1:], up[:-1]))
            f = np.radians(direction_error_deg(fore[1:], fore[:-1]))
        out[1:] = np.where(np.isfinite(f), np.fmax(a, f), a)
    return out


def limit_speed(q_deg: np.ndarray, chain: ArmChain, up: np.ndarray, fore: np.ndarray, times: np.ndarray,
                clip_start: np.ndarray | None = None,
                settings: ChainSettings = DEFAULT_CHAIN_SETTINGS) -> np.ndarray:
    """The solver's speed bound applied to a finished series (see ``chain_track.limit_speed``).

    Parameters
    ----------
    q_deg : ndarray, shape (n, m)
    chain : ArmChain
        For its speed limits.
    up, fore : ndarray, shape (n, 3)
        The driving arm's directions (the solver's targets).
    times : ndarray, shape (n,)
    clip_start : ndarray of bool, shape (n,), optional

    Returns
    -------
    ndarray, shape (n, m), degrees
    """
    n = q_deg.shape[0]
    starts = np.zeros(n, dtype=bool) if clip_start is None else np.asarray(clip_start, dtype=bool).copy()
    if n:
        starts[0] = True
    out = np.empty(q_deg.shape)
    chain_track.limit_speed(np.ascontiguousarray(np.radians(q_deg)), limb_turn(up, fore),
                             np.ascontiguousarray(times, dtype=np.float64), starts, float(settings.speed_ratio),
                             float(np.radians(settings.catch_up_dps)), chain._vmax, out)
    return np.degrees(out)


def direction_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors, degrees, shape (n,) (NaN where either is NaN)."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.degrees(np.arctan2(cross, np.sum(a * b, axis=-1)))


def warm_up() -> None:
    """Load (or compile) the batch kernels now, with the types the product passes.

    numba holds the GIL while it loads a compiled function from its cache (and
    for minutes while it compiles one on a fresh machine). Done lazily inside
    a worker while a playback engine runs, that stalls the engine thread past
    its watchdog, which switches the torque off; so this runs at import.
    """
    chain = HUMAN_CHAINS["left"]
    up, fore = chain.forward(np.array([[10.0, 20.0, 30.0], [12.0, 21.0, 31.0]]))
    times = np.array([0.0, 1.0 / 30.0])
    q, _ = chain.solve_sequence(up, fore, times)
    chain.solve_frames(up, fore, q)
    limit_speed(q, chain, up, fore, times)


warm_up()
