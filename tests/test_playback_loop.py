"""The absolute-deadline loop: tick grid, wake-ups between ticks, overrun counting, stats."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from core.playback.loop import RealTimeLoop


def run_until(loop: RealTimeLoop, cond, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not cond():
        time.sleep(0.005)
    assert cond()


def test_ticks_run_on_a_grid_and_stats_are_consistent():
    seen: list[tuple[float, float]] = []
    loop = RealTimeLoop(200.0, lambda t, dt: seen.append((t, dt)))
    loop.start()
    run_until(loop, lambda: len(seen) >= 100)
    loop.stop()
    t = np.array([s[0] for s in seen])
    assert all(s[1] == pytest.approx(0.005) for s in seen)
    # Scheduled times are multiples of the period, strictly increasing.
    k = t / 0.005
    assert np.allclose(k, np.round(k)) and np.all(np.diff(np.round(k)) >= 1)
    stats = loop.stats()
    assert stats.ticks == len(seen)
    # Every skipped deadline shows up in the schedule as a gap.
    assert int(round(k[-1])) + 1 == stats.ticks + stats.skipped
    assert stats.skipped >= stats.overruns
    assert 0 <= stats.jitter_p50_ms <= stats.jitter_p99_ms <= stats.jitter_max_ms
    assert stats.mean_rate_hz > 0
    assert "ticks at" in stats.summary()


def test_a_slow_tick_counts_overruns_and_skips_ahead_without_bursting():
    starts: list[float] = []

    def slow(t: float, dt: float) -> None:
        starts.append(time.perf_counter())
        time.sleep(0.035)              # 3.5 periods at 100 Hz

    loop = RealTimeLoop(100.0, slow)
    loop.start()
    run_until(loop, lambda: len(starts) >= 8)
    loop.stop()
    stats = loop.stats()
    assert stats.overruns >= stats.ticks - 1
    assert stats.skipped >= 3 * stats.overruns
    # No catch-up burst: consecutive ticks are never closer than the tick itself takes.
    assert np.all(np.diff(starts) >= 0.035)


def test_wake_runs_the_handler_between_ticks_without_moving_the_grid():
    ticks: list[float] = []
    woke = threading.Event()
    at_wake: list[int] = []

    def on_wake() -> None:
        at_wake.append(len(ticks))
        woke.set()

    loop = RealTimeLoop(5.0, lambda t, dt: ticks.append(t), on_wake=on_wake)   # 200 ms period
    loop.start()
    run_until(loop, lambda: len(ticks) >= 1)
    loop.wake()
    assert woke.wait(5.0)
    # The handler ran between two ticks (in the loop thread, while it waited for its deadline)...
    n = at_wake[0]
    assert n >= 1
    run_until(loop, lambda: len(ticks) >= n + 2)
    loop.stop()
    k = np.array(ticks) / 0.2
    assert np.allclose(k, np.round(k))
    assert loop.stats().wakes >= 1


def test_start_error_is_kept_for_the_starter_and_bad_rate_refused():
    def boom() -> None:
        raise OSError("no port")
    loop = RealTimeLoop(100.0, lambda t, dt: None, on_start=boom)
    loop.start()
    loop.thread.join(5)
    assert isinstance(loop.start_error, OSError) and not loop.running
    with pytest.raises(ValueError, match="rate_hz"):
        RealTimeLoop(0.0, lambda t, dt: None)
