"""The GUI's background worker: progress reaches the GUI thread, rate-limited, nothing lost."""

from __future__ import annotations

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")


def test_a_cancellation_check_never_drops_a_waiting_progress_info(qtbot):
    from app.workers import Worker

    def work(progress):
        assert progress("first")          # takes the slot
        assert progress("second")         # inside the same slot: waits as pending
        for _ in range(1000):             # bare cancellation checks, as a show runner makes
            assert progress(None)
        return "done"

    seen = []
    worker = Worker(work, name="t", max_rate_hz=0.001)   # one emission per 1000 s: all else is pending
    worker.progressed.connect(seen.append)
    with qtbot.waitSignal(worker.finished, timeout=10000) as done:
        worker.start()
    worker.wait(5000)
    qtbot.waitUntil(lambda: seen == ["first", "second"], timeout=5000)
    assert done.args == ["done"]


def test_cancel_makes_progress_answer_false_and_ends_as_cancelled(qtbot):
    from app.workers import Worker

    answers = []

    def work(progress):
        worker.cancel()
        answers.append(progress(None))
        answers.append(progress("late"))

    worker = Worker(work, name="t")
    with qtbot.waitSignal(worker.cancelled, timeout=10000):
        worker.start()
    worker.wait(5000)
    assert answers == [False, False] and worker.outcome == "cancelled"
