"""Fitting one joint's numbers inside a clip's structure, and the LearnedMotion they make.

The structure (clock, loop, goal-change times; :func:`core.optim.compact.find_structure`)
makes each joint's model linear in its numbers, so :func:`fit_joint` solves it
exactly (bounded goals, pruned harmonics) and :func:`build_compact_motion` turns
the numbers into the model the player and the rollout run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.optim.compact import find_structure, structure_settings
from core.optim.goals import EFFECTIVE_SAMPLES_PER_S, floor_squared, information_criterion
from core.optim.structure import Structure, goal_step_basis, harmonic_columns, loop_envelope
from core.optim.loop_placement import carries_posture
from core.upg.model import DiscretePart, JointModel, LearnedMotion, RhythmicPart

_RIDGE = 1e-6
#: Goals may lie this share of a joint's range beyond its samples' range (see :func:`fit_joint`).
GOAL_MARGIN = 2.0
#: The initial value and the last goal stay within this share of the range beyond the samples' range.
END_MARGIN = 0.1
#: A goal in force over fewer valid samples than this share of its frames (the tracker lost the
#: person there) is held within END_MARGIN too: no sample tells its aim from an extrapolation. (An
#: MSR clip that lost 0.6 s mid-raise got a goal of 144 degrees inside the gap for a shoulder the
#: performer kept between -16 and 40.)
MIN_GOAL_COVERAGE = 0.5


@dataclass
class JointFit:
    """One joint's numbers inside a structure (degrees, radians).

    Attributes
    ----------
    name : str
    y0 : float
    goals : ndarray, shape (K,)
    harmonics : ndarray of int, shape (M,)
        Which harmonics of the clock it keeps (1-based).
    amplitudes : ndarray, shape (M,)
    phases : ndarray, shape (M,)
    nrmse : float
        NRMSE% of the fit on the joint's valid samples (the linear model is the rollout).
    b : float
        The joint's discrete stiffness (1/s).
    posture_in_loop : bool
        Its oscillators were dropped: they carried a posture change, not waving.
    goal_times, ramps : ndarray, shape (K,), optional
        The joint's own goal-change times and ramps (a joint out of the loop,
        :func:`fit_still_joint`); None: the structure's.
    """

    name: str
    y0: float
    goals: np.ndarray
    harmonics: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    nrmse: float = float("nan")
    b: float = 20.0
    posture_in_loop: bool = False
    goal_times: np.ndarray | None = None
    ramps: np.ndarray | None = None


def goal_value_columns(steps: np.ndarray) -> np.ndarray:
    """Step responses -> ``[y0 response, goal 0 .. goal K-1 responses]``, shape (n, K + 1).

    Goal k is in force from its time to the next one: its column is its step
    minus the next step (the last goal's is its step).
    """
    cols = steps.copy()
    cols[:, :-1] -= steps[:, 1:]
    return np.column_stack([1.0 - steps[:, 0], cols])


def goal_coverage(times: np.ndarray, valid: np.ndarray, goal_times: np.ndarray) -> np.ndarray:
    """Share of valid samples among the frames where each goal is in force, shape (K,).

    Goal k is in force from ``goal_times[k]`` to the next goal (the last to the
    end); a goal in force for less than a frame is judged on the frame after it.
    """
    edges = np.searchsorted(times, np.append(goal_times, np.inf), side="left")
    out = np.zeros(goal_times.size)
    for k in range(goal_times.size):
        a, b = int(edges[k]), int(edges[k + 1])
        b = max(b, min(a + 1, times.size))
        out[k] = float(np.mean(valid[a:b])) if b > a else 0.0
    return out


def goal_bounds(values: np.ndarray, valid: np.ndarray, scale: float, times: np.ndarray,
                goal_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of ``[y0, goals...]`` in units of ``scale`` (the joint's range), shapes (K + 1,).

    The initial value, the last goal (the posture the motion ends in and
    holds) and goals in force where the tracker lost the joint
    (:data:`MIN_GOAL_COVERAGE`) stay within :data:`END_MARGIN` of the samples'
    range; the other goals are aims a critically damped part drives towards,
    which may lie up to :data:`GOAL_MARGIN` further out. Shared by every
    learner that fits goals by least squares (fast, eNAC).
    """
    y = values[valid] / scale
    k = goal_times.size
    lo = np.full(k + 1, float(y.min()) - GOAL_MARGIN)
    hi = np.full(k + 1, float(y.max()) + GOAL_MARGIN)
    near = np.concatenate([[0, k], 1 + np.flatnonzero(goal_coverage(times, valid, goal_times) < MIN_GOAL_COVERAGE)])
    lo[near], hi[near] = float(y.min()) - END_MARGIN, float(y.max()) + END_MARGIN
    return lo, hi


def bounded_least_squares(a: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                          ridge: float = _RIDGE) -> np.ndarray:
    """Ridge least squares ``a @ x ~ y`` (ridge ``ridge * n``) with ``x[:len(lo)]`` in ``[lo, hi]``.

    The plain solve when it keeps the bounds (the usual case), else BVLS.
    """
    n_bounded = lo.size
    ata = a.T @ a + ridge * a.shape[0] * np.eye(a.shape[1])
    coef = np.linalg.solve(ata, a.T @ y)
    if np.any(coef[:n_bounded] < lo) or np.any(coef[:n_bounded] > hi):
        coef = _bounded(a, y, n_bounded, lo, hi, ridge)
    return coef


def fit_joint(name: str, values: np.ndarray, valid: np.ndarray, scale: float, times: np.ndarray,
              st: Structure, steps: dict, envelope: np.ndarray, prune: bool = True) -> JointFit:
    """Least-squares numbers of one joint inside a structure.

    The joint picks its own stiffness from ``steps`` (the criterion pays for
    it); its initial value and goals keep :func:`goal_bounds`; harmonics the
    information criterion does not pay for are dropped.

    Parameters
    ----------
    values, valid : ndarray, shape (n,)
    scale : float
        The joint's range (deg): the fit is done on scaled data.
    times : ndarray, shape (n,)
    st : Structure
    steps : dict of float to ndarray, shape (n, K) each
        :func:`~core.optim.structure.goal_step_basis` at ``st.goal_times``, per stiffness.
    envelope : ndarray, shape (n,)
        :func:`~core.optim.structure.loop_envelope` of the structure.
    prune : bool
        Drop harmonics the criterion does not pay for.
    """
    v = valid
    y = values[v] / scale
    k = st.goal_times.size
    n = int(v.sum())
    lo, hi = goal_bounds(values, v, scale, times, st.goal_times)
    n_eff = max(min(float(n), EFFECTIVE_SAMPLES_PER_S * float(times[-1] - times[0])), 2.0)
    extra = 1 if len(steps) > 1 else 0      # a chosen stiffness is a fitted number
    all_cols = harmonic_columns(times, envelope, st.omega, st.harmonics)[v] if st.harmonics else None

    def solve(disc: np.ndarray, keep: list[int]):
        rhythm = np.zeros((n, 0))
        if keep:
            sel = np.concatenate([[2 * (h - 1), 2 * (h - 1) + 1] for h in keep]).astype(int)
            rhythm = all_cols[:, sel]
        a = np.column_stack([disc, rhythm])
        coef = bounded_least_squares(a, y, lo, hi, _RIDGE)
        r = y - a @ coef
        return coef, float(r @ r)

    def crit(sse_, keep):
        return information_criterion(sse_, n, n_eff, 1 + k + 2 * len(keep) + extra, floor_squared(scale))

    # the stiffness with every harmonic in, then the harmonics at that stiffness
    harmonics = list(range(1, st.harmonics + 1))
    best = None
    for b, st_b in steps.items():
        disc = goal_value_columns(st_b)[v]
        coef, sse = solve(disc, harmonics)
        if best is None or sse < best[3]:
            best = (b, disc, coef, sse)
    b, disc, coef, sse = best
    current = crit(sse, harmonics)
    if prune:
        for h in sorted(harmonics, reverse=True):
            trial = [x for x in harmonics if x != h]
            c2, s2 = solve(disc, trial)
            b2 = crit(s2, trial)
            if b2 <= current:
                harmonics, coef, sse, current = trial, c2, s2, b2
    posture = bool(harmonics) and _rhythm_is_posture(values, v, scale, times, envelope, all_cols, coef[1 + k:],
                                                     harmonics, st.omega)
    if posture:
        # oscillators that fit a posture change would swing the joint for as long as the loop is held
        harmonics = []
        coef, sse = solve(disc, harmonics)
    y0 = float(coef[0]) * scale
    goals = coef[1:1 + k] * scale
    rc = coef[1 + k:].reshape(-1, 2) * scale   # (M, [cos, sin])
    amps = np.hypot(rc[:, 0], rc[:, 1])
    # A cos(x + p) = A cos p cos x - A sin p sin x
    phases = np.arctan2(-rc[:, 1], rc[:, 0])
    return JointFit(name, y0, goals, np.asarray(harmonics, dtype=int), amps, phases,
                    100.0 * float(np.sqrt(sse / max(n, 1))), float(b), posture)


def fit_still_joint(problem, joint, settings) -> JointFit:
    """A joint out of the loop: goals alone, at change times of its own (same criterion, one joint).

    Goals hold inside a loop, so a joint whose oscillators had to fit a posture change there
    (a lowering inside the loop) gets its own change points instead, played once as
    demonstrated; while the loop is held it holds its last goal. (Weighing the motion's shared
    change times for it too changed 2 of 1483 MSR trajectories, so it is not done.)

    Parameters
    ----------
    problem : core.optim.data.Problem
    joint : core.optim.data.JointTarget
    settings : LearnerSettings
    """
    from core.optim.data import Problem

    sub = Problem(times=problem.times, duration=problem.duration, joints=[joint], settings=problem.settings)
    st = find_structure(sub, settings, allow_loop=False, search_rhythm=False)
    steps = {b: goal_step_basis(problem.times, st.goal_times, b, settings.d, settings.dt, st.ramps)
             for b in structure_settings(settings).stiffness_grid}
    f = fit_joint(joint.name, joint.values, joint.valid, joint.range_deg, problem.times, st, steps,
                  np.zeros_like(problem.times))
    f.goal_times, f.ramps = st.goal_times.copy(), st.ramps.copy()
    return f


def own_goals_pay(shared: JointFit, own: JointFit, joint, times: np.ndarray, n_stiffness: int) -> bool:
    """A joint without oscillators in a loop: do goal changes of its own (:func:`fit_still_joint`) pay?

    Goals hold inside a loop, so a joint that takes no part in it cannot follow a raise or a
    lowering there with the motion's shared changes (MSR a02_s02_e01: a shoulder raised and
    lowered inside the loop, 18.8 %). By the joint's information criterion, its own changes
    paying for their times and ramps, against the shared ones, whose times the motion pays.
    """
    n = int(joint.valid.sum())
    n_eff = max(min(float(n), EFFECTIVE_SAMPLES_PER_S * float(times[-1] - times[0])), 2.0)
    floor = floor_squared(joint.range_deg)
    extra = 1 if n_stiffness > 1 else 0

    def crit(f: JointFit, params: int) -> float:
        return information_criterion((f.nrmse / 100.0) ** 2 * n, n, n_eff, params + extra, floor)

    k_own = own.goals.size
    own_params = 1 + k_own + (k_own - 1) + int(np.count_nonzero(own.ramps))
    return crit(own, own_params) < crit(shared, 1 + shared.goals.size)


def oscillators_carry_posture(joint, times: np.ndarray, osc_deg: np.ndarray, inside: np.ndarray, omega: float) -> bool:
    """A joint's found oscillators (their part ``osc_deg``, shape (n,), degrees) fit a posture change in the loop.

    :func:`~core.optim.loop_placement.carries_posture` on a learner's joint target
    (``values``, ``valid``, ``range_deg``); ``inside``: the loop's samples. eNAC and the
    population learners ask it of what their searches found.
    """
    scale = joint.range_deg
    return carries_posture(joint.values / scale, joint.valid, times, osc_deg / scale, inside, scale, 2 * np.pi / omega)


def _rhythm_is_posture(values, valid, scale, times, envelope, all_cols, rhythm_coef, harmonics, omega) -> bool:
    """The joint's fitted oscillators carry a posture change (:func:`~core.optim.loop_placement.carries_posture`)."""
    sel = np.concatenate([[2 * (h - 1), 2 * (h - 1) + 1] for h in harmonics]).astype(int)
    osc = np.zeros(times.size)
    osc[valid] = all_cols[:, sel] @ rhythm_coef
    return carries_posture(values / scale, valid, times, osc, envelope > 0.5, scale, 2 * np.pi / omega)


def _bounded(a: np.ndarray, y: np.ndarray, n_bounded: int, lo: np.ndarray, hi: np.ndarray,
             ridge: float = _RIDGE) -> np.ndarray:
    """The ridge least squares with the first ``n_bounded`` coefficients in ``[lo, hi]`` (BVLS)."""
    from scipy.optimize import lsq_linear

    p = a.shape[1]
    lower = np.full(p, -np.inf)
    upper = np.full(p, np.inf)
    lower[:n_bounded], upper[:n_bounded] = lo, hi
    a_aug = np.vstack([a, np.sqrt(ridge * a.shape[0]) * np.eye(p)])
    y_aug = np.concatenate([y, np.zeros(p)])
    return lsq_linear(a_aug, y_aug, bounds=(lower, upper), method="bvls").x


def build_compact_motion(st: Structure, fits: list[JointFit], duration: float, settings,
                         constant: list[tuple[str, float]] = ()) -> LearnedMotion:
    """The LearnedMotion of a structure and its joints' numbers.

    Parameters
    ----------
    st : Structure
    fits : list of JointFit
    duration : float
    settings : LearnerSettings
        ``dt``, ``d``, ``a``, ``c`` of the model.
    constant : list of (name, degrees)
        Joints that do not move: held at that value.
    """
    if st.has_loop:
        amp_times = [0.0] if st.loop_start <= 0 else [0.0, st.loop_start]
        if st.loop_end is not None:
            amp_times.append(st.loop_end)
        on = [0.0] * len(amp_times)
        on[0 if st.loop_start <= 0 else 1] = 1.0
    else:
        amp_times, on = [0.0], [0.0]
    amp_times_arr, on_arr = np.asarray(amp_times), np.asarray(on)
    models = []
    for f in fits:
        keep = f.amplitudes > 1e-9
        rhy = RhythmicPart(f.harmonics[keep].astype(float), _wrap(f.phases[keep]), amp_times_arr.copy(),
                           f.amplitudes[keep, None] * on_arr[None, :], settings.a, settings.c)
        own = f.goal_times is not None
        disc = DiscretePart(f.y0, (f.goal_times if own else st.goal_times).copy(), f.goals.copy(), f.b, settings.d,
                            (f.ramps if own else st.ramps).copy())
        models.append(JointModel(f.name, disc, rhy))
    for name, value in constant:
        models.append(JointModel(name, DiscretePart(float(value), np.zeros(1), np.array([float(value)]), st.b,
                                                     settings.d), RhythmicPart.empty()))
    motion = LearnedMotion(tuple(models), st.omega, duration, settings.dt,
                           loop_start=st.loop_start if st.has_loop else None,
                           loop_end=st.loop_end if st.has_loop else None)
    motion.meta["structure"] = {
        "learned_times": True, "clock_hz": st.omega / (2 * np.pi), "harmonics": st.harmonics,
        "goals": int(st.goal_times.size), "stiffness": st.b,
        # a criterion that could not be computed (NaN: too few samples for a rhythm share) is stored as null
        "criterion": {k: (float(v) if np.isfinite(v) else None) for k, v in st.criterion.items()},
    }
    return motion


def _wrap(phase: np.ndarray) -> np.ndarray:
    return (np.asarray(phase, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def fit_all(problem, settings, st: Structure | None = None) -> tuple[Structure, list[JointFit], list]:
    """Structure and least-squares joint fits of a problem: (structure, fits, constant joints)."""
    st = find_structure(problem, settings) if st is None else st
    times = problem.times
    grid = structure_settings(settings).stiffness_grid
    steps = {b: goal_step_basis(times, st.goal_times, b, settings.d, settings.dt, st.ramps) for b in grid}
    env = loop_envelope(times, st.loop_start, st.loop_end, settings.a, settings.c) if st.has_loop \
        else np.zeros_like(times)
    fits, const = [], []
    for j in problem.joints:
        if j.range_deg <= 1e-9:
            const.append((j.name, float(j.values[j.valid].mean())))
            continue
        fits.append(fit_joint(j.name, j.values, j.valid, j.range_deg, times, st, steps, env))
    scored = {j.name for j in problem.joints if j.scored}
    if st.has_loop and not any(f.harmonics.size for f in fits if f.name in scored):
        # no scored joint keeps its oscillators (they carried posture changes): no loop, and goals
        # free to change anywhere
        return fit_all(problem, settings, find_structure(problem, settings, allow_loop=False))
    return st, joints_out_of_loop(problem, settings, st, fits), const


def joints_out_of_loop(problem, settings, st: Structure, fits: list[JointFit]) -> list[JointFit]:
    """The fits, with goal changes of its own for each joint of a loop that has no oscillators.

    Where its oscillators carried a posture change (``posture_in_loop``) always, otherwise
    where that pays (:func:`own_goals_pay`). The fast learner and eNAC both end here.
    """
    if not st.has_loop:
        return fits
    by_name = {j.name: j for j in problem.joints}
    n_stiffness = len(structure_settings(settings).stiffness_grid)
    out = []
    for f in fits:
        if not f.harmonics.size:
            own = fit_still_joint(problem, by_name[f.name], settings)
            if f.posture_in_loop or own_goals_pay(f, own, by_name[f.name], problem.times, n_stiffness):
                own.posture_in_loop = f.posture_in_loop
                f = own
        out.append(f)
    return out
