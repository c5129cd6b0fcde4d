"""The MuJoCo preview follows commanded angles, renders real frames, goes limp on torque-off."""

from __future__ import annotations

import math
import os
import threading
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from core.io.mujoco_preview import MujocoPreview, PreviewError, measure_preview_fps  # noqa: E402
from core.io.mujoco_sink import MujocoSink  # noqa: E402
from core.playback.sink import Sink  # noqa: E402
from core.robot import load_profile  # noqa: E402

#: The limp arm falls below 45 deg within 0.6 s of wall clock; this only bounds a failure on a loaded machine.
FALL_WAIT_S = 20.0

#: Tracking tolerance (degrees) of the simulated servos after 2 s of settling.
TRACK_TOL_DEG = 3.0


@pytest.fixture(scope="module")
def profile():
    return load_profile("bioloid")


def _sines(profile, t: float, freq: float = 0.25) -> np.ndarray:
    """Slow sinusoids over the middle 60 % of every joint's range, shape (n_joints,)."""
    lo, hi = profile.min_deg, profile.max_deg
    phase = np.arange(len(lo))
    return (lo + hi) / 2 + 0.3 * (hi - lo) * np.sin(2 * math.pi * freq * t + phase)


def _pose(profile, **angles: float) -> np.ndarray:
    q = profile.rest_deg.copy()
    for name, value in angles.items():
        q[profile.joint_names.index(name)] = value
    return q


def test_sink_tracks_slow_sinusoids_within_tolerance(profile):
    sink = MujocoSink(profile)
    assert isinstance(sink, Sink)
    sink.open()
    errors = []
    rate = 100.0
    for k in range(int(6 * rate)):
        t = k / rate
        target = _sines(profile, t)
        sink.write(target, t)
        if t >= 2.0:
            errors.append(np.abs(sink.status().measured_deg - target))
    status = sink.status()
    assert status.connected and status.torque_on
    # Lockstep: simulated time equals engine time (to one model timestep).
    assert abs(status.detail["sim_time_s"] - (6 * rate - 1) / rate) <= sink.preview.timestep + 1e-9
    worst = np.max(errors, axis=0)
    assert np.all(worst < TRACK_TOL_DEG), dict(zip(profile.joint_names, worst.round(2)))
    # Under gravity a position servo lags a little: the physics is really running.
    assert worst.max() > 0.05
    sink.close()
    sink.close()


def test_targets_are_clipped_to_limits_and_nan_holds(profile):
    with MujocoPreview(profile, physics=False) as preview:
        preview.set_targets(_pose(profile, r_elbow=60.0))
        preview.step(0.01)
        wild = np.full(len(profile.joints), np.nan)
        wild[profile.joint_names.index("r_shoulder_pitch")] = 500.0
        preview.set_targets(wild)
        preview.step(0.01)
        q = preview.joint_positions_deg()
        assert q[profile.joint_names.index("r_shoulder_pitch")] == pytest.approx(150.0)
        assert q[profile.joint_names.index("r_elbow")] == pytest.approx(60.0)   # NaN kept the old target
        with pytest.raises(ValueError, match="shape"):
            preview.set_targets(np.zeros(3))
        with pytest.raises(ValueError):
            preview.step(-0.01)


def test_torque_off_makes_the_raised_arms_drop(profile):
    with MujocoPreview(profile) as preview:
        raised = _pose(profile, r_shoulder_pitch=90.0, l_shoulder_pitch=90.0)
        preview.set_targets(raised)
        preview.step(1.0)
        pitch = [profile.joint_names.index("r_shoulder_pitch"), profile.joint_names.index("l_shoulder_pitch")]
        assert np.all(np.abs(preview.joint_positions_deg()[pitch] - 90.0) < 2.0), "servos hold the raised arms"
        preview.torque_off()
        assert not preview.torque_enabled
        lowest = np.full(2, 90.0)
        for _ in range(80):
            preview.set_targets(raised)          # ignored while limp
            preview.step(0.01)
            lowest = np.minimum(lowest, preview.joint_positions_deg()[pitch])
        assert np.all(lowest < 30.0), f"arms only fell to {lowest}"
        preview.torque_on()                       # holds where it is: no jump back to 90
        before = preview.joint_positions_deg()
        preview.step(0.05)
        assert np.max(np.abs(preview.joint_positions_deg() - before)) < 15.0


