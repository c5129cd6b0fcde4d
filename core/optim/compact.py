"""The structure of a clip's compact UPG network: clock, loop, goal-change times, stiffness.

:func:`find_structure` is the one search every learner shares
(:mod:`core.optim.structure` holds its settings and bases);
:mod:`core.optim.compact_fit` fits each joint's numbers inside it and makes the
LearnedMotion. Inside a structure one joint's model is

    y(t) = y0 * phi0(t) + sum_k goals_k * psi_k(t)
           + env(t) * sum_h A_h cos(h omega t + phase_h)

linear in ``(y0, goals, A_h cos phase_h, -A_h sin phase_h)``, so
:func:`~core.optim.compact_fit.fit_joint` solves it exactly (with a tiny ridge) and
:func:`~core.optim.compact_fit.build_compact_motion` turns the numbers into the model the player and
the rollout run: goals at the change times, the oscillators' amplitude 0
outside the loop and ``A_h`` inside it, integer frequency ratios ``h``.
"""

from __future__ import annotations

import numpy as np

from core.optim.metrics import bandpass
from core.optim.goals import GoalSearch, JointData, floor_squared, select_goal_times
from core.optim.structure import (Structure, StructureSettings, complex_envelope, explained_share, goal_step_basis,
                                  harmonics_below, loop_span, octave_below, refine_frequency, shared_frequency)
from core.optim.candidates import Candidates, observable
from core.optim.loop_placement import (SEARCH_HARMONICS, close_open_loop, loop_criterion, rhythm_carries_posture,
                                      search_loop)
from core.optim.refine_changes import merge_close_changes, refine_changes
from core.optim.steady import steady_run

#: The structure is searched on samples at most this dense. The angles are low-passed at 4 Hz and
#: the criterion counts 10 independent samples a second, so 120 fps mocap holds no more structure
#: than 30 fps; searched at the full rate (every candidate change's response at every sample),
#: a 60 s take at 120 fps took 1.9 GB and 7 s, and memory grows with the square of the length.
SEARCH_RATE_HZ = 30.0


def structure_settings(settings) -> StructureSettings:
    """The structure search settings carried by a learner's settings (same field names)."""
    base = StructureSettings()
    kw = {f: getattr(settings, f) for f in ("f_min_hz", "f_max_hz", "min_cycles", "envelope_level", "goal_step_s",
                                            "max_goals") if hasattr(settings, f)}
    kw["max_harmonics"] = int(getattr(settings, "max_oscillators", base.max_harmonics))
    if getattr(settings, "b", 0.0) and settings.b > 0:
        kw["stiffness_grid"] = (float(settings.b),)
    return StructureSettings(**{**base.__dict__, **kw})


def problem_joints(problem, min_range_deg: float) -> list[JointData]:
    """The moving joints of a training problem as :class:`JointData` (same order as ``problem.joints``)."""
    return [JointData(j.values, j.valid, max(j.range_deg, 1e-9), j.range_deg >= min_range_deg)
            for j in problem.joints if j.range_deg > 1e-9]


