"""The compact structure every learner shares: one clock, a loop, goals only where the posture changes.

A demonstration of robot joint angles is split into what a UPG network can
hold with a few numbers (``../shared/docs/upg-equations.md``, "the dense-goal
trap"):

* **one tempo**: a single clock frequency ``omega`` for the whole body, each
  joint's oscillators at the integer harmonics ``1 .. H`` of it
  (:func:`shared_frequency`): the joints of an arm stay in step for as long as
  the motion plays;
* **a loop**: the steady rhythmic section ``[loop_start, loop_end)``, where
  the oscillators run at a constant amplitude around a held goal
  (:func:`loop_span`, from the complex envelope of the waving at the clock's
  frequency). Before it lies the intro (rest, raise), after it the outro
  (lower). The loop is *open* (``loop_end`` None) when the demonstration
  ends while still waving. A clip without a steady rhythm has no loop;
* **goals at change points**: the discrete part's goal changes only where the
  posture changes, at times chosen from the data by greedy selection with a
  Bayesian information criterion (:func:`select_goal_times`), never inside
  the loop, so it cannot follow the wave.

All times shared by the joints of a motion (a raise moves the whole arm).
Everything is linear least squares once omega and the times are fixed: the
discrete columns are exact rollouts of unit goal steps, the rhythmic columns
the closed-form radius response of the rollout (:mod:`core.upg.rollout`).

Learners (fast, eNAC, PSO, ICA, ABC, CMA-ES) take this structure and fit
what is left in their own way; :func:`find_structure` is the one entry point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.optim.metrics import bandpass
from core.upg.hopf import radius_step_response

#: Effective independent samples per second of a joint's residual (a signal band-limited
#: to 5 Hz, the band human motion capture keeps, has 10 per second): the information
#: criterion counts these, not frames, so the same motion gives the same structure at
#: 15, 30 or 120 fps.
EFFECTIVE_SAMPLES_PER_S = 10.0


@dataclass
class StructureSettings:
    """How the structure is searched (shared by every learner).

    Attributes
    ----------
    f_min_hz, f_max_hz : float
        Band of the clock's search (what people wave, drum or clap at).
    n_freq : int
        Log-spaced grid points in that band.
    max_harmonics : int
        Most oscillators (harmonics of the clock) per joint.
    min_cycles : float
        Shortest loop, in cycles of the clock.
    envelope_level : float
        The loop is where the waving's envelope stays above this share of its robust peak.
    goal_step_s : float
        Spacing of the candidate goal-change times.
    stiffness_grid : tuple of float
        Discrete-part stiffnesses b (1/s) tried; the information criterion picks one.
    max_goals : int
        Most goals (change points + 1) per motion.
    """

    f_min_hz: float = 0.4
    f_max_hz: float = 4.0
    n_freq: int = 80
    max_harmonics: int = 3
    min_cycles: float = 1.5
    envelope_level: float = 0.5
    goal_step_s: float = 1.0 / 15.0
    stiffness_grid: tuple = (8.0, 14.0, 25.0, 45.0)
    max_goals: int = 12


@dataclass
class Structure:
    """What a learner fits inside.

    Attributes
    ----------
    omega : float
        Clock angular frequency (rad/s); ``2 pi`` when there is no rhythm.
    harmonics : int
        H: oscillators per joint at ``1..H`` times the clock (0 without a loop).
    loop_start : float or None
        Start of the loop (s); None: a purely discrete motion.
    loop_end : float or None
        End of the loop (s); None: open, the loop lasts to the end and beyond.
    goal_times : ndarray, shape (K,)
        Times (s) the goals take over, ``goal_times[0] == 0``.
    b : float
        Discrete stiffness (1/s).
    criterion : dict
        How it was chosen (information criterion values, envelope, ...), for ``meta``.
    """

    omega: float
    harmonics: int
    loop_start: float | None
    loop_end: float | None
    goal_times: np.ndarray
    b: float
    criterion: dict = field(default_factory=dict)

    @property
    def has_loop(self) -> bool:
        return self.loop_start is not None and self.harmonics > 0


# --- linear bases ---------------------------------------------------------------------------------


def goal_step_basis(times: np.ndarray, step_times: np.ndarray, b: float, d: float, dt: float) -> np.ndarray:
    """Discrete-part responses to unit goal steps, shape (n, C).

    Column ``c`` is the rollout (from y0 = 0, at rest, soft start from t = 0) of
    a goal that is 0 before ``step_times[c]`` and 1 from then on;
    ``step_times[0]`` must be 0 (that column is the response to a goal from the
    start; ``1 - column 0`` is the response to the initial value y0).
    """
    from core.upg.rollout import discrete_batch

    times = np.asarray(times, dtype=np.float64)
    out = np.empty((times.size, step_times.size))
    # Once the soft start has saturated (1 - h < 1e-9), a step's response is the critically damped
    # closed form 1 - (1 + x) e^-x, x = b (t - t_step) / 2, exactly what the rollout's exact steps
    # give; only the earlier steps need a rollout.
    late = step_times >= np.log(1e9) / d
    x = 0.5 * b * np.maximum(times[:, None] - step_times[None, late], 0.0)
    out[:, late] = 1.0 - (1.0 + x) * np.exp(-x)
    early = np.flatnonzero(~late)
    if early.size:
        knots = step_times[early]
        goals = np.triu(np.ones((early.size, early.size)))  # row p: 0 before knot p, 1 from knot p on
        out[:, early] = discrete_batch(np.zeros(early.size), knots, goals, np.full(early.size, b),
                                       np.full(early.size, d), times, dt).T
    return out


def loop_envelope(times: np.ndarray, loop_start: float | None, loop_end: float | None, a: float,
                  c: float) -> np.ndarray:
    """Oscillator radius for a unit amplitude held over the loop, shape (n,) (the rollout's closed form).

    A loop starting at 0 starts on its limit cycle (the model's initial state);
    a later one grows from radius 0 through the lags c then a; it fades the same way after ``loop_end``.
    """
    if loop_start is None:
        return np.zeros_like(times)
    env = np.ones_like(times) if loop_start <= 0.0 else radius_step_response(a, c, times - loop_start)
    if loop_end is not None:
        env = env - radius_step_response(a, c, times - loop_end)
    return env


def harmonic_columns(times: np.ndarray, envelope: np.ndarray, omega: float, harmonics: int) -> np.ndarray:
    """``env cos(h w t), env sin(h w t)`` for h = 1..H, shape (n, 2H) (cos, sin per harmonic)."""
    h = np.arange(1, harmonics + 1)
    arg = omega * times[:, None] * h[None, :]
    cols = np.empty((times.size, 2 * harmonics))
    cols[:, 0::2] = envelope[:, None] * np.cos(arg)
    cols[:, 1::2] = envelope[:, None] * np.sin(arg)
    return cols


# --- the clock ------------------------------------------------------------------------------------


def _trend(times: np.ndarray) -> np.ndarray:
    span = max(float(times[-1] - times[0]), 1e-9)
    return np.vander(2 * (times - times[0]) / span - 1, 4)


def wave_fit_sse(times: np.ndarray, waves: np.ndarray, omegas: np.ndarray, harmonics: int,
                 weights: np.ndarray | None = None) -> np.ndarray:
    """Summed SSE of each wave (columns) fitted by H constant-amplitude harmonics + a cubic trend, per omega.

    Parameters
    ----------
    times : ndarray, shape (n,)
    waves : ndarray, shape (n, G)
        Scaled band-passed signals (one clip's joints, all valid at these times).
    omegas : ndarray, shape (F,)
    harmonics : int
    weights : ndarray, shape (n,), optional
        Per-sample weights (e.g. the loop's envelope).

    Returns
    -------
    ndarray, shape (F,)
    """
    trend = _trend(times)
    sw = np.ones(times.size) if weights is None else np.sqrt(weights)
    y = waves * sw[:, None]
    h = np.arange(1, harmonics + 1)
    arg = omegas[:, None, None] * times[None, :, None] * h[None, None, :]        # (F, n, H)
    a = np.concatenate([np.cos(arg), np.sin(arg), np.broadcast_to(trend, (omegas.size,) + trend.shape)], axis=2)
    a = a * sw[None, :, None]
    at = a.transpose(0, 2, 1)
    ata = at @ a
    ata += 1e-9 * np.trace(ata, axis1=1, axis2=2)[:, None, None] * np.eye(a.shape[2])[None]
    coef = np.linalg.solve(ata, at @ y[None])          # (F, p, G): one batched solve for every omega
    r = y[None] - a @ coef
    return np.einsum("fng,fng->f", r, r)


def shared_frequency(times: np.ndarray, waves: np.ndarray, s: StructureSettings,
                     weights: np.ndarray | None = None) -> float:
    """The clock: the frequency (rad/s) whose fundamental best explains every joint's wave together.

    Grid search of the fundamental alone (with all harmonics a subharmonic
    would fit as well), refined by a parabola; then the octave below is taken
    when H harmonics of it explain clearly more (a joint moving at twice the
    clock, the other at the clock, is one motion at the lower frequency).
    """
    omegas = 2 * np.pi * np.geomspace(s.f_min_hz, s.f_max_hz, s.n_freq)
    sse = wave_fit_sse(times, waves, omegas, 1, weights)
    i = int(np.argmin(sse))
    omega = _parabola_vertex(np.log(omegas), sse, i)
    omega = refine_frequency(times, waves, omega, 1, weights)
    half = omega / 2
    if half >= 2 * np.pi * s.f_min_hz and s.max_harmonics >= 2:
        h = s.max_harmonics
        here = wave_fit_sse(times, waves, np.array([omega]), h, weights)[0]
        below = wave_fit_sse(times, waves, np.array([half]), h, weights)[0]
        total = float(np.sum(waves ** 2 * (1.0 if weights is None else weights[:, None])))
        # the octave below must explain at least a tenth of the variance more
        if below < here - 0.1 * total:
            omega = refine_frequency(times, waves, half, h, weights)
    return float(omega)


def refine_frequency(times: np.ndarray, waves: np.ndarray, omega: float, harmonics: int,
                     weights: np.ndarray | None = None, iterations: int = 3) -> float:
    """Newton steps on log omega of the projected SSE (by finite differences); each kept only if it helps."""
    lw = np.log(omega)
    f0 = wave_fit_sse(times, waves, np.array([omega]), harmonics, weights)[0]
    eps = 2e-3
    for _ in range(iterations):
        fm, fp = wave_fit_sse(times, waves, np.exp([lw - eps, lw + eps]), harmonics, weights)
        g, curv = (fp - fm) / (2 * eps), (fp - 2 * f0 + fm) / eps ** 2
        if curv <= 0:
            break
        cand = lw - float(np.clip(g / curv, -0.05, 0.05))
        fc = wave_fit_sse(times, waves, np.array([np.exp(cand)]), harmonics, weights)[0]
        if fc >= f0:
            break
        lw, f0 = cand, fc
    return float(np.exp(lw))


def _parabola_vertex(x: np.ndarray, y: np.ndarray, i: int) -> float:
    """exp of the vertex of the parabola through grid point i and its neighbours (log grid)."""
    if i == 0 or i == len(x) - 1:
        return float(np.exp(x[i]))
    x0, x1, x2 = x[i - 1:i + 2]
    y0, y1, y2 = y[i - 1:i + 2]
    den = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
    bb = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
    if a <= 0:
        return float(np.exp(x1))
    return float(np.exp(np.clip(-bb / (2 * a), x0, x2)))


# --- the loop -------------------------------------------------------------------------------------


def complex_envelope(times: np.ndarray, waves: np.ndarray, omega: float) -> np.ndarray:
    """Combined amplitude of the waves at the clock frequency over time, shape (n,).

    Complex demodulation: each wave times ``exp(-i w t)``, averaged over one
    period (a moving mean), gives half its local amplitude at ``w``; the root
    sum of squares over the joints is the body's waving envelope.
    """
    period = 2 * np.pi / omega
    dt = float(np.median(np.diff(times)))
    width = max(1, int(round(period / dt)))
    demod = waves * np.exp(-1j * omega * times)[:, None]
    kernel = np.ones(width) / width
    env = np.empty(times.size)
    power = np.zeros(times.size)
    for g in range(waves.shape[1]):
        re = np.convolve(demod[:, g].real, kernel, mode="same")
        im = np.convolve(demod[:, g].imag, kernel, mode="same")
        power += 4.0 * (re * re + im * im)
    env[:] = np.sqrt(power)
    return env


def loop_span(times: np.ndarray, envelope: np.ndarray, omega: float,
              s: StructureSettings) -> tuple[float, float | None] | None:
    """The steady rhythmic section from the envelope: ``(start, end or None if open)``, or None.

    The longest run of samples where the envelope stays above
    ``envelope_level`` times its robust peak (90th percentile); shorter than
    ``min_cycles`` periods is no loop. A start within half a period of the
    clip's start is the start, an end within half a period of its end leaves
    the loop open.
    """
    if not np.any(envelope > 0):
        return None
    peak = float(np.percentile(envelope, 90))
    above = envelope >= s.envelope_level * peak
    best, run_start, best_len = None, None, 0
    for i, flag in enumerate(np.append(above, False)):
        if flag and run_start is None:
            run_start = i
        elif not flag and run_start is not None:
            if i - run_start > best_len:
                best, best_len = (run_start, i - 1), i - run_start
            run_start = None
    if best is None:
        return None
    period = 2 * np.pi / omega
    # the moving mean has blurred the edges by about half a period: the run's ends are the edges
    start, end = float(times[best[0]]), float(times[best[1]])
    if end - start < s.min_cycles * period:
        return None
    if start < 0.5 * period:
        start = 0.0
    if end >= float(times[-1]) - 0.5 * period:
        return start, None
    return start, end


# --- goals ----------------------------------------------------------------------------------------


@dataclass
class JointData:
    """One joint as the structure search sees it (scaled by its range)."""

    values: np.ndarray      # (n,) degrees
    valid: np.ndarray       # (n,) bool
    scale: float            # range (deg)
    scored: bool


def information_criterion(sse: float, n_samples: int, n_eff: float, params: int) -> float:
    """Bayesian information criterion of a least-squares fit, counting effective samples.

    ``n_eff log(sse / n_samples) + params log(n_eff)``: ``sse`` over ``n_samples``
    range-scaled samples that hold ``n_eff`` independent ones.
    """
    return float(n_eff * np.log(max(sse, 1e-300) / max(n_samples, 1)) + params * np.log(max(n_eff, 2.0)))


@dataclass
class GoalSearch:
    """The joints a goal search scores, grouped by valid mask (joints of a group share every design column).

    Attributes
    ----------
    groups : list of (ndarray of bool (n,), ndarray (n_valid, G))
        Valid mask and the range-scaled samples of the G joints that have it.
    n_samples : int
    n_eff : float
        Effective independent samples (:data:`EFFECTIVE_SAMPLES_PER_S` per second per joint).
    n_joints : int
    seen : ndarray of bool, shape (n,)
        Samples where some scored joint is valid.
    """

    groups: list
    n_samples: int
    n_eff: float
    n_joints: int
    seen: np.ndarray

    @classmethod
    def of(cls, joints: list[JointData], duration: float) -> "GoalSearch":
        scored = [j for j in joints if j.scored] or joints
        by_mask: dict[bytes, list[JointData]] = {}
        for j in scored:
            by_mask.setdefault(j.valid.tobytes(), []).append(j)
        groups = [(g[0].valid, np.column_stack([j.values[g[0].valid] / j.scale for j in g])) for g in by_mask.values()]
        n = int(sum(y.size for _, y in groups))
        seen = np.any(np.column_stack([j.valid for j in scored]), axis=1)
        return cls(groups, n, EFFECTIVE_SAMPLES_PER_S * duration * len(scored), len(scored), seen)


def select_goal_times(search: GoalSearch, fixed: np.ndarray, basis: np.ndarray, allowed: np.ndarray,
                      max_goals: int, extra_params: int = 0) -> tuple[list[int], float, float]:
    """Greedy choice of goal-change times shared by the joints, stopped by the information criterion.

    Orthogonal matching pursuit over the candidate step responses: each round
    adds the candidate that removes the most (range-scaled) squared error of
    all the scored joints together; a round is kept while the criterion falls
    (each change costs one goal per joint and its time).

    Parameters
    ----------
    search : GoalSearch
    fixed : ndarray, shape (n, p)
        Columns every model has (y0 response, first goal, rhythm).
    basis : ndarray, shape (n, C)
        Step responses at the candidate times (:func:`goal_step_basis`); column 0 is the first goal.
    allowed : ndarray of bool, shape (C,)
        Candidates that may be chosen (column 0 is always in, as part of ``fixed``).
    max_goals : int
    extra_params : int
        Numbers of the model besides the goals (rhythm), for the criterion.

    Returns
    -------
    chosen : list of int
        Candidate indices, sorted, starting with 0.
    criterion : float
    sse : float
    """
    per_group = []
    for valid, y in search.groups:
        q, _ = np.linalg.qr(fixed[valid])
        r = y - q @ (q.T @ y)
        bas = basis[valid]
        perp = bas - q @ (q.T @ bas)
        # per candidate: squared norm of its orthogonalised column and its projections on the residuals
        per_group.append([r, perp, np.einsum("ij,ij->j", perp, perp), perp.T @ r])
    sse = float(sum(np.sum(g[0] * g[0]) for g in per_group))
    params = search.n_joints + extra_params
    crit = information_criterion(sse, search.n_samples, search.n_eff, params)
    chosen = [0]
    allowed = allowed.copy()
    allowed[0] = False
    while len(chosen) < max_goals and allowed.any():
        gain = np.zeros(basis.shape[1])
        for _, _, norm, proj in per_group:
            ok = norm > 1e-12
            gain[ok] += np.sum(proj[ok] ** 2, axis=1) / norm[ok]
        gain[~allowed] = -np.inf
        c = int(np.argmax(gain))
        if not np.isfinite(gain[c]) or gain[c] <= 0:
            break
        new_sse = sse - float(gain[c])
        new_crit = information_criterion(new_sse, search.n_samples, search.n_eff, params + search.n_joints + 1)
        if new_crit >= crit:
            break
        for g in per_group:
            r, perp, norm, proj = g
            if norm[c] <= 1e-12:
                continue
            u = perp[:, c] / np.sqrt(norm[c])
            ur, up = u @ r, u @ perp            # (G,), (C,)
            g[0] = r - np.outer(u, ur)
            g[1] = perp - np.outer(u, up)
            g[2] = np.maximum(norm - up * up, 0.0)
            g[3] = proj - np.outer(up, ur)
        sse, crit = new_sse, new_crit
        params += search.n_joints + 1
        chosen.append(c)
        allowed[c] = False
    return sorted(chosen), crit, max(sse, 0.0)
