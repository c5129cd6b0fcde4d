"""The warm training process: one child for every job, at lower priority, cancellable
within an iteration without losing the child."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from app.training_process import CHILD_NICE, TrainingProcess
from core.errors import CancelledError
from core.optim.base import default_settings
from core.trajectory import JointTrajectory


def _trajectory() -> JointTrajectory:
    t = np.arange(0.0, 3.0, 1.0 / 15.0)
    wave = 25.0 * np.sin(2 * np.pi * 1.1 * t) + 15.0 * (t > 1.0)
    return JointTrajectory(t, np.stack([wave, 0.6 * wave + 5.0], axis=1), ("r_elbow", "r_shoulder_pitch"))


@pytest.fixture
def process():
    proc = TrainingProcess()
    yield proc
    proc.shutdown()


def _train(proc, optimizer="fast", settings=None, **kw):
    payload = dict(trajectory=_trajectory(), optimizer=optimizer,
                   settings=settings or default_settings(optimizer), seed=0, profile_name="bioloid")
    return proc.run("train", payload, lambda info: True, **kw)


@pytest.mark.timeout(900)
def test_jobs_share_one_lower_priority_child(process):
    first = _train(process)
    pid = process.pid
    assert pid is not None and pid != os.getpid()
    assert os.getpriority(os.PRIO_PROCESS, pid) >= CHILD_NICE
    second = _train(process)
    assert process.pid == pid and process.starts == 1     # warm: no new interpreter per job
    assert first.scores and second.scores
    assert [s.nrmse for s in first.scores] == [s.nrmse for s in second.scores]   # deterministic learner


@pytest.mark.timeout(900)
def test_cancel_stops_within_an_iteration_and_keeps_the_child(process):
    _train(process)                  # started and warm
    pid = process.pid
    settings = default_settings("pso")
    settings.budget = 10 ** 7        # would run for hours
    seen = threading.Event()
    cancel = threading.Event()

    def progress(info):
        seen.set()
        cancel.set()                 # cancel at the first iteration report
        return True

    with pytest.raises(CancelledError):
        process.run("train", dict(trajectory=_trajectory(), optimizer="pso", settings=settings, seed=0,
                                  profile_name="bioloid"), progress, is_cancelled=cancel.is_set)
    assert seen.is_set()
    assert process.alive() and process.pid == pid and process.starts == 1   # stopped by the learner itself
    assert _train(process).scores     # and the same child takes the next job