def find_structure(problem, settings, allow_loop: bool = True, search_rhythm: bool = True) -> Structure:
    """The compact structure of a training problem (see :mod:`core.optim.structure`).

    1. **Rhythm**: what a few goal steps leave of the joints (steps only: a
       ramp could follow the wave itself), band-passed (the raise and lower
       are not waving), gives the clock (:func:`shared_frequency`) and the loop
       (the span its envelope stays high, :func:`loop_span`). A loop counts
       when the clock's harmonics explain at least :data:`RHYTHM_SHARE` of
       what the goals left inside it; when they do not because the tempo
       changed inside the span, the loop is the span's longest steady run
       (:func:`~core.optim.steady.steady_run`), if one passes.
    2. **Goals**: with a loop, its edges are moved in quarter periods and the
       goals searched with the rhythm in the design (no change inside the
       loop); without, the goals alone; at the middle stiffness of the grid
       (each joint picks its own when its numbers are fitted). The
       information criterion picks; the winner's goal set is refined stepwise.
       The loop is kept only if that criterion (its rhythm counted as
       parameters) beats goals alone; goals alone start from their own
       forward path and from the loop's goal sets. A loop whose oscillators
       carry a posture change on some joint
       (:func:`~core.optim.loop_placement.rhythm_carries_posture`) is searched
       again with goal changes allowed inside it (kept if fewer joints'
       oscillators then carry posture).

    Parameters
    ----------
    problem : core.optim.data.Problem
    settings : LearnerSettings
        ``dt``, ``d``, ``a``, ``c``, ``min_range_deg``, ``max_oscillators`` and
        the structure fields of :class:`~core.optim.structure.StructureSettings`.
    allow_loop : bool
        False: goals alone, the loop searched only for its goal set (a learner whose every
        oscillator carried a posture change asks for this).
    search_rhythm : bool
        False: goals alone, with no loop searched at all (a joint fitted out of the loop).
    """
    s = structure_settings(settings)
    problem = search_samples(problem)
    t = problem.times
    joints = problem_joints(problem, settings.min_range_deg)
    duration = float(problem.duration)
    if not joints:
        return Structure(2 * np.pi, 0, None, None, np.zeros(1), s.stiffness_grid[0])
    search = GoalSearch.of(joints, duration)
    grid = Candidates.of(duration, s)
    # the goals are searched at one stiffness (the middle of the grid); each joint picks its own
    # stiffness from the whole grid when its numbers are fitted (fit_joint)
    b = s.stiffness_grid[len(s.stiffness_grid) // 2]
    basis = goal_step_basis(t, grid.starts, b, settings.d, settings.dt, grid.lengths)
    criterion: dict = {}
    omega, loop, rhythm, wave_h, steady = _find_rhythm(t, search, joints, grid, basis, b, duration, s) \
        if search_rhythm else (2 * np.pi, None, float("nan"), SEARCH_HARMONICS, None)
    criterion["rhythm_share"] = rhythm
    if loop is not None:
        crit, chosen, start, end = search_loop(t, search, basis, b, grid, omega, loop, s, settings, wave_h)
        crit, chosen = loop_criterion(t, search, basis, b, grid, omega, start, end, s, settings, refine=True,
                                       harmonics=wave_h)
    # The loop must earn its numbers: the information criterion that places the goals also
    # weighs the loop (its rhythm columns counted as parameters) against goals alone. A raise,
    # hold and lower whose edges ring through the band-pass found a "loop" that ran to the end
    # of a clip; as goals hold inside a loop, the oscillators took the lowering and swung a
    # shoulder the performer held still by 18 degrees (MSR a01_s01_e02).
    fixed = np.column_stack([1.0 - basis[:, 0], basis[:, 0]])
    plain, plain_crit, _ = select_goal_times(search, fixed, basis, observable(grid, t, search.seen, b), s.max_goals,
                                             starts=grid.starts, ends=grid.ends, refine=True)
    if loop is not None and plain_crit <= crit and steady is not None:
        # A span that straddles a tempo change can pass the rhythm test and still lose to goals
        # alone (an 8 s demo take: drumming at 0.8, 1.2 and 1.0 Hz, 1.6 s each): its longest
        # steady run is then the loop, if that one earns its numbers.
        run = steady()
        if run is not None:
            run_omega, run_loop, _ = run
            c2, ch2, a2, e2 = search_loop(t, search, basis, b, grid, run_omega, run_loop, s, settings)
            c2, ch2 = loop_criterion(t, search, basis, b, grid, run_omega, a2, e2, s, settings, refine=True)
            if c2 < plain_crit:
                omega, loop, start, end, chosen, crit, wave_h = run_omega, run_loop, a2, e2, ch2, c2, SEARCH_HARMONICS
    if loop is not None and plain_crit <= crit and end is None:
        # An open loop (the envelope high to the end of the data) can lose to goals alone because
        # the demonstration ends with a lowering the envelope did not tell from the waving: the
        # goals hold inside a loop, so the lowering is unexplained (a Bandai wave of 6.7 s, both
        # arms lowered in its last 0.8 s, lost its loop). Closing it up to two periods before the
        # end, with an outro, is then weighed too. Only then: a loop that beats goals alone open
        # stays open (closed early, the seen half of a wave stops waving when played on).
        closed = close_open_loop(t, search, basis, b, grid, omega, start, s, settings, wave_h)
        if closed is not None and closed[0] < plain_crit:
            crit, chosen, end = closed
    changes_inside = False
    loop_sets = []      # the loop's goal sets: goals alone may start from them too
    if loop is not None and crit < plain_crit:
        flagged = rhythm_carries_posture(t, joints, basis, chosen, omega, start, end, settings, wave_h)
        if flagged:
            # A loop whose oscillators fit a posture change (goals hold inside it) is weighed again
            # with goal changes allowed inside it; kept if fewer joints' rhythm is then posture
            # (goals free inside a loop can also follow the waving, which then leaves the oscillators)
            c2, ch2 = loop_criterion(t, search, basis, b, grid, omega, start, end, s, settings, refine=True,
                                     harmonics=wave_h, changes_inside=True)
            criterion["posture_in_loop"] = crit
            loop_sets.append(ch2)
            if len(rhythm_carries_posture(t, joints, basis, ch2, omega, start, end, settings, wave_h)) < len(flagged):
                crit, chosen, changes_inside = c2, ch2, True
    criterion["loop"] = crit if loop is not None else float("nan")     # the best loop weighed
    criterion["no_loop"] = plain_crit
    if loop is None or plain_crit <= crit or not allow_loop:
        times, ramps, crit = refine_changes(t, search, grid.starts[plain], grid.lengths[plain], b, omega, None, None,
                                            s, settings)
        if loop is not None:
            # the loop's goal sets are weighed too: the forward path of goals alone can stop early
            # where the rhythm columns had carried the search further (MSR a18_s05_e03: criterion
            # -501.6 from its own path, refined; -561 from the loop's sets)
            for alt_set in [chosen] + loop_sets:
                alt = refine_changes(t, search, grid.starts[alt_set], grid.lengths[alt_set], b, omega, None, None,
                                     s, settings)
                if alt[2] < crit:
                    times, ramps, crit = alt
        start = end = None
    else:
        times, ramps, crit = refine_changes(t, search, grid.starts[chosen], grid.lengths[chosen], b, omega, start,
                                            end, s, settings, wave_h, changes_inside)
    times, ramps = merge_close_changes(times, ramps)
    criterion["chosen"] = crit
    if start is None:
        return Structure(omega, 0, None, None, times, b, criterion, ramps)
    # only harmonics the samples can show: above 0.45 of the sampling rate a harmonic fits the
    # samples through its alias and swings wildly between them (an MSR draw-circle at 15 fps got
    # a 3.3 Hz clock whose 3rd harmonic, 9.9 Hz, swung the elbow from 144 to -105 degrees in 60 ms)
    return Structure(omega, harmonics_below(omega, t, s.max_harmonics), start, end, times, b, criterion, ramps)


def search_samples(problem):
    """The problem on every k-th sample, k the largest keeping at least :data:`SEARCH_RATE_HZ` (the last kept).

    Only the structure is searched on it; each joint's numbers are fitted on every sample.
    """
    from core.optim.data import JointTarget, Problem

    t = problem.times
    if t.size < 3:
        return problem
    k = int(np.floor(1.0 / (SEARCH_RATE_HZ * float(np.median(np.diff(t)))) + 1e-9))
    if k <= 1:
        return problem
    keep = np.zeros(t.size, dtype=bool)
    keep[::k] = True
    keep[-1] = True
    joints = [JointTarget(j.name, j.values[keep], j.valid[keep], j.range_deg, j.scored) for j in problem.joints]
    return Problem(times=t[keep], duration=problem.duration, joints=joints, settings=problem.settings)


#: A loop counts when the clock's harmonics explain at least this share of the band-passed
#: variance the goal steps leave inside it (a rhythm, not the ringing of a posture change).
RHYTHM_SHARE = 0.5
#: ... and when its RMS passes this many resolution floors on some joint (:func:`~core.optim.goals.floor_squared`).
WAVE_VISIBLE = 2.0


def _find_rhythm(t, search, joints, grid, basis, b, duration, s):
    """Step 1 of :func:`find_structure`: ``(omega, loop or None, rhythm share in it, search harmonics, steady)``.

    The search harmonics are the clock's harmonics the loop search holds (2 when the clock is
    the octave below the wave); ``steady`` is None or a function giving the span's longest steady
    run (:func:`~core.optim.steady.steady_run`) when the loop is the envelope's whole span.
    """
    f_lo = max(s.f_min_hz, s.min_cycles / duration)
    f_hi = min(s.f_max_hz, 0.45 / float(np.median(np.diff(t))))
    if t.size < 8 or f_lo >= f_hi:
        return 2 * np.pi, None, float("nan"), SEARCH_HARMONICS, None
    s_band = StructureSettings(**{**s.__dict__, "f_min_hz": f_lo, "f_max_hz": f_hi})
    # steps and slow drifts only: a ramp as short as a wave's half period could follow the wave itself
    steps_only = (grid.lengths == 0) | (grid.lengths >= 1.0 / f_lo)
    sub = Candidates(grid.starts[steps_only], grid.lengths[steps_only])
    sub_basis = basis[:, steps_only]
    fixed = np.column_stack([1.0 - sub_basis[:, 0], sub_basis[:, 0]])
    plain, _, _ = select_goal_times(search, fixed, sub_basis, observable(sub, t, search.seen, b), s.max_goals,
                                    first_minimum=True)
    residual = _residual(search, joints, sub_basis[:, plain], sub_basis[:, 0])
    valid = np.column_stack([j.valid for j in joints if j.scored] or [j.valid for j in joints])
    waves = bandpass(residual, t, valid, (f_lo, f_hi))
    # The octave is judged where the rhythm is: over the whole clip, what a raise or a lowering
    # leaves after the goal steps fits the octave below's odd harmonics and can pull the clock
    # down to half the waving's frequency, where no loop is found. So the loop is found at the
    # fundamental first and the octave below taken only if it explains more inside that loop.
    fundamental = shared_frequency(t, waves, s_band, octave=False)
    loop = loop_span(t, complex_envelope(t, waves, fundamental), fundamental, s)
    if loop is not None:
        inside = (t >= loop[0]) & (t <= (loop[1] if loop[1] is not None else t[-1]))
        omega = octave_below(t, waves, fundamental, s_band, inside.astype(float))
    else:
        omega = octave_below(t, waves, fundamental, s_band)
    fundamental_loop = loop
    if omega != fundamental:
        lower_loop = loop_span(t, complex_envelope(t, waves, omega), omega, s)
        # a clock that finds no steady rhythm is no better clock than one that does
        if lower_loop is not None or loop is None:
            loop = lower_loop
        else:
            omega = fundamental
    if loop is None:
        return omega, None, float("nan"), SEARCH_HARMONICS, None
    # the wave itself is the clock's 2nd harmonic when the clock is the octave below it: the
    # search's rhythm columns must hold it, or a loop at that clock explains almost nothing
    octave = omega < 0.75 * fundamental
    inside = (t >= loop[0]) & (t <= (loop[1] if loop[1] is not None else t[-1]))
    omega = refine_frequency(t, waves, omega, s.max_harmonics, inside.astype(float))
    w = waves[inside]
    explained = explained_share(t[inside], w, omega, harmonics_below(omega, t, s.max_harmonics))
    if octave and explained < RHYTHM_SHARE and fundamental_loop is not None:
        # The octave below can win by fitting a tempo change, not a wave: drumming at 0.8 then
        # 1.2 Hz is the 2nd and 3rd harmonics of 0.4 Hz, a clock that explains neither part (a
        # 90 s demo take got that clock and no loop). Its steady runs are searched from the
        # fundamental then, like any span whose clock does not explain it.
        omega, loop, octave = fundamental, fundamental_loop, False
        inside = (t >= loop[0]) & (t <= (loop[1] if loop[1] is not None else t[-1]))
        omega = refine_frequency(t, waves, omega, s.max_harmonics, inside.astype(float))
        w = waves[inside]
        explained = explained_share(t[inside], w, omega, harmonics_below(omega, t, s.max_harmonics))
    span_omega, span = omega, loop

    def steady():
        """The span's longest steady run (a loop at its own clock), or None."""
        return steady_run(t, waves, span_omega, span, s_band, RHYTHM_SHARE)

    if explained < RHYTHM_SHARE:
        # the waving changed tempo inside the span: the loop is its longest steady run, if any
        run = steady()
        steady = None
        if run is not None:
            omega, loop, explained = run
            octave = False
            inside = (t >= loop[0]) & (t <= (loop[1] if loop[1] is not None else t[-1]))
            w = waves[inside]
    # and it must be a motion the robot shows: the waving's RMS well above the resolution floor
    scored = [j for j in joints if j.scored] or joints
    rms = np.sqrt(np.mean((w - w.mean(axis=0)) ** 2, axis=0))          # range-scaled, per joint
    floors = np.sqrt([floor_squared(j.scale) for j in scored])
    visible = bool(np.any(rms >= WAVE_VISIBLE * floors))
    return omega, (loop if explained >= RHYTHM_SHARE and visible else None), explained, \
        (2 * SEARCH_HARMONICS if octave else SEARCH_HARMONICS), steady


def _residual(search: GoalSearch, joints, goal_cols: np.ndarray, first: np.ndarray) -> np.ndarray:
    """What the given goal columns (and y0) leave of each scored joint, range-scaled, shape (n, J)."""
    scored = [j for j in joints if j.scored] or joints
    a = np.column_stack([1.0 - first, goal_cols])
    out = np.zeros((a.shape[0], len(scored)))
    for k, j in enumerate(scored):
        v = j.valid
        coef, *_ = np.linalg.lstsq(a[v], j.values[v] / j.scale, rcond=None)
        out[:, k] = j.values / j.scale - a @ coef
    return out
