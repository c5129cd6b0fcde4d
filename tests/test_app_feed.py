"""The app's Qt-free parts: live feed thread, telemetry ring, training jobs."""

from __future__ import annotations

import functools
import socket

import numpy as np
import pytest

pytest.importorskip("PySide6")

from app.live_feed import LiveFeed, SourceUnavailable, open_source  # noqa: E402
from app.telemetry import Telemetry  # noqa: E402
from app.training import ComparisonRow, compare, robot_trajectory, train  # noqa: E402
from core.errors import CancelledError  # noqa: E402
from core.io.library import Motion  # noqa: E402
from core.robot import load_profile  # noqa: E402
from tests.waiting import wait_until  # noqa: E402


#: Generous: waits end on the event; this only bounds a failure (the suite runs on loaded machines).
WAIT_S = 30.0


#: ``_wait(predicate, timeout)``: :func:`tests.waiting.wait_until`, polling every 20 ms.
_wait = functools.partial(wait_until, interval_s=0.02)


def test_demo_feed_tracks_records_and_retargets():
    profile = load_profile("bioloid")
    feed = LiveFeed(profile)
    feed.start("demo")
    try:
        assert _wait(lambda: feed.latest() is not None, WAIT_S)
        assert _wait(lambda: feed.frame_rate() > 0.0, WAIT_S)   # how fast is the bench's business
        assert feed.tracking_state() in ("tracking", "lost")
        sample = feed.latest()
        assert sample.robot_deg.shape == (len(profile.joints),)
        assert sample.frame.positions.shape == (20, 3)
        feed.start_recording()
        assert _wait(lambda: feed.recorded_frames() >= 20, WAIT_S)
        clip = feed.stop_recording()
    finally:
        feed.stop()
        feed.join(WAIT_S)
    assert clip is not None and clip.n_frames >= 20
    # Frame times are the demo performer's own clock (1/30 s apart), whatever the load.
    assert clip.times[0] == 0.0 and np.all(np.diff(clip.times) > 0)
    assert feed.tracking_state() == "off"


def test_the_feed_sends_the_robot_what_mirror_would():
    """Mirroring from the control room and from `core mirror` must command the same angles."""
    import itertools
    import threading

    from core.capture.live_robot import LiveRetargeter
    from core.demo import DemoPerformer

    profile = load_profile("bioloid")
    frames = list(itertools.islice(DemoPerformer(seed=3, seconds=6).frames(), 150))

    class Collect:
        def __init__(self):
            self.sent = []

        def put(self, targets):
            self.sent.append(np.array(targets, dtype=float))

    feed = LiveFeed(profile)
    feed.live_targets = collect = Collect()
    feed._run(iter(frames), threading.Event())           # the feed thread's body, on these frames
    mirror = LiveRetargeter(profile, frames[0].joint_set)
    expected = [mirror.update(f) for f in frames]
    expected = [e for e in expected if np.isfinite(e).any()]
    assert len(collect.sent) == len(expected) == 150
    np.testing.assert_allclose(np.array(collect.sent), np.array(expected), atol=1e-9)


def test_recording_without_frames_gives_none():
    feed = LiveFeed(load_profile("bioloid"))
    feed.start_recording()
    assert feed.stop_recording() is None


def test_unknown_and_unopenable_sources_are_refused_clearly():
    with pytest.raises(SourceUnavailable, match="unknown source kind"):
        open_source("kinect9")
    with pytest.raises(SourceUnavailable, match="choose a skeleton file"):
        open_source("file", "")


def test_udp_source_feeds_the_tracker_and_releases_its_port():
    # A real socket on 127.0.0.1: the feed opens core.sources' UDP source, then frees the port on stop.
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    feed = LiveFeed(load_profile("bioloid"))
    try:
        feed.start("udp", f"127.0.0.1:{port}")
    except SourceUnavailable as exc:
        pytest.skip(f"udp source not available: {exc}")
    assert _wait(lambda: feed.running, WAIT_S)
    feed.stop()
    feed.join(WAIT_S)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as again:
        again.bind(("127.0.0.1", port))   # would raise if the feed still held it


def test_file_source_replays_a_real_recording(msr_files):
    feed = LiveFeed(load_profile("bioloid"))
    feed.start("file", str(msr_files[0]))
    try:
        assert _wait(lambda: feed.latest() is not None, WAIT_S)
    finally:
        feed.stop()
        feed.join(WAIT_S)
    assert feed.label == str(msr_files[0])


def test_telemetry_window_is_oldest_first_and_bounded():
    tel = Telemetry(2, capacity=4)
    for k in range(6):
        tel.append(np.array([k, -k]), np.array([10 + k, 0]), np.array([20 + k, 0]), t=float(k))
    t, data = tel.window()
    assert t.tolist() == [-3.0, -2.0, -1.0, 0.0]
    assert data[0, :, 0].tolist() == [2, 3, 4, 5]
    assert data[2, :, 0].tolist() == [22, 23, 24, 25]


def _demo_motion(seconds: float = 4.0) -> tuple[Motion, object]:
    from core.capture.pipeline import clip_to_angles
    from core.demo import DemoPerformer

    clip = DemoPerformer(seconds=seconds).clip()
    m = Motion(name="d", recording=clip, trajectories={"human": clip_to_angles(clip)})
    return m, load_profile("bioloid")


def test_train_and_compare_score_each_method():
    from core.optim.base import default_settings

    motion, profile = _demo_motion()
    traj = robot_trajectory(motion, profile)
    assert traj.joints == profile.joint_names
    fast = default_settings("fast")
    fast.goal_step_s = 0.1
    infos = []
    result = train(traj, "fast", fast, 0, lambda info: infos.append(info) or True, "bioloid")
    assert infos and result.scores
    assert result.metrics["nrmse_mean"] < 10.0
    assert result.motion.meta["robot_profile"] == "bioloid"
    enac = default_settings("enac")
    enac.iterations, enac.episodes = 2, 4
    rows: list[ComparisonRow] = []
    out = compare(traj, {"fast": fast, "enac": enac}, 0, lambda info: True, rows.append)
    assert [r.optimizer for r in out] == ["fast", "enac"] == [r.optimizer for r in rows]
    for r in out:
        assert 0.0 <= r.convergence_pct <= 100.0 and r.seconds > 0 and r.n_trajectories == len(result.scores)


def test_cancelled_training_raises():
    motion, profile = _demo_motion(3.0)
    traj = robot_trajectory(motion, profile)
    with pytest.raises(CancelledError):
        train(traj, "fast", None, 0, lambda info: False)