def test_sink_after_torque_off_keeps_falling_on_the_wall_clock(profile):
    sink = MujocoSink(profile, physics=True)
    sink.open()
    k = profile.joint_names.index("r_shoulder_pitch")
    target = _pose(profile, r_shoulder_pitch=90.0)
    for i in range(100):
        sink.write(target, i * 0.01)
    assert sink.status().measured_deg[k] > 85.0
    sink.torque_off()
    status = sink.status()
    assert not status.torque_on
    # The safety layer writes nothing once torque is off; status polls advance the fall
    # (about 0.3 s of wall clock; a loaded machine only makes the polls fewer).
    deadline = time.monotonic() + FALL_WAIT_S
    while status.measured_deg[k] >= 45.0 and time.monotonic() < deadline:
        time.sleep(0.01)
        status = sink.status()
    assert status.measured_deg[k] < 45.0
    sink.open()                                   # re-arm path: torque back on
    assert sink.status().torque_on
    sink.close()


def _robot_mask(preview: MujocoPreview, frame: np.ndarray) -> np.ndarray:
    """Pixels where the robot is: the frame against the same view with the robot hidden."""
    rgba = preview.model.geom_rgba.copy()
    mat = preview.model.geom_matid.copy()
    floor = preview.model.geom("floor").id
    robot = np.arange(preview.model.ngeom) != floor
    preview.model.geom_rgba[robot, 3] = 0.0
    preview.model.geom_matid[robot] = -1      # material alpha would override geom_rgba
    background = preview.render()
    preview.model.geom_rgba[:] = rgba
    preview.model.geom_matid[:] = mat
    return np.abs(frame.astype(int) - background.astype(int)).sum(axis=2) > 40


def test_render_is_a_real_frame_that_changes_with_the_pose(profile):
    with MujocoPreview(profile, width=320, height=240, physics=False, camera="front") as preview:
        rest = preview.render()
        assert rest.shape == (240, 320, 3) and rest.dtype == np.uint8
        assert len(np.unique(rest.reshape(-1, 3), axis=0)) > 50, "not one flat colour"
        mask = _robot_mask(preview, rest)
        assert 0.02 < mask.mean() < 0.5, f"robot covers {mask.mean():.1%} of the frame"
        colours = rest[mask].astype(float)
        assert colours.std(axis=0).max() > 20, "robot parts have different colours"
        # Seen from the front the robot's left is on the image's right: raising the
        # left arm sideways changes pixels right of the torso only.
        preview.set_targets(_pose(profile, l_shoulder_roll=90.0))
        preview.step(0.01)
        raised = preview.render()
        changed = np.abs(raised.astype(int) - rest.astype(int)).sum(axis=2) > 40
        assert changed.sum() > 300
        cols = np.nonzero(changed)[1]
        assert np.mean(cols > 160) > 0.95


def test_render_from_another_thread_and_closed_preview(profile):
    preview = MujocoPreview(profile, width=160, height=120)
    frames = {}

    def worker():
        frames["gui"] = preview.render()

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join(30)
    main = preview.render()       # this thread gets its own renderer (EGL contexts are per thread)
    assert frames["gui"].shape == main.shape == (120, 160, 3)
    assert np.array_equal(frames["gui"], main)
    preview.close()
    with pytest.raises(PreviewError):
        preview.render()


def test_bad_camera_and_fps_measurement(profile):
    with pytest.raises(PreviewError, match="front_side"):
        MujocoPreview(profile, camera="nowhere")
    result = measure_preview_fps(width=160, height=120, seconds=0.3)
    assert result["frames"] >= 1 and result["fps"] > 0
    assert result["substeps_per_frame"] in (16, 17)
    assert result["backend"] == os.environ["MUJOCO_GL"]


def test_emergency_stop_through_the_safety_layer_is_visible(profile):
    from core.playback.safety import SafetyConfig, SafetyLayer

    sink = MujocoSink(profile)
    sink.open()
    safety = SafetyLayer(profile, [sink], dt=0.01, config=SafetyConfig(estop_category=0))
    safety.begin(0.0)
    k = profile.joint_names.index("l_shoulder_pitch")
    raised = _pose(profile, l_shoulder_pitch=90.0)
    for i in range(1, 101):                       # 1 s: the velocity limit gets the arm up in 0.25 s
        safety.tick(raised, i * 0.01)
    assert sink.status().measured_deg[k] > 85.0
    safety.emergency_stop("test", 1.0)
    assert not sink.status().torque_on
    deadline = time.monotonic() + FALL_WAIT_S
    t = 1.0
    while sink.status().measured_deg[k] >= 45.0 and time.monotonic() < deadline:
        t += 0.01                                 # the engine keeps ticking; nothing is written
        safety.tick(raised, t)
        time.sleep(0.01)
    assert sink.status().measured_deg[k] < 45.0, "the limp arm drops under gravity"
    safety.rearm()                                # calls sink.torque_on(): holds where it is
    assert sink.status().torque_on
    sink.close()
