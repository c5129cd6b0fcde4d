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
  Bayesian information criterion (:mod:`core.optim.goals`), never inside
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

from core.upg.hopf import radius_step_response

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
    ramp_grid : tuple of float
        Ramp lengths (s) a goal change may have (0: a step).
    slow_ramp_grid : tuple of float
        Longer ramps (slow drifts of the posture, allowed inside the loop), on a 0.2 s start grid.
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
    ramp_grid: tuple = (0.0, 0.3, 0.6, 1.0)
    slow_ramp_grid: tuple = (1.6, 2.5)
    stiffness_grid: tuple = (8.0, 20.0, 45.0)
    max_goals: int = 12


@dataclass
class Structure:
    """What a learner fits inside.

    Attributes
    ----------
    omega : float
        Clock angular frequency (rad/s); ``2 pi`` when there is no rhythm.
    harmonics : int
        H: oscillators per joint at ``1..H`` times the clock (0 without a loop); never
        above 0.45 of the data's sampling rate (:func:`harmonics_below`).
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
    ramps : ndarray, shape (K,)
        Seconds each goal change ramps over (0: a step).
    """

    omega: float
    harmonics: int
    loop_start: float | None
    loop_end: float | None
    goal_times: np.ndarray
    b: float
    criterion: dict = field(default_factory=dict)
    ramps: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.ramps is None:
            self.ramps = np.zeros_like(np.asarray(self.goal_times, dtype=np.float64))

    @property
    def has_loop(self) -> bool:
        return self.loop_start is not None and self.harmonics > 0


# --- linear bases ---------------------------------------------------------------------------------


#: Columns of :func:`goal_step_basis` computed at a time (bounds its temporaries, not its result).
_BASIS_BLOCK = 256


def goal_step_basis(times: np.ndarray, step_times: np.ndarray, b: float, d: float, dt: float,
                    ramps: np.ndarray | None = None) -> np.ndarray:
    """Discrete-part responses to unit goal changes, shape (n, C).

    Column ``c`` is the rollout (from y0 = 0, at rest, soft start from t = 0) of
    a goal that is 0 before ``step_times[c]`` and reaches 1 linearly over
    ``ramps[c]`` seconds (0: at once); ``step_times[0]`` must be 0 with no ramp
    (that column is the response to a goal from the start; ``1 - column 0`` is
    the response to the initial value y0). The candidates are independent of
    each other (their ramps may overlap). Changes during the soft start (the
    first ``log(1e9) / d`` s: 2 s at d = 10, most of a short clip) are rolled
    out; later ones have closed forms. (Closed forms throughout, as the
    structure search's last pass used until 24 Dec, scored goal sets unlike
    the search on short clips.)
    """
    from core.upg import kernels
    from core.upg.rollout import _transition_table, step_grid, _MERGE_TOL

    times = np.asarray(times, dtype=np.float64)
    starts = np.asarray(step_times, dtype=np.float64)
    lengths = np.zeros_like(starts) if ramps is None else np.asarray(ramps, dtype=np.float64)
    out = np.empty((times.size, starts.size))
    # Once the soft start has saturated (1 - h < 1e-9) the responses have closed forms, exactly what
    # the rollout's exact steps give: a step 1 - (1 + x) e^-x (x = b (t - t_step) / 2), a ramp of
    # length T the difference of its integral Psi at t and t - T, over T. Only earlier changes need a rollout.
    late = starts >= np.log(1e9) / d
    a = 0.5 * b

    def integral(x):
        x = np.maximum(x, 0.0)
        return x - 2.0 * (1.0 - np.exp(-a * x)) / a + x * np.exp(-a * x)

    # in blocks of columns: the closed forms need about eight (n, columns) temporaries, which for a
    # 2-minute take at 30 fps and every candidate were 1.4 GB (the basis itself is an eighth of that)
    late_cols = np.flatnonzero(late)
    for lo in range(0, late_cols.size, _BASIS_BLOCK):
        cols = late_cols[lo:lo + _BASIS_BLOCK]
        lag = times[:, None] - starts[None, cols]
        length = lengths[cols]
        step = 1.0 - (1.0 + a * np.maximum(lag, 0.0)) * np.exp(-a * np.maximum(lag, 0.0))
        safe = np.where(length > 0, length, 1.0)
        ramp = (integral(lag) - integral(lag - length)) / safe
        out[:, cols] = np.where(length > 0, ramp, step)
    early = np.flatnonzero(~late)
    if early.size:
        t0, t1 = starts[early], starts[early] + lengths[early]
        t_end = float(times.max()) if times.size else 0.0
        grid = step_grid(t_end, dt, np.concatenate([times, t0, t1]))
        steps_ = np.diff(grid)
        table, s_mean, _ = _transition_table(np.array([d]), np.array([b]), grid, steps_, with_s=True)
        g0 = grid[:-1, None]
        ramped = lengths[early] > 0
        width = np.where(ramped, lengths[early], 1.0)
        goal = np.where(ramped, np.clip((g0 - t0) / width, 0.0, 1.0), (g0 >= t0 - _MERGE_TOL).astype(float))
        rate = np.where(ramped & (g0 >= t0 - _MERGE_TOL) & (g0 < t1 - _MERGE_TOL), 1.0 / width, 0.0)
        m = early.size
        ys = np.empty((grid.size, m))
        kernels.discrete_ramped_shared_fast(np.ascontiguousarray(goal), np.ascontiguousarray(rate), steps_,
                                            np.ascontiguousarray(s_mean[:, 0]), float(b),
                                            *(np.ascontiguousarray(f[:, 0]) for f in table), ys)
        idx = np.clip(np.searchsorted(grid, times - _MERGE_TOL, side="left"), 0, grid.size - 1)
        out[:, early] = ys[idx]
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


