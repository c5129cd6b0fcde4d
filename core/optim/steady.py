"""The loop of a rhythm whose tempo changes: the longest steady run inside the waving.

The loop is the *steady* rhythmic section (:mod:`core.optim.structure`),
found where the waving's envelope at the clock frequency stays high. A
performer who changes tempo while drumming keeps that envelope high across
the change (the demodulation window is one period wide, so it blurs a tempo
change of a few tens of percent), and no single clock explains the whole
span: the built-in demo performer drums 4 s each at 0.8, 1.2 and 1.0 Hz, and
one clock explained 33 % of that span, under the loop's test, so a 20 s
demonstration of steady drumming got no loop at all (nothing to sustain).

When the envelope's span fails the rhythm test, :func:`steady_run` looks for
the loop inside it: the local tempo is measured in windows two periods long,
a quarter period apart; consecutive windows where one sinusoid explains the
waving and whose tempi agree within :data:`TEMPO_TOLERANCE` form a run; the
longest run that passes the same rhythm test as a whole span (its own clock
refined over it, the clock's harmonics explaining at least the required share)
is the loop. Runs are shorter than the span and many are tried, so a run must
hold :data:`STEADY_MIN_CYCLES` cycles and pass the test on its share corrected
for what the fit explains of noise (:func:`adjusted_share`): over a few cycles
a few harmonics and a trend fit band-passed noise well by chance.
"""

from __future__ import annotations

import numpy as np

from core.optim.structure import (StructureSettings, _parabola_vertex, explained_share, harmonics_below, octave_below,
                                  refine_frequency, wave_fit_sse)

#: Tempi (ratio) that count as one steady tempo while runs are formed; the
#: final test of a run (one clock over all of it) is what decides.
TEMPO_TOLERANCE = 0.10
#: Shortest run, in cycles of its own clock (see the module docstring).
STEADY_MIN_CYCLES = 3.0
#: The local tempo is searched this factor either side of the span's clock.
_TEMPO_RANGE = 1.8
_N_TEMPI = 49


def adjusted_share(explained: float, seconds: float, s: StructureSettings, harmonics: int | None = None) -> float:
    """The explained share corrected for what the fit would explain of noise in the band (adjusted R^2).

    A band-passed signal of ``seconds`` holds about ``2 B T`` independent
    numbers per joint (B the band's width); the fit spends ``2 H + 4`` of them
    (H harmonics, a cubic trend), so over a few cycles it explains much of
    anything: 3 s of noise in a 0.4-4 Hz band, about 60 %.
    """
    n_eff = 2.0 * (s.f_max_hz - s.f_min_hz) * seconds
    p = 2 * (s.max_harmonics if harmonics is None else harmonics) + 4
    if n_eff <= p + 1:
        return -np.inf
    return 1.0 - (1.0 - explained) * (n_eff - 1.0) / (n_eff - p - 1.0)