def harmonics_below(omega: float, times: np.ndarray, max_harmonics: int) -> int:
    """How many harmonics of the clock (rad/s) samples at ``times`` can show: up to 0.45 of their rate (>= 1)."""
    fs = 1.0 / float(np.median(np.diff(times)))
    return int(max(1, min(max_harmonics, np.floor(0.45 * fs / (omega / (2 * np.pi)) + 1e-9))))


def explained_share(times: np.ndarray, waves: np.ndarray, omega: float, harmonics: int) -> float:
    """Share of the waves' variance (about their means) that ``harmonics`` of ``omega`` and a cubic trend explain."""
    total = float(np.sum((waves - waves.mean(axis=0)) ** 2))
    sse = float(wave_fit_sse(times, waves, np.array([omega]), harmonics)[0])
    return 1.0 - sse / max(total, 1e-300)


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
                     weights: np.ndarray | None = None, octave: bool = True) -> float:
    """The clock: the frequency (rad/s) whose fundamental best explains every joint's wave together.

    Grid search of the fundamental alone (with all harmonics a subharmonic
    would fit as well), refined by a parabola; then, with ``octave``, the
    octave below when :func:`octave_below` prefers it.
    """
    omegas = 2 * np.pi * np.geomspace(s.f_min_hz, s.f_max_hz, s.n_freq)
    sse = wave_fit_sse(times, waves, omegas, 1, weights)
    i = int(np.argmin(sse))
    omega = _parabola_vertex(np.log(omegas), sse, i)
    omega = refine_frequency(times, waves, omega, 1, weights)
    return octave_below(times, waves, omega, s, weights) if octave else float(omega)


def octave_below(times: np.ndarray, waves: np.ndarray, omega: float, s: StructureSettings,
                 weights: np.ndarray | None = None) -> float:
    """``omega``, or the octave below it when H harmonics of that explain clearly more.

    A joint moving at twice the clock and another at the clock are one motion at
    the lower frequency. The octave below must explain at least a tenth of the
    (weighted) variance more than ``omega``'s harmonics do.
    """
    half = omega / 2
    if half < 2 * np.pi * s.f_min_hz or s.max_harmonics < 2:
        return float(omega)
    h = s.max_harmonics
    here = wave_fit_sse(times, waves, np.array([omega]), h, weights)[0]
    below = wave_fit_sse(times, waves, np.array([half]), h, weights)[0]
    total = float(np.sum(waves ** 2 * (1.0 if weights is None else weights[:, None])))
    if below < here - 0.1 * total:
        return refine_frequency(times, waves, half, h, weights)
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