def local_tempi(times: np.ndarray, waves: np.ndarray, omega: float, span: tuple[float, float],
                s: StructureSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The waving's tempo in windows two periods long, a quarter period apart, across ``span``.

    Parameters
    ----------
    times : ndarray, shape (n,)
    waves : ndarray, shape (n, G)
        Band-passed, range-scaled waving of the joints.
    omega : float
        The span's clock (rad/s): sets the window length and the search range.
    span : (float, float)
        Start and end (s) of the envelope's span.
    s : StructureSettings
        Its ``f_min_hz`` / ``f_max_hz`` bound the tempo search.

    Returns
    -------
    (centres, omegas, explained, width) : ndarray (W,), ndarray (W,), ndarray (W,), float
        Window centres (s), each window's best single frequency (rad/s) and the
        share of its variance that one sinusoid and a trend explain; the window length (s).
    """
    period = 2 * np.pi / omega
    width = 2.0 * period
    lo = max(omega / _TEMPO_RANGE, 2 * np.pi * s.f_min_hz)
    hi = min(omega * _TEMPO_RANGE, 2 * np.pi * s.f_max_hz)
    grid = np.geomspace(lo, hi, _N_TEMPI)
    centres = np.arange(span[0] + width / 2, span[1] - width / 2 + 1e-9, period / 4)
    omegas = np.full(centres.size, np.nan)
    explained = np.zeros(centres.size)
    for i, c in enumerate(centres):
        inside = (times >= c - width / 2) & (times <= c + width / 2)
        if inside.sum() < 8:
            continue
        tw, w = times[inside], waves[inside]
        total = float(np.sum((w - w.mean(axis=0)) ** 2))
        if total <= 0:
            continue
        sse = wave_fit_sse(tw, w, grid, 1)
        k = int(np.argmin(sse))
        omegas[i] = _parabola_vertex(np.log(grid), sse, k)
        explained[i] = 1.0 - float(sse[k]) / total
    return centres, omegas, explained, width


def steady_run(times: np.ndarray, waves: np.ndarray, omega: float, span: tuple[float, float | None],
               s: StructureSettings, share: float) -> tuple[float, tuple[float, float | None], float] | None:
    """The longest steady-tempo run inside an envelope's span, as a loop (see the module docstring).

    Parameters
    ----------
    times : ndarray, shape (n,)
    waves : ndarray, shape (n, G)
        Band-passed, range-scaled waving (what the loop test judges).
    omega : float
        The clock found over the whole span (rad/s).
    span : (float, float or None)
        The envelope's span (``None``: open, to the end of the data).
    s : StructureSettings
        Band of the tempo search and ``max_harmonics``.
    share : float
        The rhythm share a run's own clock must explain over the run.

    Returns
    -------
    (omega, (start, end or None), explained) or None
        The run's clock (rad/s), its span in the loop's conventions (a start
        within half a period of the clip's start is 0, an end within half a
        period of the data's end is open), and the share its clock explains;
        None when no run passes.
    """
    t_end = float(times[-1])
    a, e = float(span[0]), (t_end if span[1] is None else float(span[1]))
    centres, omegas, explained, width = local_tempi(times, waves, omega, (a, e), s)
    runs: list[list[int]] = []
    current: list[int] = []
    for i in range(centres.size):
        ok = np.isfinite(omegas[i]) and explained[i] >= share
        if ok and current:
            ok_tempo = abs(np.log(omegas[i]) - np.median(np.log(omegas[current]))) <= np.log1p(TEMPO_TOLERANCE)
            if not ok_tempo:
                runs.append(current)
                current = []
        if ok:
            current.append(i)
        elif current:
            runs.append(current)
            current = []
    if current:
        runs.append(current)
    passed = []
    for run in runs:
        start = max(a, float(centres[run[0]]) - width / 2)
        end = min(e, float(centres[run[-1]]) + width / 2)
        inside = (times >= start) & (times <= end)
        w_run = float(np.exp(np.median(np.log(omegas[run]))))
        if end - start < STEADY_MIN_CYCLES * 2 * np.pi / w_run or inside.sum() < 8:
            continue
        weights = inside.astype(float)
        w_run = refine_frequency(times, waves, w_run, s.max_harmonics, weights)
        w_run = octave_below(times, waves, w_run, s, weights)
        if end - start < STEADY_MIN_CYCLES * 2 * np.pi / w_run:
            continue
        harmonics = harmonics_below(w_run, times, s.max_harmonics)
        got = explained_share(times[inside], waves[inside], w_run, harmonics)
        if adjusted_share(got, end - start, s, harmonics) >= share:
            passed.append((w_run, start, end, got))
    if not passed:
        return None
    # the longest; of runs as long (within a quarter period) the latest, nearest the outro
    longest = max(p[2] - p[1] for p in passed)
    w_run, start, end, got = max((p for p in passed if p[2] - p[1] >= longest - 0.5 * np.pi / p[0]),
                                 key=lambda p: p[1])
    period = 2 * np.pi / w_run
    if start < 0.5 * period:
        start = 0.0
    return w_run, (start, None if end >= t_end - 0.5 * period else end), got
